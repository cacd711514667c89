//! Video files from rendered frames: MP4 (H.264, plays in every browser and player) and GIF (for
//! READMEs and issue threads), written atomically; and readers that decode them back, so tests and
//! users can check what was written.

use std::fs::{self, File};
use std::io::{BufWriter, Cursor};
use std::path::{Path, PathBuf};

use openh264::encoder::{Encoder, EncoderConfig, FrameRate, QpRange, RateControlMode};
use openh264::formats::{RgbSliceU8, YUVBuffer};
use openh264::OpenH264API;

use crate::sim::Frame;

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

/// H.264 needs even sides (4:2:0 chroma): odd frames get their last row/column repeated.
fn even_sized(f: &Frame) -> Frame {
    let (w, h) = (f.width + f.width % 2, f.height + f.height % 2);
    if (w, h) == (f.width, f.height) {
        return f.clone();
    }
    let mut rgb = Vec::with_capacity(3 * w * h);
    for y in 0..h {
        let sy = y.min(f.height - 1);
        for x in 0..w {
            rgb.extend_from_slice(&f.pixel(x.min(f.width - 1), sy));
        }
    }
    Frame {
        width: w,
        height: h,
        rgb,
    }
}

fn codec(path: &Path, what: impl std::fmt::Display) -> VideoError {
    VideoError::Codec {
        path: path.to_path_buf(),
        what: what.to_string(),
    }
}

/// Movie timescale (ticks per second); 90 kHz is the MPEG convention and divides common rates.
const TIMESCALE: u32 = 90_000;

