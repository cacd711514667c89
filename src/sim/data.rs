//! [`Data`]: one simulation state (`mjData`) tied to a shared [`Model`].

use std::ptr::NonNull;
use std::sync::Arc;

use super::error::SimError;
use super::ffi;
use super::model::{Model, ObjectKind};

/// Everything needed to put a simulation back exactly where it was: restoring a `SimState` and
/// stepping gives bit-identical results to never having left (the solver warm start included).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SimState {
    pub time: f64,
    pub qpos: Vec<f64>,
    pub qvel: Vec<f64>,
    pub act: Vec<f64>,
    pub ctrl: Vec<f64>,
    /// The constraint solver's warm start; without it a restored run drifts in the last bits.
    pub qacc_warmstart: Vec<f64>,
    pub mocap_pos: Vec<f64>,
    pub mocap_quat: Vec<f64>,
}

/// A simulation state for one model. `Send` (move it to a worker) but not `Sync`: each thread
/// steps its own `Data`.
pub struct Data {
    ptr: NonNull<ffi::mjData>,
    model: Arc<Model>,
}

// SAFETY: an mjData is only touched through &mut self (or &self for reads) of its one owner; the
// model it points into is immutable and Sync.
unsafe impl Send for Data {}

macro_rules! array_accessors {
    ($(#[$doc:meta] $get:ident, $get_mut:ident, $field:ident, $len:expr;)*) => {$(
        #[$doc]
        pub fn $get(&self) -> &[f64] {
            let len = $len(self.model.raw());
            // SAFETY: MuJoCo allocates this field with `len` entries for the data's model.
            unsafe { std::slice::from_raw_parts(self.raw().$field, len) }
        }
        #[$doc]
        pub fn $get_mut(&mut self) -> &mut [f64] {
            let len = $len(self.model.raw());
            // SAFETY: as above, and &mut self gives exclusive access.
            unsafe { std::slice::from_raw_parts_mut(self.raw_mut().$field, len) }
        }
    )*};
}

fn nq(m: &ffi::mjModel) -> usize {
    m.nq as usize
}
fn nv(m: &ffi::mjModel) -> usize {
    m.nv as usize
}
fn nu(m: &ffi::mjModel) -> usize {
    m.nu as usize
}
fn na(m: &ffi::mjModel) -> usize {
    m.na as usize
}
fn mocap3(m: &ffi::mjModel) -> usize {
    3 * m.nmocap as usize
}
fn mocap4(m: &ffi::mjModel) -> usize {
    4 * m.nmocap as usize
}

impl Data {
    /// Allocates a fresh state at the model's reference pose.
    pub fn new(model: Arc<Model>) -> Result<Data, SimError> {
        // SAFETY: the model pointer is valid; a null result means allocation failed.
        let ptr = unsafe { ffi::mj_makeData(model.as_ptr()) };
        let ptr = NonNull::new(ptr).ok_or(SimError::Alloc { what: "mjData" })?;
        Ok(Data { ptr, model })
    }

