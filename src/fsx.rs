//! Atomic writes. Every file and folder tempdata writes appears whole or not at all: it is
//! written under a temporary name in the same folder (so the final rename is atomic), named
//! `.NAME.tmp-PID-XXXXXX[.EXT]` (hidden, unique per process and call, the extension kept for
//! writers that pick a format from it), and renamed into place only once complete. A writer that
//! dies leaves its temporary, which the next writer of that name (or a resume) recognises by the
//! dead PID and removes; a folder replaced by two renames is brought back to one whole copy.

use std::fs;
use std::io;
use std::path::{Path, PathBuf};

/// A write that failed, with the file it was for.
#[derive(Debug, thiserror::Error)]
#[error("writing {}: {source}", path.display())]
pub struct WriteError {
    pub path: PathBuf,
    #[source]
    pub source: io::Error,
}

crate::error_kind!(WriteError);

impl WriteError {
    pub fn kind(&self) -> crate::ErrorKind {
        crate::ErrorKind::Io
    }
}

/// Permissions of what we create, before the umask: what `File::create` and `create_dir` give.
#[cfg(unix)]
fn file_mode() -> fs::Permissions {
    std::os::unix::fs::PermissionsExt::from_mode(0o666)
}
#[cfg(unix)]
fn dir_mode() -> fs::Permissions {
    std::os::unix::fs::PermissionsExt::from_mode(0o777)
}

fn parent_of(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned())
}

/// The temporary-name prefix of `path` for this process: `.NAME.tmp-PID-`.
fn temp_prefix(path: &Path) -> String {
    format!(".{}.tmp-{}-", file_name(path), std::process::id())
}

/// Writes `path` through `write`, which is handed a temporary path beside it (with `path`'s
/// extension) and must leave the complete file there. On success the temporary replaces `path`;
/// on failure it is removed and `path` is untouched. `io` turns this function's own I/O failures
/// into the caller's error.
pub fn write_file<E>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
    io: impl Fn(io::Error) -> E,
) -> Result<(), E> {
    let dir = parent_of(path);
    fs::create_dir_all(dir).map_err(&io)?;
    // An earlier write of this file killed midway left its temporary beside it.
    remove_stale_temps(dir, &format!(".{}.tmp-", file_name(path)));
    let suffix = path
        .extension()
        .map_or(String::new(), |e| format!(".{}", e.to_string_lossy()));
    let tmp = tempfile::Builder::new()
        .prefix(&temp_prefix(path))
        .suffix(&suffix)
        .permissions(file_mode())
        .tempfile_in(dir)
        .map_err(&io)?
        .into_temp_path();
    write(&tmp)?;
    tmp.persist(path).map_err(|e| io(e.error))
}

/// Opens `path` for reading only if it is a plain file: a symbolic link is not followed (it
/// fails as `InvalidData`, naming the path), and a pipe or a device is refused without blocking
/// on it. For files that come from someone else (records, run folders of a report).
pub fn open_plain(path: &Path) -> io::Result<fs::File> {
    use std::os::unix::fs::OpenOptionsExt as _;
    let refuse = |what: &str| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!("{} is {what}, not a plain file", path.display()),
        )
    };
    let file = fs::OpenOptions::new()
        .read(true)
        .custom_flags(nix::libc::O_NOFOLLOW | nix::libc::O_NONBLOCK)
        .open(path)
        .map_err(|e| match e.raw_os_error() {
            Some(nix::libc::ELOOP) => refuse("a symbolic link"),
            _ => e,
        })?;
    if !file.metadata()?.is_file() {
        return Err(refuse("a pipe, a device or a folder"));
    }
    Ok(file)
}

/// What a file type is, for a message: "a symbolic link", "a folder", "a plain file", or "a
/// pipe, a device or a socket".
pub fn kind_name(kind: fs::FileType) -> &'static str {
    if kind.is_symlink() {
        "a symbolic link"
    } else if kind.is_dir() {
        "a folder"
    } else if kind.is_file() {
        "a plain file"
    } else {
        "a pipe, a device or a socket"
    }
}

/// Reads all of `file`, opened from `path`, refusing it (`InvalidData`, naming the path and the
/// limit) once it holds more than `max` bytes: a file someone else gave us cannot fill memory,
/// even one that grows while it is read.
pub fn read_capped(file: fs::File, path: &Path, max: u64) -> io::Result<Vec<u8>> {
    use std::io::Read as _;
    let too_big = || {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!("{} holds more than the {max} bytes it may", path.display()),
        )
    };
    let len = file.metadata()?.len();
    if len > max {
        return Err(too_big());
    }
    let mut bytes = Vec::with_capacity(len as usize);
    file.take(max + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max {
        return Err(too_big());
    }
    Ok(bytes)
}

