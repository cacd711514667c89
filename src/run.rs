//! The run folder shared by `train` and `expert train`: where the config, the metrics log, the
//! checkpoint and the evaluation live, and its lifecycle: a fresh start clears what an earlier
//! run left, a resume recovers the checkpoint a killed writer left between its renames and drops
//! the metric rows logged after that checkpoint, and every write is atomic ([`crate::fsx`]).

use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use crate::fsx::{self, WriteError};

/// Paths of a run folder.
#[derive(Debug, Clone)]
pub struct RunDir(pub PathBuf);

impl RunDir {
    pub fn root(&self) -> &Path {
        &self.0
    }
    pub fn config(&self) -> PathBuf {
        self.0.join("config.toml")
    }
    pub fn checkpoint(&self) -> PathBuf {
        self.0.join("checkpoint")
    }
    pub fn jsonl(&self) -> PathBuf {
        self.0.join("metrics.jsonl")
    }
    pub fn csv(&self) -> PathBuf {
        self.0.join("metrics.csv")
    }
    pub fn eval(&self) -> PathBuf {
        self.0.join("eval.json")
    }
    /// The checkpoint's counters (`{"step": N, ...}`).
    pub fn checkpoint_state(&self) -> PathBuf {
        self.checkpoint().join("state.json")
    }

    /// Starts the run afresh: the folder exists, `config.toml` holds `config`, and the metrics
    /// and checkpoint of an earlier run in the same folder are gone.
    pub fn start_fresh(&self, config: &str) -> Result<(), WriteError> {
        fs::create_dir_all(&self.0).map_err(|source| WriteError {
            path: self.0.clone(),
            source,
        })?;
        fsx::write_bytes(&self.config(), config.as_bytes())?;
        for p in [self.jsonl(), self.csv()] {
            let _ = fs::remove_file(p);
        }
        let _ = fs::remove_dir_all(self.checkpoint());
        Ok(())
    }

    /// Before a resume: a writer killed mid-checkpoint leaves a temporary folder, or the previous
    /// checkpoint moved aside with the new one not yet in place; both are mended here.
    pub fn recover(&self) -> Result<(), WriteError> {
        fsx::recover_dir(&self.checkpoint()).map_err(|source| WriteError {
            path: self.checkpoint(),
            source,
        })?;
        fsx::remove_stale_temps(&self.0, "");
        Ok(())
    }

    /// Drops the metric rows logged after `step` (they belong to work the checkpoint does not
    /// hold), in the JSONL and, where there is one, the CSV log.
    pub fn truncate_metrics(&self, step: u64) -> Result<(), WriteError> {
        retain_metrics_through(&self.jsonl(), step)?;
        retain_metrics_through(&self.csv(), step)
    }

    /// Replaces the checkpoint by what `fill` writes into a fresh folder ([`fsx::replace_dir`]).
    pub fn save_checkpoint<E: From<WriteError>>(
        &self,
        fill: impl FnOnce(&Path) -> Result<(), E>,
    ) -> Result<(), E> {
        let dir = self.checkpoint();
        fsx::replace_dir(&dir, fill, |source| {
            E::from(WriteError {
                path: dir.clone(),
                source,
            })
        })
    }
}

/// Keeps the rows of a metrics file (`.csv`: header + `step,...` rows; otherwise JSON lines with a
/// `step` field) whose step is at most `step`; a missing file is left missing.
pub fn retain_metrics_through(path: &Path, step: u64) -> Result<(), WriteError> {
    let csv = path.extension().is_some_and(|e| e == "csv");
    let keep = |line: &str| {
        if csv {
            line.starts_with("step,")
                || line
                    .split(',')
                    .next()
                    .and_then(|s| s.parse::<u64>().ok())
                    .is_some_and(|s| s <= step)
        } else {
            serde_json::from_str::<serde_json::Value>(line)
                .ok()
                .and_then(|v| v["step"].as_u64())
                .is_some_and(|s| s <= step)
        }
    };
    let Ok(text) = fs::read_to_string(path) else {
        return Ok(());
    };
    let kept: String = text
        .lines()
        .filter(|l| keep(l))
        .map(|l| format!("{l}\n"))
        .collect();
    fsx::write_bytes(path, kept.as_bytes())
}

