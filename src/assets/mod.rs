//! Model files from Python packages, used where the user has them and never shipped:
//! - D4RL's originals: the Kitchen (`d4rl/kitchen/`: the Franka and kitchen MJCF, meshes and
//!   textures) and the AntMaze ant (`d4rl/locomotion/assets/ant.xml`), from the `d4rl` 1.1
//!   package on PyPI (Apache-2.0);
//! - OGBench's locomotion robots (`ogbench/locomaze/assets/{point,ant,humanoid}.xml`), from the
//!   `ogbench` 1.2.2 package on PyPI (MIT).
//!
//! [`fetch_package`] downloads a package's pinned wheel by name from a PEP 691 simple index,
//! checks its size and SHA-256, and unpacks only its assets into a cache folder, atomically
//! (`fsx::replace_dir`: a temporary folder renamed into place). [`Package::locate`] finds them: a
//! folder given on the command line, then the package's environment variable
//! (`TEMPDATA_D4RL_ASSETS`, `TEMPDATA_OGBENCH_ASSETS`), then the cache. A folder may be the
//! unpacked cache or an installed package (its `site-packages/NAME`, or the folder above it).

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

/// `ogbench==1.2.2`, whose locomotion models OGBench's published numbers come from (the models
/// are unchanged since 1.0).
pub const OGBENCH_WHEEL: WheelPin = WheelPin {
    project: "ogbench",
    filename: "ogbench-1.2.2-py3-none-any.whl",
    size: 8_940_335,
    sha256: "e0f809be281f2e222283283a300a5cf04fbd6947a6a7b84846fb9da2c30a088d",
};

/// PyPI's simple index (PEP 503 / 691).
pub const PYPI_SIMPLE: &str = "https://pypi.org/simple/";

/// The original Kitchen model, relative to the package folder.
pub const KITCHEN_XML: &str = "kitchen/adept_envs/franka/assets/franka_kitchen_jntpos_act_ab.xml";
/// The original AntMaze ant, relative to the package folder.
pub const ANT_XML: &str = "locomotion/assets/ant.xml";
/// OGBench's point mass, ant and humanoid, relative to its package folder.
pub const OGBENCH_POINT_XML: &str = "locomaze/assets/point.xml";
pub const OGBENCH_ANT_XML: &str = "locomaze/assets/ant.xml";
pub const OGBENCH_HUMANOID_XML: &str = "locomaze/assets/humanoid.xml";

/// A package whose model files tempdata reads: its wheel, what of it is kept, where it is cached
/// and which variable names an installed copy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Package {
    pub wheel: WheelPin,
    /// The cache's folder for it, under [`cache_dir`].
    pub cache_folder: &'static str,
    /// The environment variable naming an installed copy.
    pub env_var: &'static str,
    /// Wheel members kept: the non-Python files under these folders (from the wheel's root).
    pub keep: &'static [&'static str],
    /// Files, relative to the package folder, that a folder must hold to count as its assets.
    pub required: &'static [&'static str],
}

/// D4RL 1.1's Kitchen and AntMaze files.
pub const D4RL: Package = Package {
    wheel: D4RL_WHEEL,
    cache_folder: "d4rl-1.1",
    env_var: "TEMPDATA_D4RL_ASSETS",
    keep: &["d4rl/kitchen/", "d4rl/locomotion/assets/"],
    required: &[KITCHEN_XML, ANT_XML],
};

/// OGBench 1.2.2's locomotion robots.
pub const OGBENCH: Package = Package {
    wheel: OGBENCH_WHEEL,
    cache_folder: "ogbench-1.2.2",
    env_var: "TEMPDATA_OGBENCH_ASSETS",
    keep: &["ogbench/locomaze/assets/"],
    required: &[OGBENCH_POINT_XML, OGBENCH_ANT_XML, OGBENCH_HUMANOID_XML],
};

impl Package {
    /// The name `tempdata assets fetch` takes (the wheel's project).
    pub fn name(&self) -> &'static str {
        self.wheel.project
    }

    /// Whether a wheel member is one of the assets kept.
    pub fn keeps(&self, member: &str) -> bool {
        !member.ends_with('/')
            && !member.ends_with(".py")
            && self.keep.iter().any(|k| member.starts_with(k))
    }

    /// Where `fetch` unpacks the wheel by default.
    pub fn cache(&self) -> PathBuf {
        cache_dir().join(self.cache_folder)
    }

    /// The package folder under `dir`: `dir` itself, or `dir/NAME` (the cache's layout, and a
    /// `site-packages` folder), whichever holds every required file.
    pub fn folder_in(&self, dir: &Path) -> Option<PathBuf> {
        [dir.to_path_buf(), dir.join(self.name())]
            .into_iter()
            .find(|p| self.required.iter().all(|f| p.join(f).is_file()))
    }

    /// The assets named by `flag`, else by the package's variable, else in the cache; `None` when
    /// none is named and the cache has none. A named folder without them is an error.
    pub fn locate(&self, flag: Option<&Path>) -> Result<Option<Located>, AssetsError> {
        let named = flag
            .map(|p| (p.to_path_buf(), Source::Flag))
            .or_else(|| std::env::var_os(self.env_var).map(|p| (PathBuf::from(p), Source::Env)));
        if let Some((dir, source)) = named {
            return match self.folder_in(&dir) {
                Some(package) => Ok(Some(Located { package, source })),
                None => Err(AssetsError::NotAssets {
                    dir,
                    package: self.name(),
                    missing: self.required.join(" and "),
                }),
            };
        }
        Ok(self.folder_in(&self.cache()).map(|package| Located {
            package,
            source: Source::Cache,
        }))
    }
}

