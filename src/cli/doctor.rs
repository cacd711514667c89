//! `tempdata doctor`: what this machine gives tempdata, one line per part, each ok, warn or
//! fail with what to do about it.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use serde::Serialize;

use tempdata::envs::EnvFactory;
use tempdata::sim;

#[derive(Debug, Args)]
pub struct DoctorArgs {
    /// Folder whose free disk space is checked (where runs and datasets will go).
    #[arg(long, default_value = ".")]
    dir: PathBuf,
    /// Print the checks as JSON instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
enum Level {
    Ok,
    Warn,
    Fail,
}

#[derive(Debug, Serialize)]
struct Check {
    name: &'static str,
    level: Level,
    detail: String,
    /// What to do, where the level is not ok.
    #[serde(skip_serializing_if = "Option::is_none")]
    fix: Option<String>,
}

fn ok(name: &'static str, detail: String) -> Check {
    Check {
        name,
        level: Level::Ok,
        detail,
        fix: None,
    }
}

fn not_ok(name: &'static str, level: Level, detail: String, fix: &str) -> Check {
    Check {
        name,
        level,
        detail,
        fix: Some(fix.to_string()),
    }
}

/// The MuJoCo release tempdata's datasets and tests are pinned to (bit-for-bit results need it).
const MUJOCO_PINNED: i32 = 222;
/// Free disk below which a sweep's datasets and checkpoints may not fit.
const DISK_WARN_BYTES: u64 = 5 << 30;
const DISK_FAIL_BYTES: u64 = 200 << 20;

pub fn run(args: DoctorArgs) -> anyhow::Result<()> {
    let checks = vec![
        mujoco(),
        rendering(),
        hdf5(),
        cpu(),
        threads(),
        disk(&args.dir),
        font(),
        gpu(),
        slurm(),
    ];
    if args.json {
        println!("{}", serde_json::to_string_pretty(&checks)?);
    } else {
        for c in &checks {
            let level = match c.level {
                Level::Ok => "ok",
                Level::Warn => "warn",
                Level::Fail => "FAIL",
            };
            println!("{level:<5} {:<10} {}", c.name, c.detail);
            if let Some(fix) = &c.fix {
                println!("{:<16} -> {fix}", "");
            }
        }
    }
    let failed: Vec<&str> = checks
        .iter()
        .filter(|c| c.level == Level::Fail)
        .map(|c| c.name)
        .collect();
    anyhow::ensure!(failed.is_empty(), "doctor: {} failed", failed.join(", "));
    Ok(())
}

fn version_text(v: i32) -> String {
    format!("{}.{}.{}", v / 100, (v / 10) % 10, v % 10)
}

fn mujoco() -> Check {
    let linked = sim::mujoco_version();
    let header = sim::HEADER_VERSION as i32;
    let path =
        sim::mujoco_library_path().map_or("path unknown".to_string(), |p| p.display().to_string());
    let detail = format!(
        "{} ({path}; headers {})",
        version_text(linked),
        version_text(header)
    );
    if linked != header {
        not_ok("mujoco", Level::Fail, detail, "the library and the headers tempdata was built with differ: rebuild (`cargo build --release`) against the installed libmujoco-dev")
    } else if linked != MUJOCO_PINNED {
        not_ok("mujoco", Level::Warn, detail, "results and the committed tables are for MuJoCo 2.2.2 (Debian bookworm's libmujoco-dev); other releases run but numbers will differ")
    } else {
        ok("mujoco", detail)
    }
}

/// Renders one small frame of pointmaze-umaze off-screen.
fn rendering() -> Check {
    let fix = "install libosmesa6 (`make deps`); videos, pixel datasets and pixel agents need it";
    let result = (|| -> anyhow::Result<(f64, usize)> {
        let factory = EnvFactory::new("pointmaze-umaze")?;
        let mut env = factory.make()?;
        env.reset(0);
        let camera = tempdata::render::camera_for(env.as_ref(), tempdata::render::View::Overview);
        let start = Instant::now();
        let mut r = sim::Renderer::new(factory.model().clone(), 64, 64)?;
        let frame = r.render(&env.sim_state(), &camera, None)?;
        let colours: std::collections::BTreeSet<&[u8]> = frame.rgb.chunks(3).collect();
        Ok((start.elapsed().as_secs_f64() * 1e3, colours.len()))
    })();
    match result {
        Ok((ms, colours)) if colours > 1 => ok(
            "rendering",
            format!("OSMesa off-screen: a 64x64 frame in {ms:.0} ms"),
        ),
        Ok(_) => not_ok(
            "rendering",
            Level::Fail,
            "OSMesa rendered a blank frame".into(),
            fix,
        ),
        Err(e) => not_ok("rendering", Level::Fail, format!("{e:#}"), fix),
    }
}

fn hdf5() -> Check {
    let (a, b, c) = hdf5::library_version();
    let detail = format!(
        "HDF5 {a}.{b}.{c}{}",
        if hdf5::is_library_threadsafe() {
            " (thread-safe build)"
        } else {
            ""
        }
    );
    // Linked statically from hdf5-metno-src (Cargo.toml); an older library would mean a build
    // against a system HDF5, which crashes on some damaged files (tests/corpus).
    if (a, b) < (1, 14) {
        not_ok(
            "hdf5",
            Level::Warn,
            detail,
            "tempdata is meant to link HDF5 2.2 statically (Cargo.toml `static` feature); older libraries segfault on some damaged files",
        )
    } else {
        ok("hdf5", format!("{detail}, linked statically"))
    }
}

fn cpu() -> Check {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    #[cfg(target_arch = "x86_64")]
    {
        let has = |f: &str| match f {
            "avx2" => std::arch::is_x86_feature_detected!("avx2"),
            "fma" => std::arch::is_x86_feature_detected!("fma"),
            "avx512f" => std::arch::is_x86_feature_detected!("avx512f"),
            "avx512vl" => std::arch::is_x86_feature_detected!("avx512vl"),
            _ => false,
        };
        let features: Vec<&str> = ["avx2", "fma", "avx512f", "avx512vl"]
            .into_iter()
            .filter(|f| has(f))
            .collect();
        let kernels = if has("avx512f") && has("avx512vl") {
            "AVX-512 matrix and update kernels"
        } else if has("avx2") && has("fma") {
            "AVX2+FMA matrix and update kernels"
        } else {
            "scalar kernels"
        };
        let detail = format!(
            "{model}; {}; {kernels}",
            if features.is_empty() {
                "no AVX2/FMA/AVX-512".to_string()
            } else {
                features.join(" ")
            }
        );
        if !(has("avx2") && has("fma")) {
            return not_ok(
                "cpu",
                Level::Warn,
                detail,
                "without AVX2+FMA training runs several times slower; results stay the same",
            );
        }
        ok("cpu", detail)
    }
    #[cfg(not(target_arch = "x86_64"))]
    not_ok(
        "cpu",
        Level::Warn,
        format!("{model}; not x86-64: portable kernels"),
        "tempdata is measured on x86-64; other architectures run the portable code paths",
    )
}

fn threads() -> Check {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let pool = rayon::current_num_threads();
    let env = std::env::var("RAYON_NUM_THREADS").map_or("unset".to_string(), |v| v);
    let detail = format!("{cores} cores, {pool} worker threads (RAYON_NUM_THREADS {env}); sweeps: `--jobs {cores} --threads 1`");
    if pool > cores {
        not_ok("threads", Level::Warn, detail, "more worker threads than cores slows training; pass --threads with at most the core count")
    } else {
        ok("threads", detail)
    }
}

fn disk(dir: &Path) -> Check {
    let fix = "free space or point --out at a bigger disk: a 2M-row maze dataset is ~110 MB, an AntMaze one ~250 MB, each run folder a few MB";
    let Some(free) = free_bytes(dir) else {
        return not_ok(
            "disk",
            Level::Warn,
            format!("{}: cannot read the free space", dir.display()),
            "pass --dir with an existing folder",
        );
    };
    let detail = format!(
        "{:.1} GiB free in {}",
        free as f64 / (1u64 << 30) as f64,
        dir.display()
    );
    if free < DISK_FAIL_BYTES {
        not_ok("disk", Level::Fail, detail, fix)
    } else if free < DISK_WARN_BYTES {
        not_ok("disk", Level::Warn, detail, fix)
    } else {
        ok("disk", detail)
    }
}

fn free_bytes(dir: &Path) -> Option<u64> {
    let st = nix::sys::statvfs::statvfs(dir).ok()?;
    Some(st.blocks_available() as u64 * st.fragment_size() as u64)
}

fn font() -> Check {
    match tempdata::render::plot::find_font() {
        Ok(path) => ok("font", format!("{} (figures)", path.display())),
        Err(e) => not_ok("font", Level::Warn, e, "install fonts-dejavu-core (`make deps`) or set TEMPDATA_FONT; heatmaps, curves and reports need it"),
    }
}

fn gpu() -> Check {
    let nvidia =
        Path::new("/proc/driver/nvidia/gpus").is_dir() || Path::new("/dev/nvidia0").exists();
    ok(
        "gpu",
        if nvidia {
            "an NVIDIA GPU is present; tempdata computes on the CPU and does not use it".into()
        } else {
            "none (not needed: tempdata computes on the CPU)".into()
        },
    )
}

fn slurm() -> Check {
    let on_path = |name: &str| {
        std::env::var_os("PATH")
            .is_some_and(|p| std::env::split_paths(&p).any(|d| d.join(name).is_file()))
    };
    if on_path("sbatch") && on_path("squeue") {
        ok(
            "slurm",
            "sbatch and squeue found (`sweep --slurm` can submit)".into(),
        )
    } else {
        ok(
            "slurm",
            "not installed (only `sweep --slurm` needs sbatch and squeue)".into(),
        )
    }
}
