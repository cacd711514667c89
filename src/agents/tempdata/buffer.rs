//! The rollout buffer: decoded model transitions, as state rows or as images.
//!
//! Images are kept as bytes, the way datasets keep theirs: decoded images are scaled back to
//! 0..=255 and rounded once, and every rollout step stores only its new image (a transition
//! points at the rows of its observation and next observation, which the next step shares).

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use candle_core::{DType, Device, Tensor};
use rand::Rng as _;

use crate::data::{Frames, Matrix, Pixels, Shift, Transitions};
use crate::rng::Rng;

/// Decoded model rollouts.
pub(crate) enum RolloutBuffer {
    States(Transitions),
    Images { frames: Frames, actions: Matrix },
}

/// What one draw from the buffer gives: observations, actions, next observations.
pub(crate) type Rows = (Matrix, Matrix, Matrix);

impl RolloutBuffer {
    /// An empty buffer for state rows, or for `(height, width)` RGB images.
    pub fn new(obs_dim: usize, act_dim: usize, image: Option<(usize, usize)>) -> RolloutBuffer {
        match image {
            None => RolloutBuffer::States(Transitions::new(obs_dim, act_dim)),
            Some((height, width)) => RolloutBuffer::Images {
                frames: Frames {
                    pixels: Arc::new(Pixels {
                        rows: 0,
                        height,
                        width,
                        data: Vec::new(),
                    }),
                    obs_rows: Vec::new(),
                    next_rows: Vec::new(),
                },
                actions: Matrix::with_cols(act_dim),
            },
        }
    }

