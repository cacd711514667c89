//! Rendered observations of a dataset's transitions, and the random-crop augmentation of the
//! pixel benchmarks (HILP/TempDATA `GCDataset`).
//!
//! Images stay as the file's uint8 bytes, shared and never copied per transition: each
//! transition stores the file rows of its observation and next observation. A batch is
//! gathered into f32 rows of `H·W·3` values in 0..=255, which is what the encoders take.

use std::sync::Arc;

use rand::Rng as _;

use super::d4rl::Pixels;
use super::matrix::Matrix;
use crate::rng::Rng;

/// Edge padding of the random crop, in pixels (HILP: 3).
pub const CROP_PAD: usize = 3;

/// The rendered observations of a [`super::Dataset`]'s transitions.
#[derive(Debug, Clone, PartialEq)]
pub struct Frames {
    pub pixels: Arc<Pixels>,
    /// File row of each transition's observation, and of its next observation.
    pub obs_rows: Vec<u32>,
    pub next_rows: Vec<u32>,
}

/// A crop offset per sample: (dy, dx), each in `0..=2·CROP_PAD`; `(CROP_PAD, CROP_PAD)` is no shift.
pub type Shift = (u8, u8);

impl Frames {
    /// Values per image row.
    pub fn image_len(&self) -> usize {
        self.pixels.height * self.pixels.width * 3
    }

    /// The frames of the transitions `keep`, in that order.
    pub fn pick(&self, keep: &[usize]) -> Frames {
        Frames {
            pixels: self.pixels.clone(),
            obs_rows: keep.iter().map(|&i| self.obs_rows[i]).collect(),
            next_rows: keep.iter().map(|&i| self.next_rows[i]).collect(),
        }
    }

    /// The observation (or, with `next`, next-observation) images of transitions `idx`, cropped
    /// by `shifts` as [`Self::gather`] does.
    pub fn transition_images(&self, idx: &[usize], next: bool, shifts: Option<&[Shift]>) -> Matrix {
        let rows = if next {
            &self.next_rows
        } else {
            &self.obs_rows
        };
        self.gather(&idx.iter().map(|&i| rows[i]).collect::<Vec<_>>(), shifts)
    }

    /// The images of file rows `rows` as f32 rows, each shifted by its crop offset when given:
    /// the image padded by repeating its edge [`CROP_PAD`] pixels on every side, then cut back to
    /// its size at offset (dy, dx), as HILP's `random_crop` (`jnp.pad(mode='edge')`) does.
    pub fn gather(&self, rows: &[u32], shifts: Option<&[Shift]>) -> Matrix {
        let (h, w) = (self.pixels.height, self.pixels.width);
        let len = self.image_len();
        let mut out = vec![0f32; rows.len() * len];
        for (b, (&row, dst)) in rows.iter().zip(out.chunks_mut(len)).enumerate() {
            let img = self.pixels.image(row as usize);
            match shifts.map(|s| s[b]) {
                None | Some((3, 3)) => dst.iter_mut().zip(img).for_each(|(d, &v)| *d = v as f32),
                Some((dy, dx)) => {
                    for y in 0..h {
                        let sy = (y + dy as usize).saturating_sub(CROP_PAD).min(h - 1);
                        for x in 0..w {
                            let sx = (x + dx as usize).saturating_sub(CROP_PAD).min(w - 1);
                            for c in 0..3 {
                                dst[(y * w + x) * 3 + c] = img[(sy * w + sx) * 3 + c] as f32;
                            }
                        }
                    }
                }
            }
        }
        Matrix::new(rows.len(), len, out)
    }
}

/// With probability `p_aug` (once per batch, as HILP decides it), a uniform crop offset for each
/// of `batch` samples; otherwise `None` (no augmentation this batch).
pub fn crop_shifts(p_aug: f64, batch: usize, rng: &mut Rng) -> Option<Vec<Shift>> {
    if p_aug <= 0.0 || rng.random::<f64>() >= p_aug {
        return None;
    }
    let span = 2 * CROP_PAD as u8 + 1;
    Some(
        (0..batch)
            .map(|_| (rng.random_range(0..span), rng.random_range(0..span)))
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames() -> Frames {
        // Two 4×5 images whose red channel is 10·y + x (second image + 100).
        let (h, w) = (4, 5);
        let mut data = vec![0u8; 2 * h * w * 3];
        for i in 0..2 {
            for y in 0..h {
                for x in 0..w {
                    data[((i * h + y) * w + x) * 3] = (100 * i + 10 * y + x) as u8;
                }
            }
        }
        Frames {
            pixels: Arc::new(Pixels {
                rows: 2,
                height: h,
                width: w,
                data,
            }),
            obs_rows: vec![0, 1],
            next_rows: vec![1, 1],
        }
    }

    fn red(m: &Matrix, b: usize, y: usize, x: usize) -> f32 {
        m.row(b)[(y * 5 + x) * 3]
    }

    #[test]
    fn unshifted_gather_copies_the_bytes() {
        let f = frames();
        let m = f.gather(&[1, 0], None);
        assert_eq!((m.rows, m.cols), (2, 60));
        assert_eq!(red(&m, 0, 2, 3), 123.0);
        assert_eq!(red(&m, 1, 3, 4), 34.0);
    }

    /// A shift of (dy, dx) reads pixel (y + dy − 3, x + dx − 3), clamped to the edge.
    #[test]
    fn crops_shift_with_edge_padding() {
        let f = frames();
        let m = f.gather(&[0, 0], Some(&[(0, 6), (4, 3)]));
        // Shift up-left by 3 rows, right by 3 columns: rows clamp to 0 above, columns to 4 beyond.
        assert_eq!(red(&m, 0, 0, 0), 3.0);
        assert_eq!(red(&m, 0, 3, 0), 3.0);
        assert_eq!(red(&m, 0, 3, 1), 4.0);
        assert_eq!(red(&m, 0, 3, 4), 4.0);
        // One row down, no column shift.
        assert_eq!(red(&m, 1, 0, 2), 12.0);
        assert_eq!(red(&m, 1, 3, 2), 32.0);
    }

    #[test]
    fn crop_offsets_come_per_batch_with_probability_p_aug() {
        let mut r = crate::rng::stream(0, "test", 0);
        let draws: Vec<Option<Vec<Shift>>> =
            (0..400).map(|_| crop_shifts(0.5, 8, &mut r)).collect();
        let augmented = draws.iter().filter(|d| d.is_some()).count();
        assert!(
            (150..250).contains(&augmented),
            "{augmented} of 400 batches augmented at p 0.5"
        );
        let all: Vec<Shift> = draws.into_iter().flatten().flatten().collect();
        assert!(all.iter().all(|&(y, x)| y <= 6 && x <= 6));
        assert!(
            all.contains(&(0, 0)) && all.contains(&(6, 6)),
            "the extreme offsets occur"
        );
        assert!(crop_shifts(0.0, 8, &mut r).is_none());
    }
}
