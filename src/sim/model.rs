//! [`Model`]: an owned, thread-shareable `mjModel` with named lookups.

use std::ffi::{CStr, CString};
use std::os::raw::{c_char, c_int};
use std::path::Path;
use std::ptr::NonNull;
use std::sync::Once;

use super::error::SimError;
use super::ffi;

/// Size of the buffer MuJoCo writes its compiler error text into.
const ERROR_BUFFER: usize = 1024;

/// Kinds of named model elements that [`Model::id`] can look up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObjectKind {
    Body,
    Joint,
    Geom,
    Site,
    Actuator,
    Camera,
}

impl ObjectKind {
    fn as_mj(self) -> c_int {
        use ffi::mjtObj_::*;
        (match self {
            ObjectKind::Body => mjOBJ_BODY,
            ObjectKind::Joint => mjOBJ_JOINT,
            ObjectKind::Geom => mjOBJ_GEOM,
            ObjectKind::Site => mjOBJ_SITE,
            ObjectKind::Actuator => mjOBJ_ACTUATOR,
            ObjectKind::Camera => mjOBJ_CAMERA,
        }) as c_int
    }

    fn label(self) -> &'static str {
        match self {
            ObjectKind::Body => "body",
            ObjectKind::Joint => "joint",
            ObjectKind::Camera => "camera",
            ObjectKind::Geom => "geom",
            ObjectKind::Site => "site",
            ObjectKind::Actuator => "actuator",
        }
    }
}

/// The MuJoCo joint types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    Free,
    Ball,
    Slide,
    Hinge,
}

/// A joint's place in the state vectors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Joint {
    pub id: usize,
    pub kind: JointKind,
    /// First index of this joint in `qpos`.
    pub qpos_adr: usize,
    /// First index of this joint in `qvel`.
    pub dof_adr: usize,
}

impl Joint {
    /// Number of `qpos` entries the joint owns (7 free, 4 ball, 1 otherwise).
    pub fn qpos_len(&self) -> usize {
        match self.kind {
            JointKind::Free => 7,
            JointKind::Ball => 4,
            _ => 1,
        }
    }
}

/// A compiled MuJoCo model. Immutable after loading, so it is `Send + Sync` and one model can be
/// shared (in an `Arc`) by every worker thread, each with its own [`super::Data`].
pub struct Model {
    ptr: NonNull<ffi::mjModel>,
    source_name: String,
}

// SAFETY: tempdata never mutates an mjModel after mj_loadXML returns, and MuJoCo's simulation
// functions only read it (`const mjModel*`), so concurrent shared access is sound.
unsafe impl Send for Model {}
unsafe impl Sync for Model {}

impl Model {
    /// Compiles an MJCF document held in memory. `name` only labels error messages.
    ///
    /// MuJoCo 2.2.2 has no load-from-string call, so the text goes through a virtual file system.
    pub fn from_xml_str(name: &str, xml: &str) -> Result<Model, SimError> {
        install_message_handlers();
        const VFS_NAME: &CStr = c"model.xml";
        let vfs = VfsBox::new()?;
        let len = c_int::try_from(xml.len()).map_err(|_| SimError::Load {
            source_name: name.to_string(),
            message: format!("MJCF text is too large ({} bytes)", xml.len()),
        })?;
        // SAFETY: the VFS is initialised (VfsBox::new) and lives until the end of this function;
        // the file slot is allocated with exactly `len` bytes before we copy into it.
        let raw = unsafe {
            let v = vfs.as_ptr();
            if ffi::mj_makeEmptyFileVFS(v, VFS_NAME.as_ptr(), len) != 0 {
                return Err(SimError::Alloc {
                    what: "virtual file for the MJCF text",
                });
            }
            let idx = ffi::mj_findFileVFS(v, VFS_NAME.as_ptr());
            let slot = (*v).filedata[idx as usize] as *mut u8;
            std::ptr::copy_nonoverlapping(xml.as_ptr(), slot, xml.len());
            load_xml(VFS_NAME, v, name)
        };
        raw.map(|ptr| Model {
            ptr,
            source_name: name.to_string(),
        })
    }

    /// Compiles an MJCF file from disk (relative includes and meshes resolve from its folder).
    pub fn from_xml_file(path: &Path) -> Result<Model, SimError> {
        install_message_handlers();
        if let Err(source) = std::fs::metadata(path) {
            return Err(SimError::Io {
                path: path.to_path_buf(),
                source,
            });
        }
        let name = path.display().to_string();
        let cpath =
            CString::new(path.as_os_str().as_encoded_bytes()).map_err(|_| SimError::Load {
                source_name: name.clone(),
                message: "path contains a NUL byte".into(),
            })?;
        // SAFETY: a null VFS makes MuJoCo read from disk; cpath outlives the call.
        let ptr = unsafe { load_xml(&cpath, std::ptr::null(), &name)? };
        Ok(Model {
            ptr,
            source_name: name,
        })
    }