/// A package's assets, found.
#[derive(Debug, Clone, PartialEq)]
pub struct Located {
    pub package: PathBuf,
    pub source: Source,
}

/// What can go wrong finding or fetching the assets; each names the file, URL or value.
#[derive(Debug, thiserror::Error)]
pub enum AssetsError {
    #[error("cannot fetch {url}: {message} (is this machine online? an installed package works instead: `--d4rl-assets DIR` or TEMPDATA_D4RL_ASSETS for d4rl, `--ogbench-assets DIR` or TEMPDATA_OGBENCH_ASSETS for ogbench)")]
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
    #[error("{}: no {package} assets there ({missing} are missing); give an installed {package} package's folder or run `tempdata assets fetch {package}`", dir.display())]
    NotAssets {
        dir: PathBuf,
        package: &'static str,
        missing: String,
    },
    #[error("this tempdata was built without downloads (the `download` feature, which `cli` turns on): rebuild with it, or point the package's TEMPDATA_*_ASSETS variable at an installed copy")]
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
    D4RL.cache()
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
    /// The D4RL assets named by `flag`, else by `TEMPDATA_D4RL_ASSETS`, else in the cache
    /// ([`Package::locate`]).
    pub fn locate(flag: Option<&Path>) -> Result<Option<D4rlAssets>, AssetsError> {
        Ok(D4RL.locate(flag)?.map(|l| D4rlAssets {
            package: l.package,
            source: l.source,
        }))
    }

    pub fn kitchen_xml(&self) -> PathBuf {
        self.package.join(KITCHEN_XML)
    }

    pub fn ant_xml(&self) -> PathBuf {
        self.package.join(ANT_XML)
    }
}

/// A folder holding OGBench's locomotion models (the package folder: `locomaze/assets/`).
#[derive(Debug, Clone, PartialEq)]
pub struct OgbenchAssets {
    pub package: PathBuf,
    pub source: Source,
}

impl OgbenchAssets {
    /// The OGBench assets named by `flag`, else by `TEMPDATA_OGBENCH_ASSETS`, else in the cache
    /// ([`Package::locate`]).
    pub fn locate(flag: Option<&Path>) -> Result<Option<OgbenchAssets>, AssetsError> {
        Ok(OGBENCH.locate(flag)?.map(|l| OgbenchAssets {
            package: l.package,
            source: l.source,
        }))
    }

    pub fn point_xml(&self) -> PathBuf {
        self.package.join(OGBENCH_POINT_XML)
    }

    pub fn ant_xml(&self) -> PathBuf {
        self.package.join(OGBENCH_ANT_XML)
    }

    pub fn humanoid_xml(&self) -> PathBuf {
        self.package.join(OGBENCH_HUMANOID_XML)
    }
}

/// What [`fetch_package`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct Fetched {
    pub url: String,
    pub files: usize,
    pub bytes: u64,
    /// False when `dest` already held the assets and nothing was downloaded.
    pub downloaded: bool,
}

/// Fetches D4RL's wheel as `pin` names it (see [`fetch_package`]).
pub fn fetch_wheel(
    index: &str,
    pin: &WheelPin,
    dest: &Path,
    force: bool,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Fetched, AssetsError> {
    let package = Package {
        wheel: *pin,
        ..D4RL
    };
    fetch_package(index, &package, dest, force, progress)
}

/// Fetches the package's pinned wheel from `index` and unpacks its assets into `dest` (which then
/// holds `NAME/...`, e.g. `d4rl/kitchen/...`). Nothing is written to `dest` unless every check
/// passes; a `dest` that already holds the assets is left as it is. A `dest` that holds other
/// files and is not a folder `fetch` wrote is refused unless `force`.
pub fn fetch_package(
    index: &str,
    package: &Package,
    dest: &Path,
    force: bool,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Fetched, AssetsError> {
    if package.folder_in(dest).is_some() {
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
    let (url, counts) = download::fetch_into(index, package, dest, progress)?;
    let (files, bytes) = counts;
    Ok(Fetched {
        url,
        files,
        bytes,
        downloaded: true,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_each_packages_model_files_are_kept() {
        assert!(D4RL.keeps("d4rl/kitchen/adept_models/kitchen/meshes/oven.stl"));
        assert!(D4RL.keeps(&format!("d4rl/{KITCHEN_XML}")));
        assert!(D4RL.keeps("d4rl/locomotion/assets/ant.xml"));
        assert!(!D4RL.keeps("d4rl/kitchen/kitchen_envs.py"));
        assert!(!D4RL.keeps("d4rl/locomotion/ant.py"));
        assert!(!D4RL.keeps("d4rl/hand_manipulation_suite/assets/DAPG_door.xml"));
        assert!(!D4RL.keeps("d4rl-1.1.dist-info/RECORD"));
        assert!(OGBENCH.keeps(&format!("ogbench/{OGBENCH_ANT_XML}")));
        assert!(!OGBENCH.keeps("ogbench/locomaze/maze.py"));
        assert!(!OGBENCH.keeps("ogbench/manipspace/descriptions/ur5e/ur5e.xml"));
        assert!(!OGBENCH.keeps("d4rl/locomotion/assets/ant.xml"));
    }
}
