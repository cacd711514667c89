//! Off-screen rendering: an OSMesa GL context made in-process, drawn into by MuJoCo's own
//! `mjv`/`mjr` renderer. No display, X server or window system is involved.
//!
//! One [`Renderer`] owns one GL context, one `mjvScene` and one `mjrContext`. GL contexts are bound
//! to the thread that makes them current, so a renderer is neither `Send` nor `Sync`: make one per
//! worker thread (several may live in one process, on one thread or on many).

use std::ffi::CString;
use std::os::raw::{c_int, c_uint, c_void};
use std::ptr::NonNull;
use std::sync::Arc;

use super::data::{Data, SimState};
use super::error::SimError;
use super::ffi;
use super::model::{Model, ObjectKind};

// The three OSMesa entry points we need (GL/osmesa.h). Linking libOSMesa (and not libGL) matters:
// MuJoCo's GL loader finds `OSMesaGetProcAddress` among the loaded libraries at mjr_makeContext.
#[link(name = "OSMesa")]
extern "C" {
    fn OSMesaCreateContextExt(
        format: c_uint,
        depth_bits: c_int,
        stencil_bits: c_int,
        accum_bits: c_int,
        sharelist: *mut c_void,
    ) -> *mut c_void;
    fn OSMesaMakeCurrent(
        ctx: *mut c_void,
        buffer: *mut c_void,
        kind: c_uint,
        width: c_int,
        height: c_int,
    ) -> u8;
    fn OSMesaDestroyContext(ctx: *mut c_void);
}

const OSMESA_RGBA: c_uint = 0x1908;
const GL_UNSIGNED_BYTE: c_uint = 0x1401;
/// OSMesa's own colour buffer: MuJoCo renders into its off-screen framebuffer object, so this
/// only has to exist.
const DUMMY_BUFFER_SIDE: usize = 8;
/// Room for every model geom plus decorations and user markers.
const MAX_SCENE_GEOMS: c_int = 2000;

/// Where the camera looks from.
#[derive(Debug, Clone, PartialEq)]
pub enum Camera {
    /// A free camera orbiting `lookat` (MuJoCo's azimuth/elevation in degrees).
    Free {
        lookat: [f64; 3],
        distance: f64,
        azimuth: f64,
        elevation: f64,
    },
    /// A free camera that follows a body's centre of mass.
    Tracking {
        body: String,
        distance: f64,
        azimuth: f64,
        elevation: f64,
    },
    /// A camera defined in the model.
    Fixed { name: String },
}

/// An RGB image, rows top to bottom, 3 bytes per pixel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

impl Frame {
    /// The pixel at column `x`, row `y` (row 0 at the top).
    pub fn pixel(&self, x: usize, y: usize) -> [u8; 3] {
        let i = 3 * (y * self.width + x);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
}

/// Errors of the renderer: GL context creation, sizes, cameras.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(
        "OSMesa could not create a GL context (is libosmesa6 installed? `make deps` installs it)"
    )]
    Context,
    #[error("OSMesa could not make its GL context current")]
    MakeCurrent,
    #[error("frame {width}x{height} is larger than {model}'s off-screen buffer {max_w}x{max_h} (raise <visual><global offwidth offheight>)")]
    TooLarge {
        model: String,
        width: usize,
        height: usize,
        max_w: usize,
        max_h: usize,
    },
    #[error("frame size {width}x{height}: both sides must be at least 1")]
    Empty { width: usize, height: usize },
    #[error(transparent)]
    Sim(#[from] SimError),
}

crate::error_kind!(RenderError);

impl RenderError {
    pub fn kind(&self) -> crate::ErrorKind {
        match self {
            RenderError::TooLarge { .. } | RenderError::Empty { .. } => crate::ErrorKind::Usage,
            RenderError::Sim(e) => e.kind(),
            RenderError::Context | RenderError::MakeCurrent => crate::ErrorKind::Internal,
        }
    }
}

/// An off-screen renderer for one model.
pub struct Renderer {
    gl: NonNull<c_void>,
    _gl_buffer: Vec<u8>,
    scene: Box<ffi::mjvScene>,
    context: Box<ffi::mjrContext>,
    option: Box<ffi::mjvOption>,
    data: Data,
    width: usize,
    height: usize,
}

