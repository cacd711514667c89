//! `tempdata assets`: model files from the D4RL and OGBench packages, fetched into the cache or
//! found where the user has them.

use std::path::PathBuf;

use clap::{Args, Subcommand, ValueEnum};

use tempdata::assets::{self, D4rlAssets, OgbenchAssets, Source};

#[derive(Debug, Subcommand)]
pub enum AssetsCommand {
    /// Download a package's model files into tempdata's cache, checked against the wheel's
    /// SHA-256 (`d4rl`: the d4rl 1.1 wheel from PyPI, 26 MB, of which the Kitchen and AntMaze
    /// assets are kept; `ogbench`: the ogbench 1.2.2 wheel, 9 MB, of which the locomotion robots).
    Fetch(FetchArgs),
    /// Say where each package's assets are found (a folder given, TEMPDATA_D4RL_ASSETS /
    /// TEMPDATA_OGBENCH_ASSETS, or the cache) and check that MuJoCo compiles their models.
    Where(WhereArgs),
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Package {
    /// d4rl 1.1 (Apache-2.0): the Kitchen's Franka and kitchen scene, the AntMaze ant.
    D4rl,
    /// ogbench 1.2.2 (MIT): the point mass, ant and humanoid of OGBench's locomotion mazes.
    Ogbench,
}

impl Package {
    fn spec(self) -> assets::Package {
        match self {
            Package::D4rl => assets::D4RL,
            Package::Ogbench => assets::OGBENCH,
        }
    }
}

#[derive(Debug, Args)]
pub struct FetchArgs {
    package: Package,
    /// Folder to unpack into (default: the cache, `~/.cache/tempdata/d4rl-1.1` or
    /// `.../ogbench-1.2.2`, under TEMPDATA_CACHE / XDG_CACHE_HOME where set).
    #[arg(long)]
    to: Option<PathBuf>,
    /// A PEP 691 package index (a mirror) instead of PyPI's.
    #[arg(long, default_value = assets::PYPI_SIMPLE)]
    index: String,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
    /// Replace `--to` even if it holds files that are not a tempdata asset cache.
    #[arg(long)]
    force: bool,
}

#[derive(Debug, Args)]
pub struct WhereArgs {
    /// An installed d4rl package (its `site-packages/d4rl`) or a folder `fetch` unpacked into.
    #[arg(long = "d4rl-assets", value_name = "DIR")]
    d4rl_assets: Option<PathBuf>,
    /// An installed ogbench package (its `site-packages/ogbench`) or a folder `fetch` unpacked
    /// into.
    #[arg(long = "ogbench-assets", value_name = "DIR")]
    ogbench_assets: Option<PathBuf>,
}

pub fn run(cmd: AssetsCommand) -> anyhow::Result<()> {
    match cmd {
        AssetsCommand::Fetch(a) => fetch(a),
        AssetsCommand::Where(a) => where_are(a),
    }
}

fn fetch(a: FetchArgs) -> anyhow::Result<()> {
    let package = a.package.spec();
    let pin = package.wheel;
    let dest = a.to.unwrap_or_else(|| package.cache());
    let bar = super::progress::bar(pin.size, package.name(), a.quiet);
    let f = assets::fetch_package(&a.index, &package, &dest, a.force, &mut |done, _| {
        bar.set_position(done)
    })?;
    bar.finish_and_clear();
    if f.downloaded {
        println!(
            "{}: {} files ({:.1} MB) from {} ({}, SHA-256 {})",
            dest.display(),
            f.files,
            f.bytes as f64 / 1e6,
            pin.filename,
            f.url,
            pin.sha256
        );
    } else {
        println!(
            "{}: the {} assets are already there",
            dest.display(),
            package.name()
        );
    }
    Ok(())
}

fn how(source: Source, env_var: &str) -> &str {
    match source {
        Source::Flag => "the command line",
        Source::Env => env_var,
        Source::Cache => "the cache",
    }
}

fn where_are(a: WhereArgs) -> anyhow::Result<()> {
    match D4rlAssets::locate(a.d4rl_assets.as_deref())? {
        None => println!(
            "no D4RL assets: none named (--d4rl-assets, TEMPDATA_D4RL_ASSETS) and none in {} (`tempdata assets fetch d4rl`)",
            assets::d4rl_cache().display()
        ),
        Some(found) => {
            let from = how(found.source, assets::D4RL.env_var);
            println!("D4RL assets: {} (from {from})", found.package.display());
            report_models(&[("kitchen", found.kitchen_xml()), ("ant", found.ant_xml())])?;
        }
    }
    match OgbenchAssets::locate(a.ogbench_assets.as_deref())? {
        None => println!(
            "no OGBench assets: none named (--ogbench-assets, TEMPDATA_OGBENCH_ASSETS) and none in {} (`tempdata assets fetch ogbench`)",
            assets::OGBENCH.cache().display()
        ),
        Some(found) => {
            let from = how(found.source, assets::OGBENCH.env_var);
            println!("OGBench assets: {} (from {from})", found.package.display());
            report_models(&[
                ("point", found.point_xml()),
                ("ant", found.ant_xml()),
                ("humanoid", found.humanoid_xml()),
            ])?;
        }
    }
    Ok(())
}

/// Compiles each model and prints its sizes.
fn report_models(models: &[(&str, PathBuf)]) -> anyhow::Result<()> {
    for (what, path) in models {
        let m = tempdata::sim::Model::from_xml_file(path)?;
        println!(
            "  {what}: {} compiles: nq {}, nv {}, nu {}",
            path.display(),
            m.nq(),
            m.nv(),
            m.nu()
        );
    }
    Ok(())
}
