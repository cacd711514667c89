//! Without the `h264` feature: MP4 is refused with an error that names the file and the way out.

use std::path::Path;

use super::{codec, VideoError, VideoInfo};
use crate::sim::Frame;

const WHY: &str =
    "this tempdata was built without H.264 (the `h264` feature): write .gif, or rebuild with it";

pub(super) fn write_mp4(path: &Path, _frames: &[Frame], _fps: f64) -> Result<(), VideoError> {
    Err(codec(path, WHY))
}

/// Refuses: this build cannot decode H.264.
pub fn read_mp4(path: &Path) -> Result<(VideoInfo, Vec<Frame>), VideoError> {
    Err(codec(path, WHY))
}
