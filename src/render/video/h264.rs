//! H.264 in MP4: OpenH264 encodes and decodes, the `mp4` crate muxes (the `h264` feature).

use std::fs::{self, File};
use std::io::{BufWriter, Cursor};
use std::path::Path;

use openh264::encoder::{Encoder, EncoderConfig, FrameRate, QpRange, RateControlMode};
use openh264::formats::{RgbSliceU8, YUVBuffer};
use openh264::OpenH264API;

use super::{codec, VideoError, VideoInfo};
use crate::sim::Frame;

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

/// Movie timescale (ticks per second); 90 kHz is the MPEG convention and divides common rates.
const TIMESCALE: u32 = 90_000;

pub(super) fn write_mp4(path: &Path, frames: &[Frame], fps: f64) -> Result<(), VideoError> {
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
