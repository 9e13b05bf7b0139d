//! SIGINT/SIGTERM/SIGUSR1: the handler only sets a flag; the training loop polls it once per
//! env step, writes a checkpoint and exits with `exit_code::INTERRUPTED`. SIGTERM is what
//! Slurm sends before a time limit or a preemption (`--signal=B:TERM@secs`, and at the limit
//! itself); SIGUSR1 is the other warning signal Slurm users pick.

use std::sync::atomic::{AtomicI32, Ordering};

/// The last signal received (0 = none).
static RECEIVED: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    // Only async-signal-safe work here: an atomic swap, and `_exit` on a second signal (the
    // user insists; checkpoints are written atomically, so the previous one stays valid).
    if RECEIVED.swap(sig, Ordering::SeqCst) != 0 {
        // SAFETY: `_exit` is async-signal-safe.
        unsafe { libc::_exit(crate::exit_code::INTERRUPTED) };
    }
}

/// Install the handlers (idempotent). The first SIGINT/SIGTERM/SIGUSR1 asks the loop to
/// checkpoint and stop; a second one exits at once.
pub fn install() {
    let handler = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
    // SAFETY: `on_signal` is async-signal-safe (a single atomic store) and has the C ABI
    // signature `signal` expects.
    unsafe {
        libc::signal(libc::SIGINT, handler);
        libc::signal(libc::SIGTERM, handler);
        libc::signal(libc::SIGUSR1, handler);
    }
}

/// The signal that asked us to stop, if any.
pub fn pending() -> Option<i32> {
    match RECEIVED.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// Forget a received signal (tests that run several trainings in one process).
pub fn clear() {
    RECEIVED.store(0, Ordering::SeqCst);
}

/// Human name of a signal number.
pub fn name(sig: i32) -> &'static str {
    match sig {
        libc::SIGINT => "SIGINT",
        libc::SIGTERM => "SIGTERM",
        libc::SIGUSR1 => "SIGUSR1",
        _ => "signal",
    }
}
