//! SIGINT/SIGTERM/SIGUSR1: the handler only sets a flag; the training loop polls it once per
//! env step, writes a checkpoint and exits with `exit_code::INTERRUPTED`. SIGTERM is what
//! Slurm sends before a time limit or a preemption (`--signal=B:TERM@secs`, and at the limit
//! itself); SIGUSR1 is the other warning signal Slurm users pick.

use signal_hook::consts::{SIGINT, SIGTERM, SIGUSR1};
use std::sync::Once;
use std::sync::atomic::{AtomicI32, Ordering};

/// The last signal received (0 = none).
static RECEIVED: AtomicI32 = AtomicI32::new(0);

/// Install the handlers (once per process; later calls do nothing). The first
/// SIGINT/SIGTERM/SIGUSR1 asks the loop to checkpoint and stop; a second one exits at once.
pub fn install() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        for sig in [SIGINT, SIGTERM, SIGUSR1] {
            // SAFETY: the action is async-signal-safe: one atomic swap, and `_exit` on a second
            // signal (the user insists; checkpoints are written atomically, so the previous one
            // stays valid).
            let r = unsafe {
                signal_hook::low_level::register(sig, move || {
                    if RECEIVED.swap(sig, Ordering::SeqCst) != 0 {
                        signal_hook::low_level::exit(crate::exit_code::INTERRUPTED);
                    }
                })
            };
            if let Err(e) = r {
                eprintln!("warning: cannot handle {}: {e}", name(sig));
            }
        }
    });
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
        SIGINT => "SIGINT",
        SIGTERM => "SIGTERM",
        SIGUSR1 => "SIGUSR1",
        _ => "signal",
    }
}
