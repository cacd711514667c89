//! Video files from rendered frames: MP4 (H.264, plays in every browser and player) and GIF (for
//! READMEs and issue threads), written atomically; and readers that decode them back, so tests and
//! users can check what was written.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::sim::Frame;

// H.264 (OpenH264 in MP4) is the `h264` feature's; without it `.mp4` gives an error that says so.
#[cfg(feature = "h264")]
mod h264;
#[cfg(not(feature = "h264"))]
#[path = "no_h264.rs"]
mod h264;
pub use h264::read_mp4;
use h264::write_mp4;

/// The container/codec of a video file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum VideoFormat {
    Mp4,
    Gif,
}

impl VideoFormat {
    pub fn extension(self) -> &'static str {
        crate::choice::Choice::name(self)
    }
}

crate::choice::impl_choice!(VideoFormat {
    Mp4 => "mp4", "H.264 in MP4 (OpenH264)";
    Gif => "gif", "animated GIF";
});

/// Errors of video writing and reading; every one names the file.
#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    #[error("{path}: no frames to write")]
    NoFrames { path: PathBuf },
    #[error("{path}: frame {index} is {got_w}x{got_h}, the first frame is {w}x{h}")]
    MixedSizes {
        path: PathBuf,
        index: usize,
        w: usize,
        h: usize,
        got_w: usize,
        got_h: usize,
    },
    #[error("{path}: {what}")]
    Codec { path: PathBuf, what: String },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

crate::error_kind!(VideoError);

impl VideoError {
    pub fn kind(&self) -> crate::ErrorKind {
        match self {
            VideoError::Io { .. } => crate::ErrorKind::Io,
            _ => crate::ErrorKind::Internal,
        }
    }
}

/// What a decoded video holds.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoInfo {
    pub frames: usize,
    pub width: usize,
    pub height: usize,
    pub fps: f64,
}

/// Writes `frames` at `fps` frames per second to `path` in `format` (temp file, then rename).
pub fn write_video(
    path: &Path,
    frames: &[Frame],
    fps: f64,
    format: VideoFormat,
) -> Result<(), VideoError> {
    let first = frames.first().ok_or_else(|| VideoError::NoFrames {
        path: path.to_path_buf(),
    })?;
    if let Some((index, f)) = frames
        .iter()
        .enumerate()
        .find(|(_, f)| f.width != first.width || f.height != first.height)
    {
        return Err(VideoError::MixedSizes {
            path: path.to_path_buf(),
            index,
            w: first.width,
            h: first.height,
            got_w: f.width,
            got_h: f.height,
        });
    }
    let io = |source| VideoError::Io {
        path: path.to_path_buf(),
        source,
    };
    let write = |tmp: &Path| {
        match format {
            VideoFormat::Mp4 => write_mp4(tmp, frames, fps),
            VideoFormat::Gif => write_gif(tmp, frames, fps),
        }
        .map_err(|e| match e {
            VideoError::Codec { what, .. } => VideoError::Codec {
                path: path.to_path_buf(),
                what,
            },
            VideoError::Io { source, .. } => VideoError::Io {
                path: path.to_path_buf(),
                source,
            },
            other => other,
        })
    };
    crate::fsx::write_file(path, write, io)
}

pub(crate) fn codec(path: &Path, what: impl std::fmt::Display) -> VideoError {
    VideoError::Codec {
        path: path.to_path_buf(),
        what: what.to_string(),
    }
}