/// Appends metric rows to a run's `metrics.jsonl` (one JSON object a line, keys sorted) and,
/// when asked for, `metrics.csv` (`step,phase,name,value`).
pub struct MetricsLog {
    jsonl: fs::File,
    csv: Option<fs::File>,
    jsonl_path: PathBuf,
    csv_path: PathBuf,
}

impl MetricsLog {
    pub fn open(run: &RunDir, with_csv: bool) -> Result<MetricsLog, WriteError> {
        let open = |p: &Path| {
            fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(p)
                .map_err(|source| WriteError {
                    path: p.to_path_buf(),
                    source,
                })
        };
        let csv = if with_csv {
            let new_csv = !run.csv().exists();
            let mut csv = open(&run.csv())?;
            if new_csv {
                writeln!(csv, "step,phase,name,value").map_err(|source| WriteError {
                    path: run.csv(),
                    source,
                })?;
            }
            Some(csv)
        } else {
            None
        };
        Ok(MetricsLog {
            jsonl: open(&run.jsonl())?,
            csv,
            jsonl_path: run.jsonl(),
            csv_path: run.csv(),
        })
    }

    /// One row: `step`, `phase`, `wall_s` and the named values.
    pub fn write(
        &mut self,
        step: u64,
        phase: &str,
        values: &[(String, f64)],
        wall_s: f64,
    ) -> Result<(), WriteError> {
        let mut obj = serde_json::Map::new();
        obj.insert("step".into(), step.into());
        obj.insert("phase".into(), phase.into());
        obj.insert("wall_s".into(), wall_s.into());
        for (k, v) in values {
            obj.insert(k.clone(), (*v).into());
            if let Some(csv) = &mut self.csv {
                writeln!(csv, "{step},{phase},{k},{v}").map_err(|source| WriteError {
                    path: self.csv_path.clone(),
                    source,
                })?;
            }
        }
        self.write_json(&serde_json::Value::Object(obj))
    }

    /// One JSON row as it is (it must carry a `step` for resumes to truncate it).
    pub fn write_json(&mut self, row: &serde_json::Value) -> Result<(), WriteError> {
        writeln!(self.jsonl, "{row}").map_err(|source| WriteError {
            path: self.jsonl_path.clone(),
            source,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_resume_keeps_the_rows_its_checkpoint_holds() {
        let dir = tempfile::tempdir().unwrap();
        let run = RunDir(dir.path().join("run"));
        run.start_fresh("seed = 1\n").unwrap();
        let mut log = MetricsLog::open(&run, true).unwrap();
        for step in [10, 20, 30] {
            log.write(step, "policy", &[("loss".into(), step as f64)], 0.5)
                .unwrap();
        }
        drop(log);
        run.truncate_metrics(20).unwrap();
        let jsonl = fs::read_to_string(run.jsonl()).unwrap();
        assert_eq!(jsonl.lines().count(), 2, "{jsonl}");
        assert_eq!(
            fs::read_to_string(run.csv()).unwrap(),
            "step,phase,name,value\n10,policy,loss,10\n20,policy,loss,20\n"
        );
        // A fresh start in the same folder clears the old run.
        run.save_checkpoint(|t| {
            fs::write(t.join("state.json"), b"{\"step\": 20}").map_err(|source| WriteError {
                path: t.to_path_buf(),
                source,
            })
        })
        .unwrap();
        run.start_fresh("seed = 2\n").unwrap();
        assert!(!run.jsonl().exists() && !run.csv().exists() && !run.checkpoint().exists());
        assert_eq!(fs::read_to_string(run.config()).unwrap(), "seed = 2\n");
    }
}
