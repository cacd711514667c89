//! Without the `download` feature: fetching is refused with an error that says so.

use std::path::Path;

use super::{AssetsError, Package};

pub(super) fn fetch_into(
    _index: &str,
    _package: &Package,
    _dest: &Path,
    _progress: &mut dyn FnMut(u64, u64),
) -> Result<(String, (usize, u64)), AssetsError> {
    Err(AssetsError::NotBuilt)
}
