//! What an atomic write leaves behind when its process dies: a temporary file or folder named
//! after the writer's PID (`.NAME.tmp-PID`, `NAME.tmp-PID`), and, for a folder replaced by two
//! renames, the previous copy as `NAME.old`. The next writer (or a resume) cleans up after dead
//! writers and recovers a folder that was between its two renames.

use std::fs;
use std::path::Path;

/// The PID of a temporary name written by an atomic write, if `name` is one.
fn writer_pid(name: &str) -> Option<u32> {
    let (_, pid) = name.rsplit_once(".tmp-")?;
    pid.parse().ok()
}

fn alive(pid: u32) -> bool {
    pid == std::process::id() || Path::new(&format!("/proc/{pid}")).exists()
}

/// Removes the temporary files and folders in `dir` whose writer is no longer running and
/// whose name starts with `prefix` (empty: any). Returns how many were removed.
pub fn remove_stale_temps(dir: &Path, prefix: &str) -> usize {
    let Ok(entries) = fs::read_dir(dir) else { return 0 };
    let mut removed = 0;
    for e in entries.filter_map(|e| e.ok()) {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = writer_pid(&name) else { continue };
        if !name.starts_with(prefix) || alive(pid) {
            continue;
        }
        let path = e.path();
        let gone = if path.is_dir() { fs::remove_dir_all(&path) } else { fs::remove_file(&path) };
        removed += gone.is_ok() as usize;
    }
    removed
}

/// Brings a folder written by `write_dir_atomic` back to one whole copy: if the writer died
/// between moving the old copy aside and moving the new one in, the old copy returns; a
/// leftover old copy beside a complete folder is removed; dead writers' temporaries go.
pub fn recover_dir(dir: &Path) -> std::io::Result<()> {
    let parent = dir.parent().unwrap_or(Path::new("."));
    let name = dir.file_name().map_or("dir".into(), |n| n.to_string_lossy().into_owned());
    let old = parent.join(format!("{name}.old"));
    if old.is_dir() {
        if dir.exists() {
            fs::remove_dir_all(&old)?;
        } else {
            fs::rename(&old, dir)?;
        }
    }
    remove_stale_temps(parent, &format!(".{name}.tmp-"));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dead_writers_temporaries_go_and_live_ones_stay() {
        let dir = tempfile::tempdir().unwrap();
        let dead = dir.path().join(".checkpoint.tmp-999999999");
        let mine = dir.path().join(format!("eval.tmp-{}", std::process::id()));
        fs::create_dir_all(&dead).unwrap();
        fs::write(dead.join("x"), b"1").unwrap();
        fs::write(&mine, b"1").unwrap();
        fs::write(dir.path().join("eval.json"), b"{}").unwrap();
        assert_eq!(remove_stale_temps(dir.path(), ""), 1);
        assert!(!dead.exists() && mine.exists() && dir.path().join("eval.json").exists());
    }

    #[test]
    fn a_folder_between_its_two_renames_is_recovered() {
        let dir = tempfile::tempdir().unwrap();
        let ckpt = dir.path().join("checkpoint");
        fs::create_dir_all(dir.path().join("checkpoint.old")).unwrap();
        fs::write(dir.path().join("checkpoint.old/state.json"), b"{\"step\": 5}").unwrap();
        recover_dir(&ckpt).unwrap();
        assert_eq!(fs::read(ckpt.join("state.json")).unwrap(), b"{\"step\": 5}");
        // Both present: the new copy was in place, the old one is removed.
        fs::create_dir_all(dir.path().join("checkpoint.old")).unwrap();
        recover_dir(&ckpt).unwrap();
        assert!(ckpt.join("state.json").exists() && !dir.path().join("checkpoint.old").exists());
    }
}