/// The most a run's small text file (config.toml, eval.json, manifest.json, probe.json) may
/// hold when it is read: ours are kilobytes.
pub const SMALL_FILE_MAX: u64 = 16 << 20;

/// Reads the plain file `path` ([`open_plain`]) as UTF-8 text of at most [`SMALL_FILE_MAX`]
/// bytes; anything else is `InvalidData`, naming the path.
pub fn read_small_text(path: &Path) -> io::Result<String> {
    let bytes = read_capped(open_plain(path)?, path, SMALL_FILE_MAX)?;
    String::from_utf8(bytes).map_err(|_| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!("{} is not UTF-8 text", path.display()),
        )
    })
}

/// Copies the plain file `from` ([`open_plain`]) to `to`, which it creates or truncates.
pub fn copy_plain(from: &Path, to: &Path) -> io::Result<u64> {
    let mut src = open_plain(from)?;
    let mut dst = fs::File::create(to)?;
    io::copy(&mut src, &mut dst)
}

/// Writes `bytes` to `path` atomically ([`write_file`]).
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let err = |source| WriteError {
        path: path.to_path_buf(),
        source,
    };
    write_file(path, |tmp| fs::write(tmp, bytes).map_err(err), err)
}

/// Where [`replace_dir`] moves the previous copy of `dir` for the instant between its two
/// renames: a hidden name of ours, so that a user's own `NAME.old` beside it is never touched.
pub fn aside(dir: &Path) -> PathBuf {
    parent_of(dir).join(format!(".{}.aside", file_name(dir)))
}

/// Replaces the folder `dir` by what `fill` writes into a fresh temporary folder beside it. The
/// previous folder stays complete on disk until the new one is in place (moved aside to
/// `.NAME.aside` for the instant between the two renames, which [`recover_dir`] undoes), so a
/// writer killed at any moment leaves one whole copy. Only `dir` itself and names of ours are
/// replaced or removed.
pub fn replace_dir<E>(
    dir: &Path,
    fill: impl FnOnce(&Path) -> Result<(), E>,
    io: impl Fn(io::Error) -> E,
) -> Result<(), E> {
    let parent = parent_of(dir);
    fs::create_dir_all(parent).map_err(&io)?;
    let old = aside(dir);
    let tmp = tempfile::Builder::new()
        .prefix(&temp_prefix(dir))
        .permissions(dir_mode())
        .tempdir_in(parent)
        .map_err(&io)?;
    fill(tmp.path())?;
    let tmp = tmp.keep();
    let _ = fs::remove_dir_all(&old);
    if dir.exists() {
        fs::rename(dir, &old).map_err(&io)?;
    }
    fs::rename(&tmp, dir).map_err(&io)?;
    let _ = fs::remove_dir_all(&old);
    Ok(())
}

/// The PID of a temporary name written by an atomic write, if `name` is one.
fn writer_pid(name: &str) -> Option<u32> {
    let (_, rest) = name.rsplit_once(".tmp-")?;
    let digits = rest
        .find(|c: char| !c.is_ascii_digit())
        .map_or(rest, |end| &rest[..end]);
    digits.parse().ok()
}

fn alive(pid: u32) -> bool {
    pid == std::process::id() || Path::new(&format!("/proc/{pid}")).exists()
}

/// Removes the temporary files and folders in `dir` whose writer is no longer running and
/// whose name starts with `prefix` (empty: any). Returns how many were removed.
pub fn remove_stale_temps(dir: &Path, prefix: &str) -> usize {
    let Ok(entries) = fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for e in entries.filter_map(|e| e.ok()) {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = writer_pid(&name) else {
            continue;
        };
        if !name.starts_with(prefix) || alive(pid) {
            continue;
        }
        let path = e.path();
        let gone = if path.is_dir() {
            fs::remove_dir_all(&path)
        } else {
            fs::remove_file(&path)
        };
        removed += gone.is_ok() as usize;
    }
    removed
}

/// Brings a folder written by [`replace_dir`] back to one whole copy: if the writer died
/// between moving the old copy aside and moving the new one in, the old copy returns; a
/// leftover old copy beside a complete folder is removed; dead writers' temporaries go.
pub fn recover_dir(dir: &Path) -> std::io::Result<()> {
    let parent = parent_of(dir);
    let name = file_name(dir);
    let old = aside(dir);
    if old.is_dir() {
        if dir.exists() {
            fs::remove_dir_all(&old)?;
        } else {
            fs::rename(&old, dir)?;
        }
    }
    // Writers before the hidden name used `NAME.old`: brought back if it is all there is, and
    // never removed (it may be the user's).
    let legacy = parent.join(format!("{name}.old"));
    if !dir.exists() && legacy.join("state.json").is_file() {
        fs::rename(&legacy, dir)?;
    }
    remove_stale_temps(parent, &format!(".{name}.tmp-"));
    Ok(())
}

