use std::ffi::{CString, c_char, c_int};
use std::path::Path;
use std::ptr::NonNull;

use crate::handlers::{self, guard};
use crate::{MjError, check_version, raw};

/// Size of the buffer `mj_loadXML` writes its error message into.
const ERROR_BUF: usize = 1000;

/// A compiled MuJoCo model (`mjModel`), immutable once loaded.
pub struct Model {
    ptr: NonNull<raw::mjModel>,
}

// SAFETY: a Model owns its mjModel exclusively and never mutates it after loading; MuJoCo's
// simulation functions take `const mjModel*`, so moving it to another thread is sound.
unsafe impl Send for Model {}
// SAFETY: shared access is read-only (every method takes &self and only reads), and MuJoCo
// documents one mjModel used by several threads, each with its own mjData, as supported.
unsafe impl Sync for Model {}

impl Drop for Model {
    fn drop(&mut self) {
        // SAFETY: the pointer came from mj_loadXML and is freed exactly once.
        unsafe { raw::mj_deleteModel(self.ptr.as_ptr()) }
    }
}

/// A heap-allocated, zero-initialised `mjVFS` (2 MB: too big for a thread's stack), emptied on drop.
struct Vfs(Box<raw::mjVFS>);

impl Vfs {
    fn new() -> Self {
        // SAFETY: mjVFS is plain data (integers, chars, pointers); all-zero bytes are a valid value.
        let mut vfs = Vfs(unsafe { Box::<raw::mjVFS>::new_zeroed().assume_init() });
        // SAFETY: vfs points to a valid mjVFS.
        unsafe { raw::mj_defaultVFS(&mut *vfs.0) };
        vfs
    }

    /// Adds a file with the given contents.
    fn add(&mut self, name: &CString, bytes: &[u8]) -> Result<(), MjError> {
        let size = c_int::try_from(bytes.len()).map_err(|_| {
            MjError::Invalid(format!("{name:?}: {} bytes is too large", bytes.len()))
        })?;
        // SAFETY: valid VFS and NUL-terminated name.
        let rc = unsafe { raw::mj_makeEmptyFileVFS(&mut *self.0, name.as_ptr(), size) };
        if rc != 0 {
            return Err(MjError::Invalid(format!(
                "mj_makeEmptyFileVFS({name:?}) returned {rc}"
            )));
        }
        // SAFETY: valid VFS and NUL-terminated name.
        let idx = unsafe { raw::mj_findFileVFS(&*self.0, name.as_ptr()) };
        let idx = usize::try_from(idx).map_err(|_| {
            MjError::Invalid(format!("{name:?} not found in the VFS after adding it"))
        })?;
        let dst = self.0.filedata[idx].cast::<u8>();
        if !bytes.is_empty() {
            // SAFETY: mj_makeEmptyFileVFS allocated `size` bytes at `dst`, which cannot overlap
            // the caller's slice.
            unsafe { std::ptr::copy_nonoverlapping(bytes.as_ptr(), dst, bytes.len()) };
        }
        Ok(())
    }
}

impl Drop for Vfs {
    fn drop(&mut self) {
        // SAFETY: frees only the buffers mj_makeEmptyFileVFS allocated.
        unsafe { raw::mj_deleteVFS(&mut *self.0) }
    }
}

