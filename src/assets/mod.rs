//! The original D4RL model files, used where the user has them and never shipped: the Kitchen
//! (`d4rl/kitchen/`: the Franka and kitchen MJCF, meshes and textures) and the AntMaze ant
//! (`d4rl/locomotion/assets/ant.xml`), from the `d4rl` 1.1 package on PyPI (Apache-2.0).
//!
//! [`fetch_wheel`] downloads the pinned wheel by package name from a PEP 691 simple index,
//! checks its size and SHA-256, and unpacks only those assets into a cache folder, atomically
//! (`fsx::replace_dir`: a temporary folder renamed into place). [`D4rlAssets::locate`] finds them: a folder given on
//! the command line, then `TEMPDATA_D4RL_ASSETS`, then the cache. A folder may be the unpacked
//! cache or an installed `d4rl` package (its `site-packages/d4rl`, or the folder above it).

use std::path::{Path, PathBuf};

// The HTTPS download and the wheel's unpacking are the `download` feature's.
#[cfg(feature = "download")]
mod download;
#[cfg(not(feature = "download"))]
#[path = "no_download.rs"]
mod download;

/// A wheel known by its name, size and digest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WheelPin {
    pub project: &'static str,
    pub filename: &'static str,
    pub size: u64,
    pub sha256: &'static str,
}

/// `d4rl==1.1`, the release whose Kitchen and AntMaze files the papers' numbers come from.
pub const D4RL_WHEEL: WheelPin = WheelPin {
    project: "d4rl",
    filename: "d4rl-1.1-py3-none-any.whl",
    size: 26_412_017,
    sha256: "9b7757a4fd2d9e902548a2df7c296e4d42160320965fddfd8e7377bae001e852",
};

/// PyPI's simple index (PEP 503 / 691).
pub const PYPI_SIMPLE: &str = "https://pypi.org/simple/";

/// The original Kitchen model, relative to the package folder.
pub const KITCHEN_XML: &str = "kitchen/adept_envs/franka/assets/franka_kitchen_jntpos_act_ab.xml";
/// The original AntMaze ant, relative to the package folder.
pub const ANT_XML: &str = "locomotion/assets/ant.xml";

/// What can go wrong finding or fetching the assets; each names the file, URL or value.
#[derive(Debug, thiserror::Error)]
pub enum AssetsError {
    #[error("cannot fetch {url}: {message} (is this machine online? `--d4rl-assets DIR` points at an installed d4rl package instead)")]
    Http { url: String, message: String },
    #[error("{index}: no {filename} in the files of {project}")]
    NotInIndex {
        index: String,
        project: String,
        filename: String,
    },
    #[error("{what}: expected SHA-256 {expected}, got {actual}")]
    Digest {
        what: String,
        expected: String,
        actual: String,
    },
    #[error("{what}: expected {expected} bytes, got {actual}")]
    Size {
        what: String,
        expected: u64,
        actual: u64,
    },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: not a readable wheel: {message}", path.display())]
    Zip { path: PathBuf, message: String },
    #[error("{}: no D4RL assets there ({KITCHEN_XML} and {ANT_XML} are missing); give an installed d4rl package's folder or run `tempdata assets fetch d4rl`", dir.display())]
    NotAssets { dir: PathBuf },
    #[error("this tempdata was built without downloads (the `download` feature, which `cli` turns on): rebuild with it, or give `--d4rl-assets DIR`")]
    NotBuilt,
    #[error("{}: the folder holds files that are not a tempdata asset cache, which fetching would replace; give an empty or new folder, or --force to replace it", dir.display())]
    NotOurs { dir: PathBuf },
}

crate::error_kind!(AssetsError);

impl AssetsError {
    pub fn kind(&self) -> crate::ErrorKind {
        use crate::ErrorKind as K;
        match self {
            AssetsError::Http { .. } | AssetsError::Io { .. } => K::Io,
            AssetsError::NotOurs { .. } | AssetsError::NotBuilt => K::Usage,
            AssetsError::NotInIndex { .. }
            | AssetsError::Digest { .. }
            | AssetsError::Size { .. }
            | AssetsError::Zip { .. }
            | AssetsError::NotAssets { .. } => K::BadInput,
        }
    }
}