    /// Where the model came from (file path or the label given to [`Model::from_xml_str`]).
    pub fn source_name(&self) -> &str {
        &self.source_name
    }

    pub(crate) fn raw(&self) -> &ffi::mjModel {
        // SAFETY: ptr is a valid mjModel for the lifetime of self.
        unsafe { self.ptr.as_ref() }
    }

    pub(crate) fn as_ptr(&self) -> *const ffi::mjModel {
        self.ptr.as_ptr()
    }

    /// Number of generalised coordinates.
    pub fn nq(&self) -> usize {
        self.raw().nq as usize
    }
    /// Number of degrees of freedom.
    pub fn nv(&self) -> usize {
        self.raw().nv as usize
    }
    /// Number of actuators (length of `ctrl`).
    pub fn nu(&self) -> usize {
        self.raw().nu as usize
    }
    /// Number of actuator activations (length of `act`).
    pub fn na(&self) -> usize {
        self.raw().na as usize
    }
    /// Number of bodies, the world body included.
    pub fn nbody(&self) -> usize {
        self.raw().nbody as usize
    }
    /// Number of mocap bodies.
    pub fn nmocap(&self) -> usize {
        self.raw().nmocap as usize
    }
    /// Physics timestep in seconds.
    pub fn timestep(&self) -> f64 {
        self.raw().opt.timestep
    }

    /// The model's reference configuration `qpos0` (the pose `mj_resetData` restores).
    pub fn qpos0(&self) -> &[f64] {
        // SAFETY: qpos0 has nq entries and lives as long as the model.
        unsafe { std::slice::from_raw_parts(self.raw().qpos0, self.nq()) }
    }

    /// A named geom's position in its body's frame and its size parameters (`geom_pos`,
    /// `geom_size`): for a world geom, where it sits and how large it is.
    pub fn geom_pos_size(&self, name: &str) -> Result<([f64; 3], [f64; 3]), SimError> {
        let id = self.id(ObjectKind::Geom, name)?;
        let m = self.raw();
        // SAFETY: id < ngeom (mj_name2id found it), and both arrays hold 3 entries per geom.
        let (pos, size) = unsafe {
            (
                std::slice::from_raw_parts(m.geom_pos.add(3 * id), 3),
                std::slice::from_raw_parts(m.geom_size.add(3 * id), 3),
            )
        };
        Ok(([pos[0], pos[1], pos[2]], [size[0], size[1], size[2]]))
    }

    /// Looks up the index of a named element.
    pub fn id(&self, kind: ObjectKind, name: &str) -> Result<usize, SimError> {
        let unknown = || SimError::UnknownName {
            kind: kind.label(),
            name: name.to_string(),
        };
        let cname = CString::new(name).map_err(|_| unknown())?;
        // SAFETY: the model is valid and cname is NUL-terminated.
        let id = unsafe { ffi::mj_name2id(self.as_ptr(), kind.as_mj(), cname.as_ptr()) };
        usize::try_from(id).map_err(|_| unknown())
    }

    /// The name of element `id` of `kind`, if it has one.
    pub fn name_of(&self, kind: ObjectKind, id: usize) -> Option<String> {
        // SAFETY: mj_id2name returns null or a NUL-terminated string owned by the model.
        unsafe {
            let p = ffi::mj_id2name(self.as_ptr(), kind.as_mj(), id as c_int);
            (!p.is_null()).then(|| CStr::from_ptr(p).to_string_lossy().into_owned())
        }
    }

    /// A joint's type and addresses in `qpos` / `qvel`.
    pub fn joint(&self, name: &str) -> Result<Joint, SimError> {
        let id = self.id(ObjectKind::Joint, name)?;
        let m = self.raw();
        // SAFETY: id < njnt, so the per-joint arrays are in bounds.
        let (ty, qpos_adr, dof_adr) = unsafe {
            (
                *m.jnt_type.add(id),
                *m.jnt_qposadr.add(id),
                *m.jnt_dofadr.add(id),
            )
        };
        let kind = match ty as u32 {
            ffi::mjtJoint_::mjJNT_FREE => JointKind::Free,
            ffi::mjtJoint_::mjJNT_BALL => JointKind::Ball,
            ffi::mjtJoint_::mjJNT_SLIDE => JointKind::Slide,
            _ => JointKind::Hinge,
        };
        Ok(Joint {
            id,
            kind,
            qpos_adr: qpos_adr as usize,
            dof_adr: dof_adr as usize,
        })
    }

    /// `[lo, hi]` control range of every actuator (`±inf` where the actuator is not ctrl-limited).
    pub fn ctrl_ranges(&self) -> Vec<(f64, f64)> {
        let m = self.raw();
        (0..self.nu())
            .map(|i| {
                // SAFETY: i < nu; ctrlrange is nu x 2.
                unsafe {
                    if *m.actuator_ctrllimited.add(i) != 0 {
                        (
                            *m.actuator_ctrlrange.add(2 * i),
                            *m.actuator_ctrlrange.add(2 * i + 1),
                        )
                    } else {
                        (f64::NEG_INFINITY, f64::INFINITY)
                    }
                }
            })
            .collect()
    }