impl Model {
    /// Compiles an MJCF (or URDF) file. A missing or invalid file gives [`MjError::Load`] with the
    /// path and MuJoCo's message.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Model, MjError> {
        let path = path.as_ref();
        let shown = path.display().to_string();
        // The OS bytes, not the (lossy) display form, so that any path the OS accepts works.
        let c = CString::new(std::os::unix::ffi::OsStrExt::as_bytes(path.as_os_str()))
            .map_err(|_| MjError::Invalid(format!("path {shown:?} contains a NUL byte")))?;
        Self::load(&c, None, &shown)
    }

    /// Compiles MJCF text held in memory, through MuJoCo's virtual file system. `name` is the file
    /// name MuJoCo sees (and reports in errors), e.g. `"hopper.xml"`.
    pub fn from_xml_str(name: &str, xml: &str) -> Result<Model, MjError> {
        let c = CString::new(name)
            .map_err(|_| MjError::Invalid(format!("model name {name:?} contains a NUL byte")))?;
        if c.as_bytes().len() >= 1000 {
            return Err(MjError::Invalid(format!(
                "model name {name:?} is too long for the VFS"
            )));
        }
        let mut vfs = Vfs::new();
        vfs.add(&c, xml.as_bytes())?;
        Self::load(&c, Some(&vfs), name)
    }

    fn load(file: &CString, vfs: Option<&Vfs>, shown: &str) -> Result<Model, MjError> {
        handlers::install();
        check_version()?;
        let mut err = [0 as c_char; ERROR_BUF];
        let vfs_ptr = vfs.map_or(std::ptr::null(), |v| &*v.0 as *const raw::mjVFS);
        let ptr = guard("mj_loadXML", || {
            // SAFETY: NUL-terminated file name, a valid VFS or null, and a writable buffer of
            // the stated size.
            unsafe { raw::mj_loadXML(file.as_ptr(), vfs_ptr, err.as_mut_ptr(), ERROR_BUF as c_int) }
        })
        .map_err(|e| MjError::Load {
            path: shown.to_string(),
            message: e.to_string(),
        })?;
        match NonNull::new(ptr) {
            Some(ptr) => Ok(Model { ptr }),
            None => {
                // SAFETY: MuJoCo NUL-terminates the buffer; the last byte is a guard.
                err[ERROR_BUF - 1] = 0;
                let msg = unsafe { std::ffi::CStr::from_ptr(err.as_ptr()) };
                Err(MjError::Load {
                    path: shown.to_string(),
                    message: msg.to_string_lossy().trim().to_string(),
                })
            }
        }
    }

    /// The raw model, for read-only FFI calls.
    pub fn as_ptr(&self) -> *const raw::mjModel {
        self.ptr.as_ptr()
    }

    fn m(&self) -> &raw::mjModel {
        // SAFETY: the pointer is valid for the lifetime of self and never mutated.
        unsafe { self.ptr.as_ref() }
    }

    /// Number of generalised coordinates.
    pub fn nq(&self) -> usize {
        count(self.m().nq)
    }
    /// Number of degrees of freedom.
    pub fn nv(&self) -> usize {
        count(self.m().nv)
    }
    /// Number of actuators (controls).
    pub fn nu(&self) -> usize {
        count(self.m().nu)
    }
    /// Number of actuator activations.
    pub fn na(&self) -> usize {
        count(self.m().na)
    }
    /// Number of bodies, including the world body.
    pub fn nbody(&self) -> usize {
        count(self.m().nbody)
    }
    /// Simulation timestep in seconds (`opt.timestep`).
    pub fn timestep(&self) -> f64 {
        self.m().opt.timestep
    }
    /// Reference configuration `qpos0` (nq).
    pub fn qpos0(&self) -> &[f64] {
        // SAFETY: qpos0 holds nq values for the model's lifetime.
        unsafe { slice(self.m().qpos0, self.nq()) }
    }
    /// Control ranges, `[lo, hi]` per actuator (`actuator_ctrlrange`).
    pub fn actuator_ctrlrange(&self) -> &[[f64; 2]] {
        // SAFETY: actuator_ctrlrange holds nu×2 values, laid out as [f64; 2] rows.
        unsafe { slice(self.m().actuator_ctrlrange.cast::<[f64; 2]>(), self.nu()) }
    }
    /// Whether each actuator's control is clamped to its range.
    pub fn actuator_ctrllimited(&self) -> &[u8] {
        // SAFETY: actuator_ctrllimited holds nu bytes.
        unsafe { slice(self.m().actuator_ctrllimited, self.nu()) }
    }

    /// Index of the body with this name.
    pub fn body_id(&self, name: &str) -> Option<usize> {
        let c = CString::new(name).ok()?;
        // SAFETY: valid model and NUL-terminated name; mjOBJ_BODY is a valid object type.
        let id = unsafe {
            raw::mj_name2id(self.as_ptr(), raw::mjtObj_::mjOBJ_BODY as c_int, c.as_ptr())
        };
        usize::try_from(id).ok()
    }
}

/// A MuJoCo size field (never negative) as usize.
pub(crate) fn count(n: c_int) -> usize {
    usize::try_from(n).unwrap_or(0)
}

/// A slice over MuJoCo-owned memory; `len` 0 allows a null pointer.
///
/// # Safety
/// `ptr` must point to `len` initialised values that outlive the returned slice.
pub(crate) unsafe fn slice<'a, T>(ptr: *const T, len: usize) -> &'a [T] {
    if len == 0 || ptr.is_null() {
        &[]
    } else {
        // SAFETY: guaranteed by the caller.
        unsafe { std::slice::from_raw_parts(ptr, len) }
    }
}

/// Mutable counterpart of [`slice`].
///
/// # Safety
/// As for [`slice`], and nothing else may access the memory while the slice lives.
pub(crate) unsafe fn slice_mut<'a, T>(ptr: *mut T, len: usize) -> &'a mut [T] {
    if len == 0 || ptr.is_null() {
        &mut []
    } else {
        // SAFETY: guaranteed by the caller.
        unsafe { std::slice::from_raw_parts_mut(ptr, len) }
    }
}