/// The file that marks a folder as one `fetch` wrote (it names the wheel it came from).
pub const CACHE_MARKER: &str = ".tempdata-assets";

/// Whether `dir` holds something other than what `fetch` writes: a file, or a folder with
/// entries but no [`CACHE_MARKER`]. Such a folder is never replaced without `--force`.
fn holds_foreign_files(dir: &Path) -> bool {
    if !dir.exists() {
        return false;
    }
    if !dir.is_dir() {
        return true;
    }
    let non_empty = std::fs::read_dir(dir).map_or(true, |mut e| e.next().is_some());
    non_empty && !dir.join(CACHE_MARKER).is_file()
}

/// tempdata's cache folder: `TEMPDATA_CACHE`, else `$XDG_CACHE_HOME/tempdata`, else
/// `~/.cache/tempdata`.
pub fn cache_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("TEMPDATA_CACHE") {
        return PathBuf::from(d);
    }
    let base = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
        .unwrap_or_else(|| PathBuf::from(".cache"));
    base.join("tempdata")
}

/// Where `fetch d4rl` unpacks the wheel.
pub fn d4rl_cache() -> PathBuf {
    cache_dir().join("d4rl-1.1")
}

/// How the assets were found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    Flag,
    Env,
    Cache,
}

/// A folder holding the original D4RL files (the package folder: `kitchen/`, `locomotion/`).
#[derive(Debug, Clone, PartialEq)]
pub struct D4rlAssets {
    pub package: PathBuf,
    pub source: Source,
}

impl D4rlAssets {
    /// The package folder under `dir`: `dir` itself, or `dir/d4rl` (the cache's layout, and a
    /// `site-packages` folder).
    fn package_in(dir: &Path) -> Option<PathBuf> {
        [dir.to_path_buf(), dir.join("d4rl")]
            .into_iter()
            .find(|p| p.join(KITCHEN_XML).is_file() && p.join(ANT_XML).is_file())
    }

    /// The assets named by `flag`, else by `TEMPDATA_D4RL_ASSETS`, else in the cache; `None` when
    /// none is named and the cache has none. A named folder without them is an error.
    pub fn locate(flag: Option<&Path>) -> Result<Option<D4rlAssets>, AssetsError> {
        let named = flag.map(|p| (p.to_path_buf(), Source::Flag)).or_else(|| {
            std::env::var_os("TEMPDATA_D4RL_ASSETS").map(|p| (PathBuf::from(p), Source::Env))
        });
        if let Some((dir, source)) = named {
            return match Self::package_in(&dir) {
                Some(package) => Ok(Some(D4rlAssets { package, source })),
                None => Err(AssetsError::NotAssets { dir }),
            };
        }
        Ok(Self::package_in(&d4rl_cache()).map(|package| D4rlAssets {
            package,
            source: Source::Cache,
        }))
    }

    pub fn kitchen_xml(&self) -> PathBuf {
        self.package.join(KITCHEN_XML)
    }

    pub fn ant_xml(&self) -> PathBuf {
        self.package.join(ANT_XML)
    }
}

/// What [`fetch_wheel`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct Fetched {
    pub url: String,
    pub files: usize,
    pub bytes: u64,
    /// False when `dest` already held the assets and nothing was downloaded.
    pub downloaded: bool,
}

/// Fetches the pinned wheel from `index` and unpacks its assets into `dest` (which then holds
/// `d4rl/kitchen/...` and `d4rl/locomotion/assets/...`). Nothing is written to `dest` unless
/// every check passes; a `dest` that already holds the assets is left as it is. A `dest` that
/// holds other files and is not a folder `fetch` wrote is refused unless `force`.
pub fn fetch_wheel(
    index: &str,
    pin: &WheelPin,
    dest: &Path,
    force: bool,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Fetched, AssetsError> {
    if D4rlAssets::package_in(dest).is_some() {
        return Ok(Fetched {
            url: String::new(),
            files: 0,
            bytes: 0,
            downloaded: false,
        });
    }
    if !force && holds_foreign_files(dest) {
        return Err(AssetsError::NotOurs {
            dir: dest.to_path_buf(),
        });
    }
    let (url, counts) = download::fetch_into(index, pin, dest, progress)?;
    let (files, bytes) = counts;
    Ok(Fetched {
        url,
        files,
        bytes,
        downloaded: true,
    })
}