    pub fn len(&self) -> usize {
        match self {
            RolloutBuffer::States(t) => t.len(),
            RolloutBuffer::Images { actions, .. } => actions.rows,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Stores images (rows of 0..=255 values, rounded to bytes) and returns their row numbers.
    pub fn add_images(&mut self, images: &Matrix) -> Vec<u32> {
        let RolloutBuffer::Images { frames, .. } = self else {
            return Vec::new();
        };
        let pixels = Arc::make_mut(&mut frames.pixels);
        let first = pixels.rows;
        pixels.data.extend(
            images
                .data
                .iter()
                .map(|&v| v.round().clamp(0.0, 255.0) as u8),
        );
        pixels.rows += images.rows;
        (first..pixels.rows).map(|r| r as u32).collect()
    }

    /// Records one rollout step for each row: observation, action, next observation. Image
    /// buffers take the rows of images already stored with [`Self::add_images`].
    pub fn push_step(
        &mut self,
        obs: &Matrix,
        actions: &Matrix,
        next: &Matrix,
        rows: Option<(&[u32], &[u32])>,
    ) {
        match (self, rows) {
            (RolloutBuffer::States(t), _) => {
                for i in 0..obs.rows {
                    t.push(obs.row(i), actions.row(i), next.row(i));
                }
            }
            (
                RolloutBuffer::Images {
                    frames,
                    actions: acts,
                },
                Some((from, to)),
            ) => {
                frames.obs_rows.extend_from_slice(from);
                frames.next_rows.extend_from_slice(to);
                acts.extend(actions);
            }
            (RolloutBuffer::Images { .. }, None) => {
                unreachable!("invariant: image rollouts name their image rows")
            }
        }
    }

    /// Appends another buffer of the same kind.
    pub fn extend(&mut self, other: &RolloutBuffer) {
        match (self, other) {
            (RolloutBuffer::States(a), RolloutBuffer::States(b)) => a.extend(b),
            (
                RolloutBuffer::Images {
                    frames: fa,
                    actions: aa,
                },
                RolloutBuffer::Images {
                    frames: fb,
                    actions: ab,
                },
            ) => {
                let pixels = Arc::make_mut(&mut fa.pixels);
                let offset = pixels.rows as u32;
                pixels.data.extend_from_slice(&fb.pixels.data);
                pixels.rows += fb.pixels.rows;
                fa.obs_rows.extend(fb.obs_rows.iter().map(|r| r + offset));
                fa.next_rows.extend(fb.next_rows.iter().map(|r| r + offset));
                aa.extend(ab);
            }
            _ => unreachable!("invariant: a buffer only grows by rollouts of its own kind"),
        }
    }

    /// `batch` transitions drawn uniformly with replacement; images cropped by `shifts`.
    pub fn sample(&self, batch: usize, rng: &mut Rng, shifts: Option<&[Shift]>) -> Rows {
        match self {
            RolloutBuffer::States(t) => {
                let s = t.sample(batch, rng);
                (s.observations, s.actions, s.next_observations)
            }
            RolloutBuffer::Images { frames, actions } => {
                let idx: Vec<usize> = (0..batch)
                    .map(|_| rng.random_range(0..actions.rows))
                    .collect();
                let pick = |rows: &[u32]| idx.iter().map(|&i| rows[i]).collect::<Vec<u32>>();
                let mut a = Matrix::with_cols(actions.cols);
                idx.iter().for_each(|&i| a.push_row(actions.row(i)));
                (
                    frames.gather(&pick(&frames.obs_rows), shifts),
                    a,
                    frames.gather(&pick(&frames.next_rows), shifts),
                )
            }
        }
    }

    /// Writes the buffer to `path` (safetensors).
    pub fn save(&self, path: &Path, device: &Device) -> candle_core::Result<()> {
        let f32s = |m: &Matrix| Tensor::from_slice(&m.data, m.data.len(), device);
        let map: HashMap<String, Tensor> = match self {
            RolloutBuffer::States(b) => [
                ("observations", f32s(&b.observations)?),
                ("actions", f32s(&b.actions)?),
                ("next_observations", f32s(&b.next_observations)?),
            ]
            .into_iter()
            .map(|(k, t)| (k.to_string(), t))
            .collect(),
            RolloutBuffer::Images { frames, actions } => [
                (
                    "pixels",
                    Tensor::from_slice(&frames.pixels.data, frames.pixels.data.len(), device)?,
                ),
                (
                    "obs_rows",
                    Tensor::from_slice(&frames.obs_rows, frames.obs_rows.len(), device)?,
                ),
                (
                    "next_rows",
                    Tensor::from_slice(&frames.next_rows, frames.next_rows.len(), device)?,
                ),
                ("actions", f32s(actions)?),
            ]
            .into_iter()
            .map(|(k, t)| (k.to_string(), t))
            .collect(),
        };
        candle_core::safetensors::save(&map, path)
    }

    /// Reads a buffer of this one's kind and sizes from `path`.
    pub fn load(&mut self, path: &Path, device: &Device) -> candle_core::Result<()> {
        let r = candle_core::safetensors::load(path, device)?;
        let get = |k: &str| {
            r.get(k).ok_or_else(|| {
                candle_core::Error::Msg(format!("{}: rollouts lack {k}", path.display()))
            })
        };
        let matrix = |k: &str, cols: usize| -> candle_core::Result<Matrix> {
            let v = get(k)?.to_dtype(DType::F32)?.to_vec1::<f32>()?;
            Ok(Matrix::new(v.len() / cols.max(1), cols, v))
        };
        match self {
            RolloutBuffer::States(b) => {
                let (o, a) = (b.observations.cols, b.actions.cols);
                *b = Transitions {
                    observations: matrix("observations", o)?,
                    actions: matrix("actions", a)?,
                    next_observations: matrix("next_observations", o)?,
                };
            }
            RolloutBuffer::Images { frames, actions } => {
                let data = get("pixels")?.to_vec1::<u8>()?;
                let (height, width) = (frames.pixels.height, frames.pixels.width);
                let rows = data.len() / (height * width * 3);
                frames.pixels = Arc::new(Pixels {
                    rows,
                    height,
                    width,
                    data,
                });
                frames.obs_rows = get("obs_rows")?.to_vec1::<u32>()?;
                frames.next_rows = get("next_rows")?.to_vec1::<u32>()?;
                *actions = matrix("actions", actions.cols)?;
                if let Some(bad) = frames
                    .obs_rows
                    .iter()
                    .chain(&frames.next_rows)
                    .find(|&&r| r as usize >= rows)
                {
                    return Err(candle_core::Error::Msg(format!(
                        "{}: a rollout names image row {bad} of {rows}",
                        path.display()
                    )));
                }
            }
        }
        Ok(())
    }
}
