//! MuJoCo's global error and warning hooks, installed once per process.
//!
//! * `mju_user_error` must not return (MuJoCo would carry on with a bad pointer), so ours unwinds
//!   with [`std::panic::resume_unwind`] (no panic hook, no message printed). The bindings declare
//!   every `mj_*` function `extern "C-unwind"`, and [`guard`] catches the unwind at the call site
//!   and turns it into [`MjError::Fatal`]. This is what MuJoCo's own Python bindings do with a C++
//!   exception. Under `panic = "abort"` the process aborts, as MuJoCo's default handler would.
//! * `mju_user_warning` records the message for the calling thread; the counts per warning kind
//!   live in `mjData.warning`, which [`crate::Data`] reads.

use std::cell::RefCell;
use std::ffi::{CStr, c_char};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Once;

use crate::MjError;
use crate::raw;

/// Payload of the unwind started by the error handler.
struct MujocoFatal(String);

thread_local! {
    static LAST_WARNING: RefCell<Option<String>> = const { RefCell::new(None) };
}

fn message(msg: *const c_char) -> String {
    if msg.is_null() {
        return String::from("(no message)");
    }
    // SAFETY: MuJoCo passes a NUL-terminated string that lives for the duration of the call.
    unsafe { CStr::from_ptr(msg) }
        .to_string_lossy()
        .into_owned()
}

extern "C-unwind" fn on_error(msg: *const c_char) {
    std::panic::resume_unwind(Box::new(MujocoFatal(message(msg))));
}

extern "C" fn on_warning(msg: *const c_char) {
    let text = message(msg);
    LAST_WARNING.with(|w| *w.borrow_mut() = Some(text));
}

/// Installs the hooks (idempotent, thread-safe).
pub fn install() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let error: extern "C-unwind" fn(*const c_char) = on_error;
        // SAFETY: the two ABIs differ only in whether unwinding out of the callee is allowed; the
        // calling convention and the pointer representation are the same. MuJoCo calls the hook
        // only from `mj_*` functions, which the bindings declare "C-unwind".
        let error: unsafe extern "C" fn(*const c_char) = unsafe { std::mem::transmute(error) };
        // SAFETY: written once, under `Once`, before any model exists; MuJoCo only reads them.
        unsafe {
            raw::mju_user_error = Some(error);
            raw::mju_user_warning = Some(on_warning);
        }
    });
}

/// The last warning text MuJoCo reported on this thread (taken: a second call gives `None`).
pub fn take_last_warning() -> Option<String> {
    LAST_WARNING.with(|w| w.borrow_mut().take())
}

/// Runs an FFI call, converting a MuJoCo error (an unwind from the error hook) into
/// [`MjError::Fatal`]. Other panics continue to unwind.
pub fn guard<T>(during: &'static str, f: impl FnOnce() -> T) -> Result<T, MjError> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(v) => Ok(v),
        Err(payload) => match payload.downcast::<MujocoFatal>() {
            Ok(fatal) => Err(MjError::Fatal {
                during,
                message: fatal.0,
            }),
            Err(other) => std::panic::resume_unwind(other),
        },
    }
}
