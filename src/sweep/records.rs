//! A sweep's records: each finished run's small files (configuration, manifest, metrics,
//! evaluation, log) without its checkpoint, mirrored into a folder meant to be kept in version
//! control (`tempdata sweep --records DIR`). A sweep started again where its run folders are
//! gone (a new machine, a cleaned disk) restores its finished runs from there instead of
//! training them again, and `tempdata report` reads the records as it reads run folders.
//!
//! A run longer than a machine's session can be *parked* (`tempdata sweep --park`): its last
//! checkpoint goes into its record beside its small files, and the next sweep on a fresh machine
//! restores it and resumes the run where the checkpoint left it. Batches and noise depend only on
//! the seed and the step, so the resumed run ends with the bytes an uninterrupted one would have.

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
    let dir = dir.ok_or_else(|| {
        io::Error::new(
            io::ErrorKind::InvalidInput,
            format!(
                "run folder {} has no place under the records in {}",
                run.dir.display(),
                records.display()
            ),
        )
    })?;
    plain_folders_down(records, &dir)?;
    Ok(dir)
}

/// Refuses `dir` when a part of it below `root` that exists is a symbolic link or not a folder:
/// records may come from someone else's repository, and a link among them would have a record
/// read from, written to or deleted in a folder outside them (a live run folder, say).
fn plain_folders_down(root: &Path, dir: &Path) -> io::Result<()> {
    let (root, dir) = (lexical(root), lexical(dir));
    let Ok(rel) = dir.strip_prefix(&root) else {
        return Ok(());
    };
    let mut at = root.clone();
    for part in rel.components() {
        at.push(part);
        match fs::symlink_metadata(&at) {
            Ok(m) if m.is_dir() => {}
            Ok(m) => {
                return Err(not_plain(
                    &at,
                    m.file_type(),
                    " where the records need a folder",
                ))
            }
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// The refusal of a record's entry that is not a plain file or folder where one is needed.
fn not_plain(path: &Path, kind: fs::FileType, need: &str) -> io::Error {
    io::Error::new(
        io::ErrorKind::InvalidData,
        format!(
            "{} is {}{need}: records are plain files and folders",
            path.display(),
            crate::fsx::kind_name(kind)
        ),
    )
}

/// The largest file of a record that is read (a long run's metrics are a few MB).
const RECORD_FILE_MAX: u64 = 256 << 20;

/// Refuses a record that holds what a record of ours never does: at its top, a symbolic link,
/// a pipe or a device, a name that is not UTF-8, or a file over [`RECORD_FILE_MAX`]. Run before
/// anything reads the record by name (its manifest, its config.toml): a `manifest.json` linked to
/// `/dev/zero` would otherwise be read without end.
fn vet_record(dir: &Path) -> io::Result<()> {
    let entries = match fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(e),
    };
    let bad = |why: String| Err(io::Error::new(io::ErrorKind::InvalidData, why));
    for entry in entries {
        let entry = entry?;
        let path = entry.path();
        if entry.file_name().to_str().is_none() {
            return bad(format!(
                "{}: a file name in the record that is not UTF-8",
                path.display()
            ));
        }
        let kind = entry.file_type()?;
        if kind.is_file() {
            let len = entry.metadata()?.len();
            if len > RECORD_FILE_MAX {
                return bad(format!(
                    "{} is {len} bytes, more than a record's file may hold ({RECORD_FILE_MAX})",
                    path.display()
                ));
            }
        } else if !kind.is_dir() {
            return Err(not_plain(&path, kind, ""));
        }
    }
    Ok(())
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
    /// Parked records (an unfinished run's checkpoint) copied into run folders that were less
    /// far along, to be resumed.
    pub unparked: usize,
    /// Records left alone because the sweep file now gives their run other settings.
    pub stale: usize,
}

/// Brings the records and the sweep folder level: every finished run gets a record, every
/// record of a run the sweep folder has not finished is restored into its run folder, and a
/// parked run is restored where its run folder is less far along than its checkpoint.
pub fn sync(plan: &Plan, records: &Path) -> io::Result<SyncCount> {
    let mut count = SyncCount::default();
    for run in &plan.runs {
        let record = PlannedRun {
            dir: record_dir(plan, run, records)?,
            ..run.clone()
        };
        vet_record(&record.dir)?;
        match (task::state(plan, run), task::state(plan, &record)) {
            (RunState::Finished, RunState::Finished) => {}
            (RunState::Finished, _) => {
                save(plan, run, records)?;
                count.saved += 1;
            }
            // Not restored while another process writes the run folder.
            (_, RunState::Finished) => {
                count.restored += usize::from(restore(plan, run, records)?);
            }
            (_, RunState::Changed) => count.stale += 1,
            (RunState::New | RunState::Started, RunState::Started) => {
                let Some(parked) = parked_step(&record.dir) else {
                    continue;
                };
                if checkpoint_step(&run.dir).is_some_and(|here| here >= parked) {
                    continue;
                }
                if !task::changed_settings(&record).is_empty() {
                    count.stale += 1;
                } else if restore_parked(run, &record.dir, parked)? {
                    count.unparked += 1;
                }
            }
            _ => {}
        }
    }
    Ok(count)
}

/// The state of the checkpoint folder `dir`, if it is a plain folder holding a plain, readable
/// `state.json` (a record may come from someone else: links are not followed).
fn state_in(dir: &Path) -> Option<crate::train::CheckpointState> {
    let state = dir.join("state.json");
    if !is_plain_dir(dir) || !is_plain_file(&state) {
        return None;
    }
    serde_json::from_slice(&read_plain(&state).ok()?).ok()
}

/// The completed-update count of the checkpoint in a run folder, if it has a readable one.
fn checkpoint_step(dir: &Path) -> Option<u64> {
    state_in(&crate::train::RunDir(dir.to_path_buf()).checkpoint()).map(|s| s.step)
}

/// The step of a record's parked checkpoint: only one that names the configuration and the
/// dataset it belongs to, so that the resume can check both.
fn parked_step(record: &Path) -> Option<u64> {
    state_in(&record.join("checkpoint"))
        .filter(|s| s.config_sha256.is_some() && s.dataset_sha256.is_some())
        .map(|s| s.step)
}

fn is_plain_dir(path: &Path) -> bool {
    fs::symlink_metadata(path).is_ok_and(|m| m.is_dir())
}

fn is_plain_file(path: &Path) -> bool {
    fs::symlink_metadata(path).is_ok_and(|m| m.is_file())
}

/// A record's file, refused unless it is a plain file (not a link, a device or a pipe) of at
/// most [`RECORD_FILE_MAX`] bytes. Opened without following a link, so that one put in place
/// after the check is refused too.
fn read_plain(path: &Path) -> io::Result<Vec<u8>> {
    crate::fsx::read_capped(crate::fsx::open_plain(path)?, path, RECORD_FILE_MAX)
}

/// What `park` did with one run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Parked {
    /// Its checkpoint at `step` of `total` updates, `bytes` in all, is in its record now.
    Parked { step: u64, total: u64, bytes: u64 },
    /// Left as it was, and why.
    Skipped(String),
}

/// Parks the started, unfinished runs of the plan that `select` takes: each one's last
/// checkpoint and small files go into its record folder, replacing an older parked copy, so
/// that a sweep on another machine resumes it ([`sync`]). Run folders are only read, never
/// locked or mended (the one file made in them is the record's own lock, [`lock_record`]), so a
/// run being written goes on undisturbed: its checkpoint is copied
/// between two of its writes (the copy is checked against the checkpoint's step before and
/// after, and taken again if one landed in between), and a checkpoint its killed writer left
/// aside between two renames is copied from there. Never replaces the record of a finished run,
/// skips runs the sweep file now gives other settings and runs in their final evaluation, and
/// leaves checkpoints over `max_bytes` where they are (a model-rollout buffer can be hundreds of
/// MB, too much for version control).
pub fn park(
    plan: &Plan,
    records: &Path,
    max_bytes: u64,
    select: &dyn Fn(&PlannedRun) -> bool,
) -> io::Result<Vec<(String, Parked)>> {
    let mut out = Vec::new();
    for run in plan.runs.iter().filter(|r| select(r)) {
        if task::state(plan, run) != RunState::Started {
            continue;
        }
        let parked = park_one(plan, run, records, max_bytes)?;
        // A run that finished while it was being parked gets its finished record instead.
        if task::state(plan, run) == RunState::Finished {
            save(plan, run, records)?;
            out.push((
                run.name(),
                Parked::Skipped("it finished meanwhile: its record is the finished run".into()),
            ));
            continue;
        }
        out.push((run.name(), parked));
    }
    Ok(out)
}

fn park_one(plan: &Plan, run: &PlannedRun, records: &Path, max_bytes: u64) -> io::Result<Parked> {
    let skip = |why: String| Ok(Parked::Skipped(why));
    // Checked and written under the record's lock: a save that finishes first is seen below.
    let _record = lock_record(run)?;
    let changed = task::changed_settings(run);
    if !changed.is_empty() {
        return skip(format!(
            "the sweep file now gives it other settings ({}), so it cannot resume",
            changed.join(", ")
        ));
    }
    if task::steps_done(run) >= run.updates {
        return skip("it is in its final evaluation: its finished record follows shortly".into());
    }
    let dest = record_dir(plan, run, records)?;
    vet_record(&dest)?;
    let record = PlannedRun {
        dir: dest.clone(),
        ..run.clone()
    };
    let finished = crate::sweep::manifest::read(&task::manifest_path(&dest))
        .is_some_and(|m| m.finished)
        || matches!(
            task::state(plan, &record),
            RunState::Finished | RunState::Changed
        );
    if finished {
        return skip(format!(
            "its record in {} is a finished run, which a parked one never replaces",
            dest.display()
        ));
    }
    // An older parked copy with other settings is replaced whatever its step.
    let record_current = task::changed_settings(&record).is_empty();
    let checkpoint = crate::train::RunDir(run.dir.clone()).checkpoint();
    let aside = crate::fsx::aside(&checkpoint);
    let pause = || std::thread::sleep(std::time::Duration::from_millis(200));
    const ATTEMPTS: usize = 5;
    for attempt in 1..=ATTEMPTS {
        // Between a writer's two renames its checkpoint is aside; a writer killed there left it.
        let Some((source, step)) = [&checkpoint, &aside]
            .into_iter()
            .find_map(|d| state_in(d).map(|s| (d.clone(), s.step)))
        else {
            if attempt < ATTEMPTS {
                pause();
                continue;
            }
            return skip("it has no checkpoint yet".into());
        };
        if record_current && parked_step(&dest).is_some_and(|s| s >= step) {
            return skip(format!("its record holds its checkpoint at {step} already"));
        }
        let bytes = match tree_bytes(&source, 0) {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                pause();
                continue;
            }
            Err(e) => return Err(e),
        };
        if bytes > max_bytes {
            return skip(format!(
                "its checkpoint is {:.1} MB, over the limit of {:.1} MB (--park-max-mb)",
                bytes as f64 / 1e6,
                max_bytes as f64 / 1e6
            ));
        }
        let copied = crate::fsx::replace_dir(
            &dest,
            |tmp| {
                copy_record_files(&run.dir, tmp)?;
                // A metrics line being appended during the copy is cut off.
                for name in ["metrics.jsonl", "metrics.csv"] {
                    drop_partial_last_line(&tmp.join(name))?;
                }
                copy_tree(&source, &tmp.join("checkpoint"), 0)?;
                let now = state_in(&source).map(|s| s.step);
                let copy = state_in(&tmp.join("checkpoint")).map(|s| s.step);
                if now == Some(step) && copy == Some(step) {
                    Ok(())
                } else {
                    Err(io::Error::new(
                        io::ErrorKind::Interrupted,
                        "a checkpoint landed during the copy",
                    ))
                }
            },
            |e| e,
        );
        match copied {
            Ok(()) => {
                return Ok(Parked::Parked {
                    step,
                    total: run.updates,
                    bytes,
                })
            }
            // The writer replaced its checkpoint mid-copy: files vanished or changed under us.
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::Interrupted | io::ErrorKind::NotFound
                ) =>
            {
                pause()
            }
            Err(e) => return Err(e),
        }
    }
    skip("its checkpoint kept changing while it was copied; try again".into())
}

