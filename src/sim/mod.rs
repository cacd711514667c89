//! In-process MuJoCo through its C API.
//!
//! All `unsafe` code that touches MuJoCo lives in this module. [`Model`] owns an `mjModel` and is shared
//! read-only across threads (MuJoCo's step functions take `const mjModel*`); [`Data`] owns one
//! `mjData` and belongs to one thread at a time, so rollouts parallelise with one `Data` per worker.

mod data;
mod error;
mod ffi;
mod model;
mod render;

pub use data::{Data, SimState};
pub use error::SimError;
pub use model::{Joint, JointKind, Model, ObjectKind};
pub use render::{Camera, Frame, RenderError, Renderer};

/// The MuJoCo library version this process is linked against (222 for 2.2.2).
pub fn mujoco_version() -> i32 {
    // SAFETY: mj_version reads a compile-time constant inside libmujoco.
    unsafe { ffi::mj_version() }
}

/// The file the MuJoCo library was loaded from (the shared object holding `mj_version`).
pub fn mujoco_library_path() -> Option<std::path::PathBuf> {
    // SAFETY: Dl_info is plain C data (pointers and integers) for which all-zero bytes are a
    // valid value; dladdr overwrites it.
    let mut info: libc::Dl_info = unsafe { std::mem::zeroed() };
    // SAFETY: dladdr only reads the loader's tables for an address inside a loaded object; the
    // returned name points into them and is copied before this function returns.
    let found = unsafe { libc::dladdr(ffi::mj_version as *const libc::c_void, &mut info) };
    if found == 0 || info.dli_fname.is_null() {
        return None;
    }
    // SAFETY: dli_fname was checked non-null above and is a NUL-terminated string in the
    // loader's tables, which outlive this call; it is copied into a PathBuf at once.
    let name = unsafe { std::ffi::CStr::from_ptr(info.dli_fname) };
    let path = std::path::PathBuf::from(name.to_string_lossy().into_owned());
    Some(std::fs::canonicalize(&path).unwrap_or(path))
}

/// The MuJoCo version of the headers tempdata was compiled against.
pub const HEADER_VERSION: u32 = ffi::mjVERSION_HEADER;