fn write_mp4(path: &Path, frames: &[Frame], fps: f64) -> Result<(), VideoError> {
    let (w, h) = (
        frames[0].width + frames[0].width % 2,
        frames[0].height + frames[0].height % 2,
    );
    // Constant quality, no rate control: a rate-controlled encoder must be allowed to drop
    // frames, and a policy video must keep every step.
    let config = EncoderConfig::new()
        .rate_control_mode(RateControlMode::Off)
        .qp(QpRange::new(20, 26))
        .max_frame_rate(FrameRate::from_hz(fps as f32))
        .skip_frames(false);
    let mut encoder = Encoder::with_api_config(OpenH264API::from_source(), config)
        .map_err(|e| codec(path, format!("H.264 encoder: {e}")))?;
    let file = File::create(path).map_err(|source| VideoError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mp4_config = mp4::Mp4Config {
        major_brand: "isom".parse().expect("four letters"),
        minor_version: 512,
        compatible_brands: ["isom", "iso2", "avc1", "mp41"]
            .iter()
            .map(|b| b.parse().expect("four letters"))
            .collect(),
        timescale: 1000,
    };
    let mut writer = mp4::Mp4Writer::write_start(BufWriter::new(file), &mp4_config)
        .map_err(|e| codec(path, e))?;
    let duration = (TIMESCALE as f64 / fps).round().max(1.0) as u32;
    let mut track_added = false;
    for (i, frame) in frames.iter().enumerate() {
        let frame = even_sized(frame);
        let yuv = YUVBuffer::from_rgb8_source(RgbSliceU8::new(&frame.rgb, (w, h)));
        let stream = encoder
            .encode(&yuv)
            .map_err(|e| codec(path, format!("encoding frame {i}: {e}")))?;
        let mut sample = Vec::new();
        let (mut sps, mut pps, mut sync) = (None, None, false);
        for l in 0..stream.num_layers() {
            let layer = stream.layer(l).expect("layer index in range");
            for n in 0..layer.nal_count() {
                let nal = strip_start_code(layer.nal_unit(n).expect("nal index in range"));
                match nal.first().map(|b| b & 0x1f) {
                    Some(7) => sps = Some(nal.to_vec()),
                    Some(8) => pps = Some(nal.to_vec()),
                    Some(t) => {
                        sync |= t == 5;
                        // MP4 stores NAL units length-prefixed, parameter sets in the track header.
                        sample.extend_from_slice(&(nal.len() as u32).to_be_bytes());
                        sample.extend_from_slice(nal);
                    }
                    None => {}
                }
            }
        }
        if !track_added {
            let (Some(seq_param_set), Some(pic_param_set)) = (sps, pps) else {
                return Err(codec(path, "the encoder's first frame carried no SPS/PPS"));
            };
            let avc = mp4::AvcConfig {
                width: w as u16,
                height: h as u16,
                seq_param_set,
                pic_param_set,
            };
            let track = mp4::TrackConfig {
                track_type: mp4::TrackType::Video,
                timescale: TIMESCALE,
                language: "und".into(),
                media_conf: mp4::MediaConfig::AvcConfig(avc),
            };
            writer.add_track(&track).map_err(|e| codec(path, e))?;
            track_added = true;
        }
        if sample.is_empty() {
            return Err(codec(path, format!("the encoder dropped frame {i}")));
        }
        let s = mp4::Mp4Sample {
            start_time: i as u64 * duration as u64,
            duration,
            rendering_offset: 0,
            is_sync: sync,
            bytes: sample.into(),
        };
        writer.write_sample(1, &s).map_err(|e| codec(path, e))?;
    }
    writer.write_end().map_err(|e| codec(path, e))?;
    use std::io::Write as _;
    writer
        .into_writer()
        .flush()
        .map_err(|source| VideoError::Io {
            path: path.to_path_buf(),
            source,
        })
}

fn strip_start_code(nal: &[u8]) -> &[u8] {
    if nal.starts_with(&[0, 0, 0, 1]) {
        &nal[4..]
    } else if nal.starts_with(&[0, 0, 1]) {
        &nal[3..]
    } else {
        nal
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

/// Decodes an MP4 written by [`write_video`] (or any single-track H.264 MP4) to RGB frames.
pub fn read_mp4(path: &Path) -> Result<(VideoInfo, Vec<Frame>), VideoError> {
    let bytes = fs::read(path).map_err(|source| VideoError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let size = bytes.len() as u64;
    let mut reader =
        mp4::Mp4Reader::read_header(Cursor::new(bytes), size).map_err(|e| codec(path, e))?;
    let track = reader
        .tracks()
        .values()
        .find(|t| matches!(t.media_type(), Ok(mp4::MediaType::H264)))
        .ok_or_else(|| codec(path, "no H.264 video track"))?;
    let (id, w, h, count, fps) = (
        track.track_id(),
        track.width() as usize,
        track.height() as usize,
        track.sample_count(),
        track.frame_rate(),
    );
    let mut params = Vec::new();
    for ps in [
        track.sequence_parameter_set().map_err(|e| codec(path, e))?,
        track.picture_parameter_set().map_err(|e| codec(path, e))?,
    ] {
        params.extend_from_slice(&[0, 0, 0, 1]);
        params.extend_from_slice(ps);
    }
    let mut decoder = openh264::decoder::Decoder::new()
        .map_err(|e| codec(path, format!("H.264 decoder: {e}")))?;
    let mut frames = Vec::new();
    for sample_id in 1..=count {
        let sample = reader
            .read_sample(id, sample_id)
            .map_err(|e| codec(path, e))?
            .ok_or_else(|| codec(path, format!("sample {sample_id} missing")))?;
        let mut packet = if sample_id == 1 {
            params.clone()
        } else {
            Vec::new()
        };
        let mut rest = &sample.bytes[..];
        while rest.len() >= 4 {
            let n = u32::from_be_bytes([rest[0], rest[1], rest[2], rest[3]]) as usize;
            let nal = rest.get(4..4 + n).ok_or_else(|| {
                codec(
                    path,
                    format!("sample {sample_id}: NAL length {n} past the end"),
                )
            })?;
            packet.extend_from_slice(&[0, 0, 0, 1]);
            packet.extend_from_slice(nal);
            rest = &rest[4 + n..];
        }
        if let Some(image) = decoder
            .decode(&packet)
            .map_err(|e| codec(path, format!("decoding sample {sample_id}: {e}")))?
        {
            let mut rgb = vec![0u8; 3 * w * h];
            image.write_rgb8(&mut rgb);
            frames.push(Frame {
                width: w,
                height: h,
                rgb,
            });
        }
    }
    for image in decoder.flush_remaining().map_err(|e| codec(path, e))? {
        let mut rgb = vec![0u8; 3 * w * h];
        image.write_rgb8(&mut rgb);
        frames.push(Frame {
            width: w,
            height: h,
            rgb,
        });
    }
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
        fs::write(&path, b"not a video").unwrap();
        assert!(read_mp4(&path).unwrap_err().to_string().contains("x.mp4"));
    }
}