/// Cuts a file back to its last complete line (a missing file is left missing).
fn drop_partial_last_line(path: &Path) -> io::Result<()> {
    let Ok(bytes) = fs::read(path) else {
        return Ok(());
    };
    let keep = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    if keep < bytes.len() {
        fs::write(path, &bytes[..keep])?;
    }
    Ok(())
}

/// Copies a parked record into its run folder, to be resumed, once the folder is locked and
/// mended and still less far along than `parked`: the small files first (`config.toml` with its
/// dataset line naming this sweep folder's dataset: the checkpoint's identity leaves that line
/// out), then the checkpoint, the manifest last. Interrupted before the checkpoint, the folder is
/// still less far along and the next sync restores it again; after, its checkpoint and metrics
/// agree. Returns false, leaving the folder alone, when another process is writing it, it has
/// caught up, or the parked checkpoint is not this run's ([`check_parked`], said on stderr).
fn restore_parked(run: &PlannedRun, src: &Path, parked: u64) -> io::Result<bool> {
    // Everything is read and checked before the first write: a record that fails a check
    // leaves the run folder as it was.
    let files = read_record(src)?;
    if let Err(why) = check_parked(run, src, &files) {
        eprintln!(
            "warning: the parked run in {} is not brought back: {why}",
            src.display()
        );
        return Ok(false);
    }
    fs::create_dir_all(&run.dir)?;
    let _lock = match crate::lock::FolderLock::acquire(&run.dir) {
        Ok(lock) => lock,
        Err(crate::lock::LockError::Busy { .. }) => return Ok(false),
        Err(e) => return Err(io::Error::other(e)),
    };
    let here = crate::train::RunDir(run.dir.clone());
    here.recover().map_err(io::Error::other)?;
    if checkpoint_step(&run.dir).is_some_and(|step| step >= parked) {
        return Ok(false);
    }
    let manifest = task::manifest_path(Path::new(""));
    for (name, bytes) in files.iter().filter(|(n, _)| Path::new(n) != manifest) {
        let bytes = if name == "config.toml" {
            with_dataset_line(bytes, &run.cfg.dataset)?
        } else {
            bytes.clone()
        };
        crate::fsx::write_bytes(&run.dir.join(name), &bytes).map_err(io::Error::other)?;
    }
    crate::fsx::replace_dir(
        &here.checkpoint(),
        |tmp| copy_tree(&src.join("checkpoint"), tmp, 0),
        |e| e,
    )?;
    if let Some((_, bytes)) = files.iter().find(|(n, _)| Path::new(n) == manifest) {
        crate::fsx::write_bytes(&task::manifest_path(&run.dir), bytes).map_err(io::Error::other)?;
    }
    Ok(true)
}

