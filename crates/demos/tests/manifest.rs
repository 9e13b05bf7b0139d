//! The sha256 manifest: record, verify, and refuse a changed file.
mod common;
use common::*;
use demos::manifest::{self, Entry, Manifest};
use demos::write_npz;

#[test]
fn sha256_of_known_content() {
    let tmp = scratch("sha");
    let dir = tmp.path();
    let p = dir.join("abc.txt");
    std::fs::write(&p, b"abc").unwrap();
    assert_eq!(
        manifest::sha256_file(&p).unwrap(),
        "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    );
}

/// A recorded file: its scratch directory (keep it while the file is used), path, spec, entry.
fn recorded() -> (tempfile::TempDir, std::path::PathBuf, demos::EnvSpec, Entry) {
    let (trajs, spec) = small_set();
    let tmp = scratch("manifest");
    let dir = tmp.path();
    let p = dir.join("Tiny-v2.npz");
    write_npz(&p, &trajs).unwrap();
    let entry = Entry {
        sha256: manifest::sha256_file(&p).unwrap(),
        bytes: std::fs::metadata(&p).unwrap().len(),
        env: "Tiny".into(),
        source: "test".into(),
        trajectories: 3,
        examples: 11,
    };
    manifest::record(dir, "Tiny-v2.npz", entry.clone()).unwrap();
    (tmp, p, spec, entry)
}

#[test]
fn recorded_file_verifies_and_loads() {
    let (_tmp, p, spec, entry) = recorded();
    assert_eq!(manifest::verify(&p).unwrap(), entry);
    let (trajs, sha) = manifest::load_verified(&p, &spec).unwrap();
    assert_eq!(trajs.len(), 3);
    assert_eq!(sha, entry.sha256);
    let m = Manifest::load(p.parent().unwrap()).unwrap();
    assert_eq!(m.files.len(), 1);
}

#[test]
fn a_changed_file_is_refused() {
    let (_tmp, p, spec, entry) = recorded();
    let mut bytes = std::fs::read(&p).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 1; // still maybe a readable file: only the hash can tell
    std::fs::write(&p, &bytes).unwrap();
    let e = manifest::load_verified(&p, &spec).unwrap_err().to_string();
    assert!(e.contains("Tiny-v2.npz: sha256"), "{e}");
    assert!(e.contains("does not match"), "{e}");
    assert!(e.contains(&entry.sha256), "{e}");
}

#[test]
fn unknown_file_and_broken_manifest_are_errors() {
    let (_tmp, p, _, _) = recorded();
    let dir = p.parent().unwrap();
    let other = dir.join("Other-v2.npz");
    std::fs::copy(&p, &other).unwrap();
    let e = manifest::verify(&other).unwrap_err().to_string();
    assert!(e.contains("Other-v2.npz: not in"), "{e}");
    assert!(e.contains("cargo xtask fetch-demos"), "{e}");
    std::fs::write(dir.join(manifest::FILE_NAME), "{ not json").unwrap();
    let e = manifest::verify(&p).unwrap_err().to_string();
    assert!(e.contains("manifest.json: not a valid manifest"), "{e}");
}
