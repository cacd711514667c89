//! In-process MuJoCo through its C API.
//!
//! All `unsafe` code of tempdata lives in this module. [`Model`] owns an `mjModel` and is shared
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

/// The MuJoCo version of the headers tempdata was compiled against.
pub const HEADER_VERSION: u32 = ffi::mjVERSION_HEADER;
