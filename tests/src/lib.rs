//! Shared helpers for the cross-crate tests (paths to ../shared).