fn write_gif(path: &Path, frames: &[Frame], fps: f64) -> Result<(), VideoError> {
    let (w, h) = (frames[0].width, frames[0].height);
    if w > u16::MAX as usize || h > u16::MAX as usize {
        return Err(codec(path, format!("{w}x{h} is too large for GIF")));
    }
    let file = File::create(path).map_err(|source| VideoError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut enc = gif::Encoder::new(BufWriter::new(file), w as u16, h as u16, &[])
        .map_err(|e| codec(path, e))?;
    enc.set_repeat(gif::Repeat::Infinite)
        .map_err(|e| codec(path, e))?;
    // GIF delays are in hundredths of a second.
    let delay = (100.0 / fps).round().clamp(2.0, 65535.0) as u16;
    for f in frames {
        let mut frame = gif::Frame::from_rgb_speed(w as u16, h as u16, &f.rgb, 10);
        frame.delay = delay;
        enc.write_frame(&frame).map_err(|e| codec(path, e))?;
    }
    Ok(())
}

/// Decodes a GIF to RGB frames (each composed onto the previous, as players show them).
pub fn read_gif(path: &Path) -> Result<(VideoInfo, Vec<Frame>), VideoError> {
    let file = File::open(path).map_err(|source| VideoError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    let mut dec = options
        .read_info(std::io::BufReader::new(file))
        .map_err(|e| codec(path, e))?;
    let (w, h) = (dec.width() as usize, dec.height() as usize);
    let mut canvas = vec![0u8; 3 * w * h];
    let (mut frames, mut delay) = (Vec::new(), 0u16);
    while let Some(f) = dec.read_next_frame().map_err(|e| codec(path, e))? {
        delay = f.delay;
        for y in 0..f.height as usize {
            for x in 0..f.width as usize {
                let s = 4 * (y * f.width as usize + x);
                let (cx, cy) = (x + f.left as usize, y + f.top as usize);
                if f.buffer[s + 3] > 0 && cx < w && cy < h {
                    canvas[3 * (cy * w + cx)..3 * (cy * w + cx) + 3]
                        .copy_from_slice(&f.buffer[s..s + 3]);
                }
            }
        }
        frames.push(Frame {
            width: w,
            height: h,
            rgb: canvas.clone(),
        });
    }
    let fps = if delay > 0 { 100.0 / delay as f64 } else { 0.0 };
    Ok((
        VideoInfo {
            frames: frames.len(),
            width: w,
            height: h,
            fps,
        },
        frames,
    ))
}

/// Reads a video by its extension.
pub fn read_video(path: &Path) -> Result<(VideoInfo, Vec<Frame>), VideoError> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .as_deref()
    {
        Some("gif") => read_gif(path),
        Some("mp4") => read_mp4(path),
        _ => Err(codec(
            path,
            "unknown video extension (expected .mp4 or .gif)",
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gradient(w: usize, h: usize, shift: usize) -> Frame {
        let mut rgb = Vec::with_capacity(3 * w * h);
        for y in 0..h {
            for x in 0..w {
                rgb.extend_from_slice(&[((x + shift) * 255 / w) as u8, (y * 255 / h) as u8, 128]);
            }
        }
        Frame {
            width: w,
            height: h,
            rgb,
        }
    }

    fn mean_abs_diff(a: &Frame, b: &Frame) -> f64 {
        a.rgb
            .iter()
            .zip(&b.rgb)
            .map(|(&x, &y)| (x as f64 - y as f64).abs())
            .sum::<f64>()
            / a.rgb.len() as f64
    }

    #[test]
    #[cfg(feature = "h264")]
    fn mp4_and_gif_decode_to_the_frames_written() {
        let dir = tempfile::tempdir().unwrap();
        let frames: Vec<Frame> = (0..12).map(|i| gradient(96, 64, i * 3)).collect();
        for format in [VideoFormat::Mp4, VideoFormat::Gif] {
            let path = dir.path().join(format!("v.{}", format.extension()));
            write_video(&path, &frames, 10.0, format).unwrap();
            let (info, back) = read_video(&path).unwrap();
            assert_eq!(
                (info.frames, info.width, info.height),
                (12, 96, 64),
                "{format:?}"
            );
            assert!((info.fps - 10.0).abs() < 0.5, "{format:?} fps {}", info.fps);
            // Lossy codecs: each decoded frame is close to its source and far from a shifted one.
            for (i, f) in back.iter().enumerate() {
                assert!(
                    mean_abs_diff(f, &frames[i]) < 12.0,
                    "{format:?} frame {i}: {}",
                    mean_abs_diff(f, &frames[i])
                );
            }
            assert!(
                mean_abs_diff(&back[0], &frames[11]) > mean_abs_diff(&back[0], &frames[0]) + 5.0
            );
        }
        let left: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            left.len(),
            2,
            "only the two videos are left, no temporary: {left:?}"
        );
    }

    #[test]
    #[cfg(feature = "h264")]
    fn odd_sized_frames_are_padded_for_h264() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("odd.mp4");
        write_video(
            &path,
            &[gradient(33, 21, 0), gradient(33, 21, 1)],
            5.0,
            VideoFormat::Mp4,
        )
        .unwrap();
        let (info, _) = read_mp4(&path).unwrap();
        assert_eq!((info.frames, info.width, info.height), (2, 34, 22));
    }

    #[test]
    fn bad_input_names_the_problem_and_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.mp4");
        let e = write_video(&path, &[], 10.0, VideoFormat::Mp4).unwrap_err();
        assert!(e.to_string().contains("no frames"), "{e}");
        let e = write_video(
            &path,
            &[gradient(8, 8, 0), gradient(10, 8, 0)],
            10.0,
            VideoFormat::Gif,
        )
        .unwrap_err();
        assert!(e.to_string().contains("frame 1 is 10x8"), "{e}");
        assert!(!path.exists());
        std::fs::write(&path, b"not a video").unwrap();
        assert!(read_mp4(&path).unwrap_err().to_string().contains("x.mp4"));
    }
}