/// The most a parked checkpoint may hold to be brought back (parking leaves anything over
/// `--park-max-mb` behind, 32 MB by default): a record cannot fill the disk under `--out`.
const UNPARK_MAX: u64 = 4 << 30;

/// What the resume would check, checked before the parked record replaces anything: the
/// checkpoint is of this run's agent, within its total, written for the record's config.toml
/// (once its dataset line names this sweep's dataset, the only dataset line it has) and for this
/// sweep's dataset file where that exists already, and of a size that can be copied.
fn check_parked(run: &PlannedRun, src: &Path, files: &[(String, Vec<u8>)]) -> Result<(), String> {
    let state = state_in(&src.join("checkpoint")).ok_or("its checkpoint has no readable state")?;
    if state.config_sha256.is_none() || state.dataset_sha256.is_none() {
        return Err(
            "its checkpoint does not record the config.toml and dataset it was written for".into(),
        );
    }
    let config = files
        .iter()
        .find(|(n, _)| n == "config.toml")
        .ok_or("it has no config.toml")?;
    let config = with_dataset_line(&config.1, &run.cfg.dataset).map_err(|e| e.to_string())?;
    let text = String::from_utf8(config).map_err(|_| "its config.toml is not UTF-8")?;
    let table: toml::Table = text.parse().map_err(|e| {
        format!("its config.toml does not parse once its dataset line is this sweep's: {e}")
    })?;
    let named = table.get("dataset").and_then(|v| v.as_str());
    if named != Some(&*run.cfg.dataset.to_string_lossy()) {
        return Err(
            "its config.toml names its dataset in a way that is not `dataset = \"...\"`".into(),
        );
    }
    // On a fresh machine the records are synchronised before the datasets are collected; the
    // resume checks the dataset then, and no run folder here has trained on one yet.
    let path = run.cfg.dataset.as_path();
    let dataset = if path.exists() {
        let (sha, _) = crate::fsx::sha256_file(path)
            .map_err(|e| format!("reading the dataset {}: {e}", path.display()))?;
        Some((path, sha))
    } else {
        None
    };
    let identity = crate::train::RunIdentity {
        agent: run.cfg.agent.name(),
        total: run.updates,
        config_sha256: crate::train::config_text_digest(&text),
        dataset,
    };
    if let Some(why) = state.mismatch(&identity) {
        return Err(why);
    }
    let bytes = tree_bytes(&src.join("checkpoint"), 0).map_err(|e| e.to_string())?;
    if bytes > UNPARK_MAX {
        return Err(format!(
            "its checkpoint is {bytes} bytes, more than {UNPARK_MAX}"
        ));
    }
    Ok(())
}