impl Renderer {
    /// A renderer making `width` x `height` frames of `model`.
    pub fn new(model: Arc<Model>, width: usize, height: usize) -> Result<Renderer, RenderError> {
        if width == 0 || height == 0 {
            return Err(RenderError::Empty { width, height });
        }
        let data = Data::new(model.clone())?;
        let mut gl_buffer = vec![0u8; 4 * DUMMY_BUFFER_SIDE * DUMMY_BUFFER_SIDE];
        // SAFETY: plain constructor; a null result is reported.
        let gl = NonNull::new(unsafe {
            OSMesaCreateContextExt(OSMESA_RGBA, 24, 8, 0, std::ptr::null_mut())
        })
        .ok_or(RenderError::Context)?;
        // SAFETY: gl is a live context and gl_buffer outlives it (both owned by the renderer).
        let current = unsafe {
            OSMesaMakeCurrent(
                gl.as_ptr(),
                gl_buffer.as_mut_ptr().cast(),
                GL_UNSIGNED_BYTE,
                DUMMY_BUFFER_SIDE as c_int,
                DUMMY_BUFFER_SIDE as c_int,
            )
        };
        if current == 0 {
            // SAFETY: gl came from OSMesaCreateContextExt and is destroyed once.
            unsafe { OSMesaDestroyContext(gl.as_ptr()) };
            return Err(RenderError::MakeCurrent);
        }
        // SAFETY: the structs are plain C data that MuJoCo's default/make functions initialise;
        // zeroed memory is a valid starting point for all of them.
        let (mut scene, context, mut option) = unsafe {
            let mut scene: Box<ffi::mjvScene> = Box::new_zeroed().assume_init();
            let mut context: Box<ffi::mjrContext> = Box::new_zeroed().assume_init();
            let mut option: Box<ffi::mjvOption> = Box::new_zeroed().assume_init();
            ffi::mjv_defaultScene(&mut *scene);
            ffi::mjv_defaultOption(&mut *option);
            ffi::mjr_defaultContext(&mut *context);
            ffi::mjv_makeScene(model.as_ptr(), &mut *scene, MAX_SCENE_GEOMS);
            ffi::mjr_makeContext(
                model.as_ptr(),
                &mut *context,
                ffi::mjtFontScale_::mjFONTSCALE_150 as c_int,
            );
            ffi::mjr_setBuffer(ffi::mjtFramebuffer_::mjFB_OFFSCREEN as c_int, &mut *context);
            (scene, context, option)
        };
        // Shadows and reflections cost 10-40x on the software rasteriser and add nothing to a
        // policy video (measured with `tempdata bench render`).
        scene.flags[ffi::mjtRndFlag_::mjRND_SHADOW as usize] = 0;
        scene.flags[ffi::mjtRndFlag_::mjRND_REFLECTION as usize] = 0;
        option.flags[ffi::mjtVisFlag_::mjVIS_STATIC as usize] = 1;
        let renderer = Renderer {
            gl,
            _gl_buffer: gl_buffer,
            scene,
            context,
            option,
            data,
            width,
            height,
        };
        let (max_w, max_h) = (
            renderer.context.offWidth as usize,
            renderer.context.offHeight as usize,
        );
        if width > max_w || height > max_h {
            return Err(RenderError::TooLarge {
                model: model.source_name().to_string(),
                width,
                height,
                max_w,
                max_h,
            });
        }
        Ok(renderer)
    }

    pub fn width(&self) -> usize {
        self.width
    }
    pub fn height(&self) -> usize {
        self.height
    }

    /// Renders the model in `state` (kinematics are recomputed first) from `camera`, with
    /// optional text in the top-left corner.
    pub fn render(
        &mut self,
        state: &SimState,
        camera: &Camera,
        overlay: Option<&str>,
    ) -> Result<Frame, RenderError> {
        self.data.write_state(state)?;
        // Positions only: rendering needs no dynamics.
        // SAFETY: model and data belong together.
        unsafe { ffi::mj_kinematics(self.data.model().as_ptr(), self.data.as_mut_ptr()) };
        self.render_current(camera, overlay)
    }