/// The SHA-256 of a file's bytes, as lowercase hex, and its size.
pub fn sha256_file(path: &Path) -> io::Result<(String, u64)> {
    use sha2::{Digest as _, Sha256};
    use std::io::Read as _;
    let mut f = fs::File::open(path)?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut bytes = 0u64;
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
        bytes += n as u64;
    }
    Ok((sha256_hex(hasher.finalize().as_slice()), bytes))
}

/// The SHA-256 of some bytes, as lowercase hex.
pub fn sha256_bytes(bytes: &[u8]) -> String {
    use sha2::{Digest as _, Sha256};
    sha256_hex(Sha256::digest(bytes).as_slice())
}

fn sha256_hex(digest: &[u8]) -> String {
    digest.iter().map(|b| format!("{b:02x}")).collect()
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
        let aside = dir.path().join(".checkpoint.aside");
        fs::create_dir_all(&aside).unwrap();
        fs::write(aside.join("state.json"), b"{\"step\": 5}").unwrap();
        recover_dir(&ckpt).unwrap();
        assert_eq!(fs::read(ckpt.join("state.json")).unwrap(), b"{\"step\": 5}");
        // Both present: the new copy was in place, the old one is removed.
        fs::create_dir_all(&aside).unwrap();
        recover_dir(&ckpt).unwrap();
        assert!(ckpt.join("state.json").exists() && !aside.exists());
        // An older writer's `checkpoint.old` comes back when it is all there is.
        fs::rename(&ckpt, dir.path().join("checkpoint.old")).unwrap();
        recover_dir(&ckpt).unwrap();
        assert!(ckpt.join("state.json").exists());
    }

    /// Replacing a folder touches that folder and our own names only: a user's `NAME.old` and
    /// other files beside it stay.
    #[test]
    fn replacing_a_folder_leaves_its_neighbours_alone() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("assets");
        let mine = dir.path().join("assets.old");
        fs::create_dir_all(&mine).unwrap();
        fs::write(mine.join("notes.txt"), b"keep me").unwrap();
        for round in [b"1", b"2"] {
            replace_dir(&target, |tmp| fs::write(tmp.join("f"), round), |e| e).unwrap();
            assert_eq!(fs::read(target.join("f")).unwrap(), round);
        }
        assert_eq!(fs::read(mine.join("notes.txt")).unwrap(), b"keep me");
        let names: Vec<_> = fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        assert_eq!(names.len(), 2, "{names:?}");
    }

    #[test]
    fn a_failed_write_leaves_the_old_file_and_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("eval.json");
        write_bytes(&path, b"old").unwrap();
        let r: Result<(), String> = write_file(
            &path,
            |tmp| {
                assert!(
                    tmp.to_string_lossy().ends_with(".json"),
                    "the extension is kept: {}",
                    tmp.display()
                );
                fs::write(tmp, b"half").unwrap();
                Err("stopped".into())
            },
            |e| e.to_string(),
        );
        assert_eq!(r.unwrap_err(), "stopped");
        assert_eq!(fs::read(&path).unwrap(), b"old");
        assert_eq!(
            fs::read_dir(dir.path()).unwrap().count(),
            1,
            "only eval.json is left"
        );
        write_bytes(&path, b"new").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"new");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt as _;
            assert_ne!(
                fs::metadata(&path).unwrap().permissions().mode() & 0o044,
                0,
                "readable by others, as File::create makes it (umask 022)"
            );
        }
    }

    #[test]
    fn a_replaced_folder_is_whole_and_a_failed_fill_keeps_the_old_one() {
        let dir = tempfile::tempdir().unwrap();
        let ckpt = dir.path().join("checkpoint");
        replace_dir(&ckpt, |t| fs::write(t.join("a"), b"1"), |e| e).unwrap();
        let r: Result<(), io::Error> = replace_dir(
            &ckpt,
            |t| fs::write(t.join("b"), b"2").and(Err(io::Error::other("full"))),
            |e| e,
        );
        assert!(r.is_err());
        assert!(ckpt.join("a").exists() && !ckpt.join("b").exists());
        assert_eq!(
            fs::read_dir(dir.path()).unwrap().count(),
            1,
            "the failed temporary is gone"
        );
        replace_dir(&ckpt, |t| fs::write(t.join("b"), b"2"), |e| e).unwrap();
        assert!(!ckpt.join("a").exists() && ckpt.join("b").exists());
    }

    #[test]
    fn temporary_names_carry_the_writers_pid() {
        assert_eq!(writer_pid(".eval.json.tmp-1234-AbC9x.json"), Some(1234));
        assert_eq!(writer_pid(".checkpoint.tmp-99"), Some(99));
        assert_eq!(writer_pid("eval.json"), None);
    }
}