/// The record files of `dir` ([`record_files`]) with their bytes, each read by [`read_plain`].
fn read_record(dir: &Path) -> io::Result<Vec<(String, Vec<u8>)>> {
    record_files(dir)?
        .into_iter()
        .map(|name| {
            let bytes = read_plain(&dir.join(&name))?;
            Ok((name, bytes))
        })
        .collect()
}

/// `config.toml`'s bytes with its `dataset = ...` line naming `dataset` (a TOML string).
fn with_dataset_line(config: &[u8], dataset: &Path) -> io::Result<Vec<u8>> {
    let text = std::str::from_utf8(config)
        .map_err(|_| io::Error::new(io::ErrorKind::InvalidData, "config.toml is not UTF-8"))?;
    let line = format!(
        "dataset = {}",
        toml::Value::String(dataset.display().to_string())
    );
    let mut out = String::with_capacity(text.len());
    for l in text.lines() {
        out.push_str(if l.trim_start().starts_with("dataset =") {
            &line
        } else {
            l
        });
        out.push('\n');
    }
    Ok(out.into_bytes())
}

/// Deepest folder level copied or counted inside a checkpoint (TempDATA's goal policy keeps
/// its own sub-folder).
const MAX_DEPTH: usize = 2;

/// Copies the plain files and folders of `from` into `to`, `MAX_DEPTH` levels deep; symbolic
/// links and anything else are left behind (a record may come from someone else and must not
/// point the copy outside its folder).
fn copy_tree(from: &Path, to: &Path, depth: usize) -> io::Result<()> {
    if !is_plain_dir(from) {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!("{} is not a plain folder", from.display()),
        ));
    }
    fs::create_dir_all(to)?;
    for entry in fs::read_dir(from)? {
        let entry = entry?;
        let kind = entry.file_type()?;
        let name = entry.file_name();
        if name.to_string_lossy().contains(".tmp-") {
            continue;
        }
        if kind.is_file() {
            crate::fsx::copy_plain(&entry.path(), &to.join(&name))?;
        } else if kind.is_dir() && depth < MAX_DEPTH {
            copy_tree(&entry.path(), &to.join(&name), depth + 1)?;
        }
    }
    Ok(())
}