    fn render_current(
        &mut self,
        camera: &Camera,
        overlay: Option<&str>,
    ) -> Result<Frame, RenderError> {
        let model = self.data.model().clone();
        let mut cam = Self::mj_camera(&model, camera)?;
        let viewport = ffi::mjrRect {
            left: 0,
            bottom: 0,
            width: self.width as c_int,
            height: self.height as c_int,
        };
        let mut rgb = vec![0u8; 3 * self.width * self.height];
        let text =
            overlay.map(|t| CString::new(t.replace('\0', " ")).expect("invariant: NULs replaced"));
        // SAFETY: the context is ours and made current on this thread before any GL call; scene,
        // context and option were initialised in `new` for this model; rgb has w*h*3 bytes.
        unsafe {
            if OSMesaMakeCurrent(
                self.gl.as_ptr(),
                self._gl_buffer.as_ptr() as *mut c_void,
                GL_UNSIGNED_BYTE,
                DUMMY_BUFFER_SIDE as c_int,
                DUMMY_BUFFER_SIDE as c_int,
            ) == 0
            {
                return Err(RenderError::MakeCurrent);
            }
            ffi::mjv_updateScene(
                model.as_ptr(),
                self.data.as_mut_ptr(),
                &*self.option,
                std::ptr::null(),
                &mut cam,
                ffi::mjtCatBit_::mjCAT_ALL as c_int,
                &mut *self.scene,
            );
            ffi::mjr_render(viewport, &mut *self.scene, &*self.context);
            if let Some(text) = &text {
                ffi::mjr_overlay(
                    ffi::mjtFont_::mjFONT_NORMAL as c_int,
                    ffi::mjtGridPos_::mjGRID_TOPLEFT as c_int,
                    viewport,
                    text.as_ptr(),
                    std::ptr::null(),
                    &*self.context,
                );
            }
            ffi::mjr_readPixels(
                rgb.as_mut_ptr(),
                std::ptr::null_mut(),
                viewport,
                &*self.context,
            );
        }
        flip_rows(&mut rgb, 3 * self.width);
        Ok(Frame {
            width: self.width,
            height: self.height,
            rgb,
        })
    }

    fn mj_camera(model: &Model, camera: &Camera) -> Result<ffi::mjvCamera, RenderError> {
        let mut cam = ffi::mjvCamera::default();
        // SAFETY: fills a plain struct.
        unsafe { ffi::mjv_defaultCamera(&mut cam) };
        match camera {
            Camera::Free {
                lookat,
                distance,
                azimuth,
                elevation,
            } => {
                cam.type_ = ffi::mjtCamera_::mjCAMERA_FREE as c_int;
                cam.lookat = *lookat;
                (cam.distance, cam.azimuth, cam.elevation) = (*distance, *azimuth, *elevation);
            }
            Camera::Tracking {
                body,
                distance,
                azimuth,
                elevation,
            } => {
                cam.type_ = ffi::mjtCamera_::mjCAMERA_TRACKING as c_int;
                cam.trackbodyid = model.id(ObjectKind::Body, body)? as c_int;
                // mjv_updateScene moves lookat to the body's subtree centre of mass.
                (cam.distance, cam.azimuth, cam.elevation) = (*distance, *azimuth, *elevation);
            }
            Camera::Fixed { name } => {
                cam.type_ = ffi::mjtCamera_::mjCAMERA_FIXED as c_int;
                cam.fixedcamid = model.id(ObjectKind::Camera, name)? as c_int;
            }
        }
        Ok(cam)
    }
}

impl Drop for Renderer {
    fn drop(&mut self) {
        // SAFETY: each object was made in `new` and is freed exactly once; the GL context must be
        // current while MuJoCo deletes its GL objects, and is destroyed last.
        unsafe {
            OSMesaMakeCurrent(
                self.gl.as_ptr(),
                self._gl_buffer.as_mut_ptr().cast(),
                GL_UNSIGNED_BYTE,
                DUMMY_BUFFER_SIDE as c_int,
                DUMMY_BUFFER_SIDE as c_int,
            );
            ffi::mjr_freeContext(&mut *self.context);
            ffi::mjv_freeScene(&mut *self.scene);
            OSMesaDestroyContext(self.gl.as_ptr());
        }
    }
}

/// glReadPixels returns the bottom row first; images are stored top row first.
fn flip_rows(buf: &mut [u8], row_bytes: usize) {
    let rows = buf.len() / row_bytes;
    for r in 0..rows / 2 {
        let (top, bottom) = buf.split_at_mut((rows - 1 - r) * row_bytes);
        top[r * row_bytes..(r + 1) * row_bytes].swap_with_slice(&mut bottom[..row_bytes]);
    }
}

#[cfg(test)]
mod tests {
    use super::flip_rows;

    #[test]
    fn flip_rows_reverses_row_order() {
        let mut b = vec![1, 1, 2, 2, 3, 3];
        flip_rows(&mut b, 2);
        assert_eq!(b, vec![3, 3, 2, 2, 1, 1]);
        let mut b = vec![1, 2, 3, 4];
        flip_rows(&mut b, 2);
        assert_eq!(b, vec![3, 4, 1, 2]);
    }
}