    /// The joint that actuator `id` drives, if it drives one.
    pub fn actuator_joint(&self, id: usize) -> Option<usize> {
        let m = self.raw();
        if id >= self.nu() {
            return None;
        }
        // SAFETY: id < nu; trntype is nu, trnid is nu x 2.
        unsafe {
            let ty = *m.actuator_trntype.add(id) as u32;
            (ty == ffi::mjtTrn_::mjTRN_JOINT).then(|| *m.actuator_trnid.add(2 * id) as usize)
        }
    }
}

impl Drop for Model {
    fn drop(&mut self) {
        // SAFETY: ptr came from mj_loadXML and is freed exactly once.
        unsafe { ffi::mj_deleteModel(self.ptr.as_ptr()) }
    }
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model")
            .field("source", &self.source_name)
            .field("nq", &self.nq())
            .field("nv", &self.nv())
            .field("nu", &self.nu())
            .finish()
    }
}

/// Calls `mj_loadXML` and turns a null result into MuJoCo's error text.
///
/// # Safety
/// `vfs` must be null or point to an initialised VFS that outlives the call.
unsafe fn load_xml(
    file: &CStr,
    vfs: *const ffi::mjVFS,
    source_name: &str,
) -> Result<NonNull<ffi::mjModel>, SimError> {
    let mut err = vec![0 as c_char; ERROR_BUFFER];
    let ptr = ffi::mj_loadXML(file.as_ptr(), vfs, err.as_mut_ptr(), ERROR_BUFFER as c_int);
    NonNull::new(ptr).ok_or_else(|| {
        let message = CStr::from_ptr(err.as_ptr())
            .to_string_lossy()
            .trim()
            .to_string();
        SimError::Load {
            source_name: source_name.to_string(),
            message: if message.is_empty() {
                "unknown error".into()
            } else {
                message
            },
        }
    })
}

/// A heap-allocated `mjVFS` (about 2 MB: too big for a thread's stack), freed on drop.
struct VfsBox(NonNull<ffi::mjVFS>);

impl VfsBox {
    fn new() -> Result<VfsBox, SimError> {
        let layout = std::alloc::Layout::new::<ffi::mjVFS>();
        // SAFETY: mjVFS is plain C data for which all-zero bytes are valid; mj_defaultVFS then
        // initialises it.
        unsafe {
            let p = std::alloc::alloc_zeroed(layout) as *mut ffi::mjVFS;
            let p = NonNull::new(p).ok_or(SimError::Alloc { what: "MuJoCo VFS" })?;
            ffi::mj_defaultVFS(p.as_ptr());
            Ok(VfsBox(p))
        }
    }
    fn as_ptr(&self) -> *mut ffi::mjVFS {
        self.0.as_ptr()
    }
}

impl Drop for VfsBox {
    fn drop(&mut self) {
        // SAFETY: frees the VFS's file buffers, then the struct allocated in `new`.
        unsafe {
            ffi::mj_deleteVFS(self.0.as_ptr());
            std::alloc::dealloc(
                self.0.as_ptr() as *mut u8,
                std::alloc::Layout::new::<ffi::mjVFS>(),
            );
        }
    }
}

/// Routes MuJoCo's warnings to stderr (by default it prints them to stdout and appends them to
/// MUJOCO_LOG.TXT in the working directory, which would corrupt `--json` output).
fn install_message_handlers() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // SAFETY: the hooks are plain global function pointers, set once before any simulation.
        unsafe {
            ffi::mju_user_warning = Some(on_warning);
            ffi::mju_user_error = Some(on_error);
        }
    });
}

/// MuJoCo's warning hook: the text goes to stderr.
///
/// # Safety
/// MuJoCo calls it with a non-null, NUL-terminated message that lives for the call.
unsafe extern "C" fn on_warning(msg: *const c_char) {
    use std::io::Write;
    // SAFETY: per this function's contract, msg is a valid C string for the call.
    let text = CStr::from_ptr(msg).to_string_lossy();
    let _ = writeln!(std::io::stderr(), "MuJoCo warning: {text}");
}

/// MuJoCo's errors are fatal (its default handler exits); we only make the text go to stderr and
/// exit with the simulator exit code. Unwinding across the C frames is not allowed.
///
/// # Safety
/// MuJoCo calls it with a non-null, NUL-terminated message that lives for the call.
unsafe extern "C" fn on_error(msg: *const c_char) {
    use std::io::Write;
    // SAFETY: per this function's contract, msg is a valid C string for the call.
    let text = CStr::from_ptr(msg).to_string_lossy();
    let _ = writeln!(std::io::stderr(), "MuJoCo fatal error: {text}");
    std::process::exit(crate::EXIT_SIM);
}
