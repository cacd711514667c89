//! `manifest.json` of a sweep run: what ran, on what, from which inputs, for how long. Written at
//! the start of every attempt (unfinished) and again when the run is evaluated, so a reader can
//! tell a finished run from a killed one and reproduce either.

use std::fs;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::plan::EvalPlan;

/// The git commit the binary was built from (`unknown` outside a git checkout).
pub const GIT_COMMIT: &str = env!("TEMPDATA_GIT_COMMIT");

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub tempdata_version: String,
    /// The build of the latest attempt.
    pub git_commit: String,
    /// Every build that trained the run, in the order each first did: a run resumed by another
    /// binary lists both, so a reader can see that its result spans builds (manifests written
    /// before this was recorded have none; [`Manifest::builds`] falls back to `git_commit`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub builds: Vec<String>,
    pub mujoco_version: String,
    pub host: String,
    pub cpu: CpuInfo,
    /// Worker threads of the run.
    pub threads: usize,
    pub sweep: SweepEntry,
    pub dataset: DatasetInfo,
    /// The simulator model the environment ran on: tempdata's or the original D4RL file, with
    /// its digest (absent in manifests written before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<crate::envs::ModelInfo>,
    /// The resolved configuration (also in config.toml).
    pub config: serde_json::Value,
    /// Gradient updates in all.
    pub updates: u64,
    pub eval: EvalPlan,
    /// Attempts so far (1 + resumes).
    pub attempts: u32,
    /// Wall and CPU seconds over every attempt.
    pub wall_s: f64,
    pub cpu_s: f64,
    /// Evaluated and complete.
    pub finished: bool,
    /// The last attempt's failure, if it failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

impl Manifest {
    /// The builds that trained the run ([`Manifest::builds`], or the latest attempt's alone in
    /// manifests from before they were recorded).
    pub fn builds(&self) -> &[String] {
        if self.builds.is_empty() {
            std::slice::from_ref(&self.git_commit)
        } else {
            &self.builds
        }
    }
}

/// The builds after an attempt by `now`: the previous attempts' and `now`, each once.
pub fn builds_after(previous: Option<&Manifest>, now: &str) -> Vec<String> {
    let mut builds = previous.map_or_else(Vec::new, |m| m.builds().to_vec());
    if !builds.iter().any(|b| b == now) {
        builds.push(now.to_string());
    }
    builds
}

/// Where in the sweep the run sits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepEntry {
    pub name: String,
    pub file: String,
    pub task: String,
    pub method: String,
    pub agent: String,
    pub variant: String,
    pub seed: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetInfo {
    pub path: String,
    pub bytes: u64,
    pub sha256: String,
    /// The `tempdata collect` flags the sweep made the file with (absent for a file the sweep
    /// read as it was, and in manifests written before they were recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collect: Option<Vec<String>>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CpuInfo {
    pub model: String,
    pub cores: usize,
    /// The SIMD features the kernels dispatch on that this CPU has.
    pub features: Vec<String>,
}

impl CpuInfo {
    pub fn detect() -> CpuInfo {
        let model = fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|t| {
                t.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split_once(':'))
                    .map(|(_, v)| v.trim().to_string())
            })
            .unwrap_or_else(|| std::env::consts::ARCH.to_string());
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let mut features = Vec::new();
        #[cfg(target_arch = "x86_64")]
        {
            let have = [
                ("avx", std::arch::is_x86_feature_detected!("avx")),
                ("avx2", std::arch::is_x86_feature_detected!("avx2")),
                ("fma", std::arch::is_x86_feature_detected!("fma")),
                ("avx512f", std::arch::is_x86_feature_detected!("avx512f")),
            ];
            features.extend(
                have.iter()
                    .filter(|(_, on)| *on)
                    .map(|(n, _)| n.to_string()),
            );
        }
        CpuInfo {
            model,
            cores,
            features,
        }
    }
}

/// The machine's host name.
pub fn host_name() -> String {
    fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unknown".into())
}

/// SHA-256 and size of a file.
pub fn file_digest(path: &Path) -> std::io::Result<(String, u64)> {
    crate::fsx::sha256_file(path)
}

/// CPU seconds (user + system) this process has used, all threads.
pub fn process_cpu_seconds() -> f64 {
    use nix::sys::resource::{getrusage, UsageWho};
    let Ok(usage) = getrusage(UsageWho::RUSAGE_SELF) else {
        return 0.0;
    };
    let secs = |t: nix::sys::time::TimeVal| t.tv_sec() as f64 + t.tv_usec() as f64 * 1e-6;
    secs(usage.user_time()) + secs(usage.system_time())
}

/// Reads a manifest; `None` when there is none or it does not parse (a run from another version).
pub fn read(path: &Path) -> Option<Manifest> {
    serde_json::from_str(&crate::fsx::read_small_text(path).ok()?).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn digest_of_a_known_string() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("abc");
        fs::write(&p, b"abc").unwrap();
        let (hex, bytes) = file_digest(&p).unwrap();
        assert_eq!(bytes, 3);
        assert_eq!(
            hex,
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    /// A resume by another binary adds its build once; the same binary adds nothing; a manifest
    /// from before builds were recorded contributes the one build it names.
    #[test]
    fn builds_list_every_binary_that_trained_the_run_once() {
        assert_eq!(builds_after(None, "a"), ["a"]);
        let mut m: Manifest = serde_json::from_value(serde_json::json!({
            "tempdata_version": "0", "git_commit": "old", "mujoco_version": "2.2.2",
            "host": "h", "cpu": {"model": "m", "cores": 2, "features": []}, "threads": 1,
            "sweep": {"name": "s", "file": "f", "task": "t", "method": "x", "agent": "gcbc",
                      "variant": "quick", "seed": 1},
            "dataset": {"path": "d", "bytes": 1, "sha256": "0"}, "config": {}, "updates": 1,
            "eval": {"episodes": 1, "seed": 2}, "attempts": 1, "wall_s": 0.0, "cpu_s": 0.0,
            "finished": false,
        }))
        .unwrap();
        assert_eq!(m.builds(), ["old"]);
        assert_eq!(builds_after(Some(&m), "old"), ["old"]);
        m.builds = builds_after(Some(&m), "new");
        m.git_commit = "new".into();
        assert_eq!(m.builds, ["old", "new"]);
        assert_eq!(builds_after(Some(&m), "old"), ["old", "new"]);
        let text = serde_json::to_string(&m).unwrap();
        assert!(text.contains(r#""builds":["old","new"]"#), "{text}");
    }

    #[test]
    fn cpu_time_grows_with_work() {
        let before = process_cpu_seconds();
        let mut x = 0u64;
        let start = std::time::Instant::now();
        while start.elapsed().as_millis() < 60 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
        }
        std::hint::black_box(x);
        assert!(process_cpu_seconds() > before);
    }
}
