//! A sweep's records: each finished run's small files (configuration, manifest, metrics,
//! evaluation, log) without its checkpoint, mirrored into a folder meant to be kept in version
//! control (`tempdata sweep --records DIR`). A sweep started again where its run folders are
//! gone (a new machine, a cleaned disk) restores its finished runs from there instead of
//! training them again, and `tempdata report` reads the records as it reads run folders.

use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use super::plan::{inside, lexical, Plan, PlannedRun};
use super::task::{self, RunState};

/// The run's record folder: its path under the sweep folder, under `records`; refused unless
/// it lies inside `records`.
pub fn record_dir(plan: &Plan, run: &PlannedRun, records: &Path) -> io::Result<PathBuf> {
    let dir = run
        .dir
        .strip_prefix(&plan.out)
        .map(|rel| records.join(rel))
        .ok()
        .filter(|dir| inside(records, dir));
    dir.ok_or_else(|| {
        io::Error::new(
            io::ErrorKind::InvalidInput,
            format!(
                "run folder {} has no place under the records in {}",
                run.dir.display(),
                records.display()
            ),
        )
    })
}

/// Refuses a records folder that is the sweep folder, lies inside it or holds it (exit 2):
/// saving a record replaces its folder whole, so a record folder that is also a run folder
/// would lose the run's checkpoint, and one run's record could replace others' runs.
pub fn check_apart(out: &Path, records: &Path) -> Result<(), crate::BadUsage> {
    let (o, r) = (resolved(out), resolved(records));
    let how = if o == r {
        "is"
    } else if r.starts_with(&o) {
        "lies inside"
    } else if o.starts_with(&r) {
        "holds"
    } else {
        return Ok(());
    };
    Err(crate::BadUsage(format!(
        "--records {} {how} the sweep folder {}: saving a record replaces its folder whole, which \
         would delete run folders' checkpoints; give the records a folder of their own",
        records.display(),
        out.display()
    )))
}

/// `path` absolute and [`lexical`], with its deepest existing ancestor canonicalised (symbolic
/// links followed), so that two spellings of one folder compare equal before it exists.
fn resolved(path: &Path) -> PathBuf {
    let path = lexical(path);
    let mut missing = Vec::new();
    let mut base = path.as_path();
    loop {
        if let Ok(real) = base.canonicalize() {
            return missing.iter().rev().fold(real, |p, name| p.join(name));
        }
        match (base.parent(), base.file_name()) {
            (Some(parent), Some(name)) => {
                missing.push(name);
                base = parent;
            }
            _ => return path.clone(),
        }
    }
}

/// What one synchronisation did. A record counts when it would count as a finished run folder
/// (`task::state`): its evaluation plan and settings are what the sweep file gives now.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct SyncCount {
    /// Finished runs copied from the sweep folder into the records.
    pub saved: usize,
    /// Finished records copied back into run folders that lacked them.
    pub restored: usize,
    /// Records left alone because the sweep file now gives their run other settings.
    pub stale: usize,
}

/// Brings the records and the sweep folder level: every finished run gets a record, and every
/// record of a run the sweep folder has not finished is restored into its run folder.
pub fn sync(plan: &Plan, records: &Path) -> io::Result<SyncCount> {
    let mut count = SyncCount::default();
    for run in &plan.runs {
        let record = PlannedRun {
            dir: record_dir(plan, run, records)?,
            ..run.clone()
        };
        match (task::state(plan, run), task::state(plan, &record)) {
            (RunState::Finished, RunState::Finished) => {}
            (RunState::Finished, _) => {
                save(plan, run, records)?;
                count.saved += 1;
            }
            (_, RunState::Finished) => {
                restore(plan, run, records)?;
                count.restored += 1;
            }
            (_, RunState::Changed) => count.stale += 1,
            _ => {}
        }
    }
    Ok(count)
}

/// Copies a finished run's files (not its checkpoint, not its progress file) into its record
/// folder, replacing an older record whole (`fsx::replace_dir`: the copy is made beside it and
/// renamed into place).
pub fn save(plan: &Plan, run: &PlannedRun, records: &Path) -> io::Result<()> {
    let dest = record_dir(plan, run, records)?;
    crate::fsx::replace_dir(&dest, |tmp| copy_record_files(&run.dir, tmp), |e| e)
}

/// Copies a record into its run folder. A checkpoint already there (an unfinished attempt, or
/// one with other settings) is removed first: it is not the record's model. The manifest goes
/// last, so an interrupted restore leaves a run that is not yet finished rather than one that
/// looks finished with files missing.
pub fn restore(plan: &Plan, run: &PlannedRun, records: &Path) -> io::Result<()> {
    let src = record_dir(plan, run, records)?;
    fs::create_dir_all(&run.dir)?;
    let checkpoint = crate::train::RunDir(run.dir.clone()).checkpoint();
    if checkpoint.exists() {
        fs::remove_dir_all(&checkpoint)?;
    }
    let manifest = task::manifest_path(Path::new(""));
    for name in record_files(&src)? {
        if Path::new(&name) != manifest {
            crate::fsx::write_bytes(&run.dir.join(&name), &fs::read(src.join(&name))?)
                .map_err(io::Error::other)?;
        }
    }
    let manifest_src = task::manifest_path(&src);
    crate::fsx::write_bytes(&task::manifest_path(&run.dir), &fs::read(&manifest_src)?)
        .map_err(io::Error::other)
}

/// The plain files at the top of a run folder that make up its record.
fn record_files(dir: &Path) -> io::Result<Vec<String>> {
    let progress = task::progress_path(Path::new(""));
    let mut names = Vec::new();
    for entry in fs::read_dir(dir)? {
        let entry = entry?;
        if !entry.file_type()?.is_file() {
            continue; // the checkpoint folder
        }
        let name = entry.file_name().to_string_lossy().into_owned();
        // Hidden files are the run's own bookkeeping (the progress file, the writer's lock),
        // not results.
        if Path::new(&name) != progress && !name.contains(".tmp-") && !name.starts_with('.') {
            names.push(name);
        }
    }
    names.sort();
    Ok(names)
}

fn copy_record_files(from: &Path, to: &Path) -> io::Result<()> {
    for name in record_files(from)? {
        fs::copy(from.join(&name), to.join(&name))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A records folder that is `--out`, inside it or around it is refused however it is
    /// spelled (`..`, `.`, a symbolic link), before either folder exists; folders beside it pass.
    #[test]
    fn records_overlapping_the_sweep_folder_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let out = d.join("sweeps/out");
        std::fs::create_dir_all(d.join("sweeps")).unwrap();
        std::os::unix::fs::symlink(d.join("sweeps"), d.join("link")).unwrap();
        for (records, how) in [
            (out.clone(), "is"),
            (d.join("sweeps/./x/../out"), "is"),
            (d.join("link/out"), "is"),
            (out.join("records"), "lies inside"),
            (d.join("link/out/a/b"), "lies inside"),
            (d.join("sweeps"), "holds"),
            (d.to_path_buf(), "holds"),
        ] {
            let e = check_apart(&out, &records).unwrap_err().0;
            assert!(
                e.contains(&format!("{} {how} the sweep folder", records.display())),
                "{e}"
            );
        }
        for records in [
            d.join("sweeps/out-records"),
            d.join("records"),
            d.join("sweeps/ou"),
        ] {
            check_apart(&out, &records).unwrap();
        }
    }
}
