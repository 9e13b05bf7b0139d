use std::ptr::NonNull;
use std::sync::Arc;

use crate::handlers::guard;
use crate::model::{count, slice, slice_mut};
use crate::{MjError, Model, N_WARNINGS, raw};

/// Simulation state (`mjData`) for one [`Model`], which it keeps alive.
///
/// After a MuJoCo error (for example its stack overflowing) the data is marked poisoned: the
/// simulation calls return [`MjError::Fatal`] until [`Data::reset`] succeeds.
pub struct Data {
    ptr: NonNull<raw::mjData>,
    model: Arc<Model>,
    poisoned: Option<String>,
}

// SAFETY: a Data owns its mjData exclusively (no aliasing handles exist) and MuJoCo keeps no
// thread-local state tied to it, so it can move between threads. The Arc<Model> it holds is
// Send + Sync. Data is deliberately not Sync: the simulation calls mutate it through &mut self.
unsafe impl Send for Data {}

impl Drop for Data {
    fn drop(&mut self) {
        // SAFETY: allocated by mj_makeData and freed exactly once.
        unsafe { raw::mj_deleteData(self.ptr.as_ptr()) }
    }
}

macro_rules! field {
    ($(#[$doc:meta])* $get:ident, $get_mut:ident, $len:ident) => {
        $(#[$doc])*
        pub fn $get(&self) -> &[f64] {
            // SAFETY: MuJoCo allocated this array with the model's size for the data's lifetime.
            unsafe { slice(self.d().$get, self.model.$len()) }
        }
        $(#[$doc])*
        pub fn $get_mut(&mut self) -> &mut [f64] {
            let len = self.model.$len();
            // SAFETY: as above, and &mut self makes the access exclusive.
            unsafe { slice_mut(self.ptr.as_mut().$get, len) }
        }
    };
}

impl Data {
    /// Allocates data for `model` (`mj_makeData`), in the model's reference state.
    pub fn new(model: Arc<Model>) -> Result<Data, MjError> {
        // SAFETY: a valid, loaded model.
        let ptr = guard("mj_makeData", || unsafe {
            raw::mj_makeData(model.as_ptr())
        })?;
        let ptr = NonNull::new(ptr).ok_or_else(|| MjError::Fatal {
            during: "mj_makeData",
            message: "allocation failed".into(),
        })?;
        Ok(Data {
            ptr,
            model,
            poisoned: None,
        })
    }

    /// The model this data simulates.
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }

    /// The raw data, for direct FFI calls (e.g. a benchmark's plain `mj_step`). Using it is
    /// `unsafe`; while it is in use, no other method of this `Data` may be called.
    pub fn as_mut_ptr(&mut self) -> *mut raw::mjData {
        self.ptr.as_ptr()
    }

    fn d(&self) -> &raw::mjData {
        // SAFETY: valid for self's lifetime.
        unsafe { self.ptr.as_ref() }
    }

    fn call(
        &mut self,
        during: &'static str,
        f: unsafe extern "C-unwind" fn(*const raw::mjModel, *mut raw::mjData),
    ) -> Result<(), MjError> {
        if let Some(message) = &self.poisoned {
            return Err(MjError::Fatal {
                during,
                message: format!("data unusable after an earlier error ({message}); reset it"),
            });
        }
        let (m, d) = (self.model.as_ptr(), self.ptr.as_ptr());
        // SAFETY: m and d are valid and belong together (d was made for m).
        let r = guard(during, || unsafe { f(m, d) });
        if let Err(MjError::Fatal { message, .. }) = &r {
            self.poisoned = Some(message.clone());
        }
        r
    }

    /// `mj_resetData`: back to the model's reference state; clears a poisoned state.
    pub fn reset(&mut self) -> Result<(), MjError> {
        self.poisoned = None;
        self.call("mj_resetData", raw::mj_resetData)
    }
    /// `mj_forward`: all derived quantities for the current state, no integration.
    pub fn forward(&mut self) -> Result<(), MjError> {
        self.call("mj_forward", raw::mj_forward)
    }
    /// `mj_step`: one timestep.
    pub fn step(&mut self) -> Result<(), MjError> {
        self.call("mj_step", raw::mj_step)
    }
    /// `mj_rnePostConstraint`: fills `cacc`, `cfrc_int` and `cfrc_ext` (not done by `mj_step`).
    pub fn rne_post_constraint(&mut self) -> Result<(), MjError> {
        self.call("mj_rnePostConstraint", raw::mj_rnePostConstraint)
    }

    /// Simulation time in seconds.
    pub fn time(&self) -> f64 {
        self.d().time
    }
    /// Sets the simulation time.
    pub fn set_time(&mut self, t: f64) {
        // SAFETY: exclusive access through &mut self.
        unsafe { self.ptr.as_mut().time = t }
    }

    field!(/// Generalised positions (nq).
        qpos, qpos_mut, nq);
    field!(/// Generalised velocities (nv).
        qvel, qvel_mut, nv);
    field!(/// Actuator activations (na).
        act, act_mut, na);
    field!(/// Controls (nu).
        ctrl, ctrl_mut, nu);
    field!(/// Accelerations the constraint solver warm-starts from (nv); written by `mj_forward`.
        qacc_warmstart, qacc_warmstart_mut, nv);
    field!(/// Generalised applied forces (nv).
        qfrc_applied, qfrc_applied_mut, nv);

    /// Body positions in world coordinates, one `[x, y, z]` per body (from the last forward
    /// evaluation, which for RK4 is the last Runge-Kutta stage, not the final qpos).
    pub fn xpos(&self) -> &[[f64; 3]] {
        // SAFETY: xpos holds nbody×3 values, laid out as [f64; 3] rows.
        unsafe { slice(self.d().xpos.cast::<[f64; 3]>(), self.model.nbody()) }
    }
    /// Mutable body positions (for restoring a saved state exactly).
    pub fn xpos_mut(&mut self) -> &mut [[f64; 3]] {
        let n = self.model.nbody();
        // SAFETY: as for xpos; exclusive through &mut self.
        unsafe { slice_mut(self.ptr.as_mut().xpos.cast::<[f64; 3]>(), n) }
    }
    /// External contact forces per body, `[torque xyz, force xyz]` in the com-based frame
    /// (filled by [`Data::rne_post_constraint`]).
    pub fn cfrc_ext(&self) -> &[[f64; 6]] {
        // SAFETY: cfrc_ext holds nbody×6 values, laid out as [f64; 6] rows.
        unsafe { slice(self.d().cfrc_ext.cast::<[f64; 6]>(), self.model.nbody()) }
    }
    /// Applied Cartesian forces per body (nbody × 6).
    pub fn xfrc_applied_mut(&mut self) -> &mut [[f64; 6]] {
        let n = self.model.nbody();
        // SAFETY: xfrc_applied holds nbody×6 values; exclusive through &mut self.
        unsafe { slice_mut(self.ptr.as_mut().xfrc_applied.cast::<[f64; 6]>(), n) }
    }

    /// How often each kind of warning fired since the counters were last cleared (indexed like
    /// [`crate::WARNING_NAMES`]).
    pub fn warning_counts(&self) -> [u32; N_WARNINGS] {
        self.d()
            .warning
            .map(|w| u32::try_from(w.number).unwrap_or(0))
    }
    /// Sum of [`Data::warning_counts`].
    pub fn warning_total(&self) -> u32 {
        self.d()
            .warning
            .iter()
            .map(|w| count(w.number) as u32)
            .sum()
    }
    /// Zeroes the warning counters (they are diagnostics only: the physics never reads them).
    pub fn clear_warnings(&mut self) {
        // SAFETY: exclusive access through &mut self.
        unsafe { self.ptr.as_mut().warning = Default::default() }
    }
}
