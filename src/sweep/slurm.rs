//! Slurm as the sweep's engine on a cluster: one job array with a task per unfinished run, each
//! task the same `tempdata sweep FILE --out DIR --task I` the local pool runs, on a shared path.
//! The watcher polls `squeue` and the run folders; nothing of a scheduler is re-implemented here.

use std::path::{Path, PathBuf};
use std::process::Command;

/// Everything the array script needs.
#[derive(Debug, Clone)]
pub struct ArrayJob {
    pub name: String,
    /// The `tempdata` binary; compute nodes must see it at this path.
    pub binary: PathBuf,
    pub sweep_file: PathBuf,
    pub out: PathBuf,
    /// Run indices of the plan to submit.
    pub tasks: Vec<usize>,
    pub threads: usize,
    /// At most this many tasks at once (`%N`), if set.
    pub max_parallel: Option<usize>,
    /// The plan's fingerprint: a task refuses to run if the sweep file changed after submission.
    pub plan: String,
}

/// `0-3,7,9-10`: Slurm's array syntax for a sorted list of indices.
pub fn array_ranges(indices: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < indices.len() {
        let start = indices[i];
        let mut end = start;
        while i + 1 < indices.len() && indices[i + 1] == end + 1 {
            i += 1;
            end = indices[i];
        }
        parts.push(if start == end {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
        i += 1;
    }
    parts.join(",")
}

/// A path quoted for a POSIX shell.
fn quoted(p: &Path) -> String {
    format!("'{}'", p.display().to_string().replace('\'', r"'\''"))
}

impl ArrayJob {
    /// The `sbatch` script: one array task per run, logs in `OUT/slurm/`.
    pub fn script(&self) -> String {
        let logs = self.out.join("slurm");
        let limit = self.max_parallel.map_or(String::new(), |n| format!("%{n}"));
        let job_name: String = format!("tempdata-{}", self.name)
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        format!(
            "#!/bin/bash\n\
             # tempdata sweep {name}: one array task per run (written by `tempdata sweep --slurm`).\n\
             #SBATCH --job-name={job_name}\n\
             #SBATCH --array={array}{limit}\n\
             #SBATCH --ntasks=1\n\
             #SBATCH --cpus-per-task={threads}\n\
             #SBATCH --output={logs}/%A_%a.log\n\
             #SBATCH --open-mode=append\n\
             set -euo pipefail\n\
             export RAYON_NUM_THREADS={threads}\n\
             exec {binary} sweep {file} --out {out} --task \"$SLURM_ARRAY_TASK_ID\" --plan {plan} --threads {threads}\n",
            name = self.name,
            array = array_ranges(&self.tasks),
            threads = self.threads,
            logs = logs.display(),
            binary = quoted(&self.binary),
            file = quoted(&self.sweep_file),
            out = quoted(&self.out),
            plan = self.plan,
        )
    }
}

/// A Slurm command that failed or is missing.
#[derive(Debug, thiserror::Error)]
#[error("{command}: {why}")]
pub struct SlurmError {
    pub command: String,
    pub why: String,
}

fn run(cmd: &mut Command) -> Result<String, SlurmError> {
    let command = format!("{cmd:?}").replace('"', "");
    let out = cmd.output().map_err(|e| SlurmError {
        command: command.clone(),
        why: format!("{e} (is Slurm installed, and sbatch/squeue on PATH?)"),
    })?;
    if !out.status.success() {
        return Err(SlurmError {
            command,
            why: format!(
                "{}: {}",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            ),
        });
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Submits the script with `sbatch --parsable` and returns the job id.
pub fn submit(script: &Path, extra_args: &[String]) -> Result<String, SlurmError> {
    let out = run(Command::new("sbatch")
        .arg("--parsable")
        .args(extra_args)
        .arg(script))?;
    // `--parsable` prints `ID` or `ID;CLUSTER`.
    let id = out.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        return Err(SlurmError {
            command: "sbatch --parsable".into(),
            why: format!("unexpected answer {:?}", out.trim()),
        });
    }
    Ok(id)
}

/// Array tasks of job `id` that are still pending or running.
pub fn live_tasks(id: &str) -> Result<usize, SlurmError> {
    match run(Command::new("squeue").args(["-h", "-r", "-j", id, "-o", "%i %T"])) {
        Ok(out) => Ok(out.lines().filter(|l| !l.trim().is_empty()).count()),
        // Once a finished job is purged from the controller, squeue no longer knows its id.
        Err(e) if e.why.contains("Invalid job id") => Ok(0),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_ranges_compress_consecutive_indices() {
        assert_eq!(array_ranges(&[0, 1, 2, 3, 7, 9, 10]), "0-3,7,9-10");
        assert_eq!(array_ranges(&[5]), "5");
        assert_eq!(array_ranges(&[]), "");
    }

    #[test]
    fn script_runs_each_task_with_the_same_command_as_the_pool() {
        let job = ArrayJob {
            name: "long horizon".into(),
            binary: "/opt/tempdata".into(),
            sweep_file: "/s/it's.toml".into(),
            out: "/shared/out".into(),
            tasks: vec![0, 1, 4],
            threads: 2,
            max_parallel: Some(8),
            plan: "0123abcd".into(),
        };
        let s = job.script();
        assert!(s.starts_with("#!/bin/bash\n"), "{s}");
        assert!(s.contains("#SBATCH --array=0-1,4%8\n"), "{s}");
        assert!(
            s.contains("#SBATCH --job-name=tempdata-long_horizon\n"),
            "{s}"
        );
        assert!(s.contains("#SBATCH --cpus-per-task=2\n"), "{s}");
        assert!(
            s.contains("#SBATCH --output=/shared/out/slurm/%A_%a.log\n"),
            "{s}"
        );
        assert!(s.contains("exec '/opt/tempdata' sweep '/s/it'\\''s.toml' --out '/shared/out' --task \"$SLURM_ARRAY_TASK_ID\" --plan 0123abcd --threads 2\n"), "{s}");
    }
}