/// Bytes of the plain files [`copy_tree`] would copy.
fn tree_bytes(dir: &Path, depth: usize) -> io::Result<u64> {
    let mut total = 0;
    for entry in fs::read_dir(dir)? {
        let entry = entry?;
        let kind = entry.file_type()?;
        if entry.file_name().to_string_lossy().contains(".tmp-") {
            continue;
        }
        if kind.is_file() {
            total += entry.metadata()?.len();
        } else if kind.is_dir() && depth < MAX_DEPTH {
            total += tree_bytes(&entry.path(), depth + 1)?;
        }
    }
    Ok(total)
}

/// Copies a finished run's files (not its checkpoint, not its progress file) into its record
/// folder, replacing an older record whole (`fsx::replace_dir`: the copy is made beside it and
/// renamed into place).
pub fn save(plan: &Plan, run: &PlannedRun, records: &Path) -> io::Result<()> {
    let dest = record_dir(plan, run, records)?;
    let _record = lock_record(run)?;
    crate::fsx::replace_dir(&dest, |tmp| copy_record_files(&run.dir, tmp), |e| e)
}

/// The lock that a run's record is written under, by [`save`] and by [`park`] (another process):
/// two `replace_dir`s of one folder at once would share its aside name. The lock file lies in
/// the run folder, not among the records, which are kept in version control; hidden, it is not
/// copied into them.
fn lock_record(run: &PlannedRun) -> io::Result<crate::lock::WriteLock> {
    fs::create_dir_all(&run.dir)?;
    crate::lock::WriteLock::wait(&run.dir.join(RECORD_LOCK)).map_err(|e| match e {
        crate::lock::LockError::Io { source, .. } => source,
        other => io::Error::other(other.to_string()),
    })
}

/// See [`lock_record`].
const RECORD_LOCK: &str = ".record.lock";

