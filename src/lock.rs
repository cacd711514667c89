//! Advisory locks on the folders a process writes (run folders, sweep folders): a second
//! tempdata process that would write the same folder stops at once with a message, instead of
//! racing the first one's renames. The lock is `flock(2)` on a `.lock` file inside the folder,
//! held for the life of the [`FolderLock`] and released by the kernel if the process dies, so a
//! killed run never leaves a stale lock behind.

use std::fs;
use std::path::{Path, PathBuf};

use nix::errno::Errno;
use nix::fcntl::{Flock, FlockArg};

/// The lock file's name inside a locked folder.
pub const LOCK_FILE: &str = ".lock";

/// Why a folder could not be locked.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    #[error("{} is in use by another tempdata process (it holds {}); wait for it to finish, or stop it first", folder.display(), folder.join(LOCK_FILE).display())]
    Busy { folder: PathBuf },
    #[error("locking {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

crate::error_kind!(LockError);

impl LockError {
    pub fn kind(&self) -> crate::ErrorKind {
        crate::ErrorKind::Io
    }
}

/// An exclusive lock on a folder, released when dropped.
#[derive(Debug)]
pub struct FolderLock {
    _lock: Option<Flock<fs::File>>,
    /// The lock file, where the file system could not lock it.
    _file: Option<fs::File>,
}

impl FolderLock {
    /// Locks `folder` (creating it if needed), or fails at once with [`LockError::Busy`] if
    /// another process holds it.
    pub fn acquire(folder: &Path) -> Result<FolderLock, LockError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| LockError::Io { path, source }
        };
        fs::create_dir_all(folder).map_err(io(folder))?;
        let path = folder.join(LOCK_FILE);
        let file = fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(io(&path))?;
        match Flock::lock(file, FlockArg::LockExclusiveNonblock) {
            Ok(lock) => Ok(FolderLock {
                _lock: Some(lock),
                _file: None,
            }),
            Err((_, Errno::EWOULDBLOCK)) => Err(LockError::Busy {
                folder: folder.to_path_buf(),
            }),
            // File systems mounted without lock support (some cluster mounts): warn, and go on
            // unguarded rather than refuse every run.
            Err((file, e @ (Errno::ENOSYS | Errno::EOPNOTSUPP | Errno::ENOLCK))) => {
                eprintln!(
                    "warning: {} cannot be locked on this file system ({e}); nothing stops a second tempdata process from writing it",
                    folder.display()
                );
                Ok(FolderLock {
                    _lock: None,
                    _file: Some(file),
                })
            }
            Err((_, e)) => Err(LockError::Io {
                path,
                source: e.into(),
            }),
        }
    }
}

/// An exclusive lock on one file, waited for rather than refused: for short writes that two
/// processes of one sweep may make at once (a run's record, saved by the sweep when the run ends
/// and by `sweep --park` while it trains), which must follow each other, not interleave.
#[derive(Debug)]
pub struct WriteLock {
    _lock: Option<Flock<fs::File>>,
}

impl WriteLock {
    /// Waits for the lock on `path` (created if needed, in a folder that exists).
    pub fn wait(path: &Path) -> Result<WriteLock, LockError> {
        let io = |source| LockError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(path)
            .map_err(io)?;
        match Flock::lock(file, FlockArg::LockExclusive) {
            Ok(lock) => Ok(WriteLock { _lock: Some(lock) }),
            // As for folders: where the file system cannot lock, go on unguarded.
            Err((_, Errno::ENOSYS | Errno::EOPNOTSUPP | Errno::ENOLCK)) => {
                Ok(WriteLock { _lock: None })
            }
            Err((_, e)) => Err(io(e.into())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// flock locks belong to an open file, so a second open in the same process conflicts as a
    /// second process would; dropping the first lets the next one in.
    #[test]
    fn a_second_lock_on_a_folder_is_refused_until_the_first_is_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("run");
        let first = FolderLock::acquire(&run).unwrap();
        let err = FolderLock::acquire(&run).unwrap_err();
        assert!(matches!(err, LockError::Busy { .. }), "{err}");
        assert!(err
            .to_string()
            .contains("in use by another tempdata process"));
        drop(first);
        FolderLock::acquire(&run).unwrap();
    }

    /// The second writer waits for the first one's lock to go, then gets it.
    #[test]
    fn a_write_lock_is_waited_for() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(".record.lock");
        let first = WriteLock::wait(&path).unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        let p = path.clone();
        let waiter = std::thread::spawn(move || {
            let _second = WriteLock::wait(&p).unwrap();
            tx.send(()).unwrap();
        });
        let early = rx.recv_timeout(std::time::Duration::from_millis(300));
        assert!(
            early.is_err(),
            "the second lock was granted while the first was held"
        );
        drop(first);
        rx.recv_timeout(std::time::Duration::from_secs(10))
            .expect("the second lock once the first was dropped");
        waiter.join().unwrap();
    }
}