    /// The model this state belongs to.
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }

    pub(crate) fn as_mut_ptr(&mut self) -> *mut ffi::mjData {
        self.ptr.as_ptr()
    }

    fn raw(&self) -> &ffi::mjData {
        // SAFETY: ptr is valid for the lifetime of self.
        unsafe { self.ptr.as_ref() }
    }
    fn raw_mut(&mut self) -> &mut ffi::mjData {
        // SAFETY: ptr is valid and &mut self is exclusive.
        unsafe { self.ptr.as_mut() }
    }

    array_accessors! {
        /// Generalised positions (length nq).
        qpos, qpos_mut, qpos, nq;
        /// Generalised velocities (length nv).
        qvel, qvel_mut, qvel, nv;
        /// Actuator controls (length nu).
        ctrl, ctrl_mut, ctrl, nu;
        /// Actuator activations (length na).
        act, act_mut, act, na;
        /// Generalised accelerations of the last step (length nv).
        qacc, qacc_mut, qacc, nv;
        /// Solver warm start (length nv).
        qacc_warmstart, qacc_warmstart_mut, qacc_warmstart, nv;
        /// Bias forces of the last forward pass: gravity, Coriolis, centrifugal (length nv).
        qfrc_bias, qfrc_bias_mut, qfrc_bias, nv;
        /// Applied generalised forces (length nv).
        qfrc_applied, qfrc_applied_mut, qfrc_applied, nv;
        /// Mocap body positions (nmocap x 3).
        mocap_pos, mocap_pos_mut, mocap_pos, mocap3;
        /// Mocap body orientations (nmocap x 4).
        mocap_quat, mocap_quat_mut, mocap_quat, mocap4;
    }

    /// Simulation time in seconds.
    pub fn time(&self) -> f64 {
        self.raw().time
    }

    /// Advances the simulation by one timestep. Fails if MuJoCo found NaN/inf in the state or the
    /// accelerations (it then resets the state itself, so the run cannot silently continue).
    pub fn step(&mut self) -> Result<(), SimError> {
        // SAFETY: model and data are valid and belong together.
        unsafe { ffi::mj_step(self.model.as_ptr(), self.ptr.as_ptr()) };
        self.check_warnings()
    }

    /// `mj_step` with no instability check: only for measuring MuJoCo's own cost beside ours.
    pub fn step_unchecked(&mut self) {
        // SAFETY: model and data are valid and belong together.
        unsafe { ffi::mj_step(self.model.as_ptr(), self.ptr.as_ptr()) };
    }

    /// Recomputes every derived quantity (positions, contacts, ...) for the current state.
    pub fn forward(&mut self) {
        // SAFETY: model and data are valid and belong together.
        unsafe { ffi::mj_forward(self.model.as_ptr(), self.ptr.as_ptr()) }
    }

    /// Resets to the model's reference pose with zero velocity, time 0 and cleared warnings.
    pub fn reset(&mut self) {
        // SAFETY: model and data are valid and belong together.
        unsafe { ffi::mj_resetData(self.model.as_ptr(), self.ptr.as_ptr()) }
    }

    fn check_warnings(&mut self) -> Result<(), SimError> {
        use ffi::mjtWarning_::*;
        let bad = [
            (mjWARN_BADQACC, "bad qacc"),
            (mjWARN_BADQVEL, "bad qvel"),
            (mjWARN_BADQPOS, "bad qpos"),
            (mjWARN_BADCTRL, "bad ctrl"),
        ];
        for (idx, what) in bad {
            let stat = &mut self.raw_mut().warning[idx as usize];
            if stat.number > 0 {
                stat.number = 0;
                let time = self.time();
                return Err(SimError::Unstable {
                    time,
                    what: what.to_string(),
                });
            }
        }
        Ok(())
    }

    /// World position of a body's frame (after `forward` or `step`).
    pub fn body_xpos(&self, body: usize) -> [f64; 3] {
        assert!(body < self.model.nbody(), "body index {body} out of range");
        // SAFETY: xpos is nbody x 3 and body < nbody.
        unsafe { read3(self.raw().xpos.add(3 * body)) }
    }

    /// World position of a site (after `forward` or `step`).
    pub fn site_xpos(&self, site: usize) -> [f64; 3] {
        assert!(
            site < self.model.raw().nsite as usize,
            "site index {site} out of range"
        );
        // SAFETY: site_xpos is nsite x 3 and site < nsite.
        unsafe { read3(self.raw().site_xpos.add(3 * site)) }
    }

    /// World orientation of a site as a row-major 3x3 rotation matrix (columns: the site's axes).
    pub fn site_xmat(&self, site: usize) -> [f64; 9] {
        assert!(
            site < self.model.raw().nsite as usize,
            "site index {site} out of range"
        );
        // SAFETY: site_xmat is nsite x 9 and site < nsite.
        unsafe { std::array::from_fn(|i| *self.raw().site_xmat.add(9 * site + i)) }
    }

    /// The site's translational and rotational Jacobians (each 3 x nv, row-major) at the current
    /// state (after `forward` or `step`).
    pub fn site_jacobian(&mut self, site: usize) -> (Vec<f64>, Vec<f64>) {
        assert!(
            site < self.model.raw().nsite as usize,
            "site index {site} out of range"
        );
        let nv = self.model.nv();
        let (mut jacp, mut jacr) = (vec![0.0; 3 * nv], vec![0.0; 3 * nv]);
        // SAFETY: both buffers hold 3 x nv doubles, site < nsite, and model/data match.
        unsafe {
            ffi::mj_jacSite(
                self.model.as_ptr(),
                self.ptr.as_ptr(),
                jacp.as_mut_ptr(),
                jacr.as_mut_ptr(),
                site as i32,
            )
        };
        (jacp, jacr)
    }

    /// World position of a named body.
    pub fn body_xpos_by_name(&self, name: &str) -> Result<[f64; 3], SimError> {
        Ok(self.body_xpos(self.model.id(ObjectKind::Body, name)?))
    }

    /// Number of active contacts after the last step / forward.
    pub fn ncon(&self) -> usize {
        self.raw().ncon as usize
    }

    /// The geom pairs of the active contacts.
    pub fn contact_pairs(&self) -> Vec<(usize, usize)> {
        let d = self.raw();
        // SAFETY: contact holds ncon valid entries after forward / step.
        (0..d.ncon as usize)
            .map(|i| unsafe {
                let c = &*d.contact.add(i);
                (c.geom1 as usize, c.geom2 as usize)
            })
            .collect()
    }

    /// Copies out the full state.
    pub fn state(&self) -> SimState {
        SimState {
            time: self.time(),
            qpos: self.qpos().to_vec(),
            qvel: self.qvel().to_vec(),
            act: self.act().to_vec(),
            ctrl: self.ctrl().to_vec(),
            qacc_warmstart: self.qacc_warmstart().to_vec(),
            mocap_pos: self.mocap_pos().to_vec(),
            mocap_quat: self.mocap_quat().to_vec(),
        }
    }

    /// Restores a state taken with [`Data::state`] and recomputes derived quantities.
    pub fn set_state(&mut self, s: &SimState) -> Result<(), SimError> {
        self.write_state(s)?;
        self.forward();
        // mj_forward stores its own solution as the next warm start: put the saved one back
        // after it, so the next mj_step starts its solver exactly where the saved run would have.
        self.qacc_warmstart_mut().copy_from_slice(&s.qacc_warmstart);
        Ok(())
    }

    /// Writes a state without recomputing derived quantities: for callers that change it
    /// further and call [`Data::forward`] themselves. Much cheaper than [`Data::reset`], which
    /// clears MuJoCo's whole work arena.
    pub fn write_state(&mut self, s: &SimState) -> Result<(), SimError> {
        // Validate every field before writing any, so a bad state leaves the data untouched.
        let m = self.model.raw();
        let fields: [(&'static str, &[f64], usize); 7] = [
            ("qpos", &s.qpos, nq(m)),
            ("qvel", &s.qvel, nv(m)),
            ("act", &s.act, na(m)),
            ("ctrl", &s.ctrl, nu(m)),
            ("qacc_warmstart", &s.qacc_warmstart, nv(m)),
            ("mocap_pos", &s.mocap_pos, mocap3(m)),
            ("mocap_quat", &s.mocap_quat, mocap4(m)),
        ];
        for (field, src, expected) in fields {
            if src.len() != expected {
                return Err(SimError::StateShape {
                    field,
                    expected,
                    got: src.len(),
                });
            }
            if let Some((index, &value)) = src.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(SimError::NonFinite {
                    field,
                    index,
                    value,
                });
            }
        }
        if !s.time.is_finite() {
            return Err(SimError::NonFinite {
                field: "time",
                index: 0,
                value: s.time,
            });
        }
        self.qpos_mut().copy_from_slice(&s.qpos);
        self.qvel_mut().copy_from_slice(&s.qvel);
        self.act_mut().copy_from_slice(&s.act);
        self.ctrl_mut().copy_from_slice(&s.ctrl);
        self.mocap_pos_mut().copy_from_slice(&s.mocap_pos);
        self.mocap_quat_mut().copy_from_slice(&s.mocap_quat);
        self.qacc_warmstart_mut().copy_from_slice(&s.qacc_warmstart);
        self.raw_mut().time = s.time;
        Ok(())
    }
}

impl Drop for Data {
    fn drop(&mut self) {
        // SAFETY: ptr came from mj_makeData and is freed exactly once.
        unsafe { ffi::mj_deleteData(self.ptr.as_ptr()) }
    }
}

/// # Safety
/// `p` must point to three readable f64s.
unsafe fn read3(p: *const f64) -> [f64; 3] {
    [*p, *p.add(1), *p.add(2)]
}