/// Copies a record into its run folder, once every file of it is read and the folder is locked
/// (false, leaving it alone, while another process writes it). A checkpoint already there (an
/// unfinished attempt, or one with other settings) is removed first: it is not the record's
/// model. The manifest goes last, so an interrupted restore leaves a run that is not yet
/// finished rather than one that looks finished with files missing.
pub fn restore(plan: &Plan, run: &PlannedRun, records: &Path) -> io::Result<bool> {
    let src = record_dir(plan, run, records)?;
    let files = read_record(&src)?;
    let manifest = task::manifest_path(Path::new(""));
    let Some((_, manifest_bytes)) = files.iter().find(|(n, _)| Path::new(n) == manifest) else {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!("{}: the record has no manifest", src.display()),
        ));
    };
    fs::create_dir_all(&run.dir)?;
    let _lock = match crate::lock::FolderLock::acquire(&run.dir) {
        Ok(lock) => lock,
        Err(crate::lock::LockError::Busy { .. }) => return Ok(false),
        Err(e) => return Err(io::Error::other(e)),
    };
    let checkpoint = crate::train::RunDir(run.dir.clone()).checkpoint();
    if checkpoint.exists() {
        fs::remove_dir_all(&checkpoint)?;
    }
    for (name, bytes) in files.iter().filter(|(n, _)| Path::new(n) != manifest) {
        crate::fsx::write_bytes(&run.dir.join(name), bytes).map_err(io::Error::other)?;
    }
    crate::fsx::write_bytes(&task::manifest_path(&run.dir), manifest_bytes)
        .map_err(io::Error::other)?;
    Ok(true)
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
        crate::fsx::copy_plain(&from.join(&name), &to.join(&name))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A parked record may come from someone else: its symbolic links (to a file or a folder
    /// outside it) and writers' temporaries are not copied, and nothing deeper than a
    /// checkpoint's own sub-folder is; plain files and folders are.
    #[test]
    fn a_parked_checkpoint_is_copied_without_its_links() {
        let dir = tempfile::tempdir().unwrap();
        let (src, dst, outside) = (
            dir.path().join("ckpt"),
            dir.path().join("copy"),
            dir.path().join("secret"),
        );
        std::fs::create_dir_all(src.join("goal_policy/deeper/deepest")).unwrap();
        std::fs::create_dir_all(&outside).unwrap();
        std::fs::write(outside.join("key"), b"private").unwrap();
        std::fs::write(src.join("params.safetensors"), b"weights").unwrap();
        std::fs::write(src.join("goal_policy/params.safetensors"), b"goal").unwrap();
        std::fs::write(src.join("goal_policy/deeper/deepest/x"), b"too deep").unwrap();
        std::fs::write(src.join(".params.tmp-12"), b"half").unwrap();
        std::os::unix::fs::symlink(outside.join("key"), src.join("state.json")).unwrap();
        std::os::unix::fs::symlink(&outside, src.join("linked")).unwrap();
        copy_tree(&src, &dst, 0).unwrap();
        assert_eq!(
            std::fs::read(dst.join("params.safetensors")).unwrap(),
            b"weights"
        );
        assert_eq!(
            std::fs::read(dst.join("goal_policy/params.safetensors")).unwrap(),
            b"goal"
        );
        for gone in [
            "state.json",
            "linked",
            ".params.tmp-12",
            "goal_policy/deeper/deepest",
        ] {
            assert!(!dst.join(gone).exists(), "{gone} was copied");
        }
        assert_eq!(
            tree_bytes(&src, 0).unwrap(),
            (b"weights".len() + b"goal".len()) as u64
        );
    }

    /// Unparking names the new sweep folder's dataset and changes no other byte of
    /// `config.toml` (the checkpoint's identity is the file without that line).
    #[test]
    fn unparking_rewrites_only_the_dataset_line() {
        let cfg = "agent = \"hiql\"\nenv = \"pointmaze-medium\"\ndataset = \"/old/datasets/a.hdf5\"\nseed = 3\n\n[hiql]\nexpectile = 0.7\n";
        let out = with_dataset_line(cfg.as_bytes(), Path::new("/new/it's \"here\".hdf5")).unwrap();
        let out = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = out.lines().collect();
        assert!(lines[2].starts_with("dataset = "), "{out}");
        let drop = |t: &str| -> Vec<String> {
            t.lines()
                .filter(|l| !l.starts_with("dataset ="))
                .map(String::from)
                .collect()
        };
        assert_eq!(drop(cfg), drop(&out));
        assert!(out.ends_with("expectile = 0.7\n"));
        let parsed: toml::Value = toml::from_str(&out).unwrap();
        assert_eq!(parsed["dataset"].as_str(), Some("/new/it's \"here\".hdf5"));
    }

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
