//! HDF5 opens its files without `O_CLOEXEC`. A child process started while a file is open
//! (a sweep's runs, `h5dump`, a test beside another) inherits the descriptor, and with it the
//! `flock` HDF5 takes on open: the file then stays locked for as long as the child lives, and
//! the next open in this process fails with "unable to lock file, errno = 11". Marking the
//! descriptor close-on-exec right after the open keeps the lock in this process only.

use std::path::Path;

use nix::fcntl::{fcntl, FcntlArg, FdFlag};

/// Marks every descriptor of this process open on `path` close-on-exec (the HDF5 file just
/// opened or created there). The descriptors are found through `/proc/self/fd`, so no HDF5
/// internals are touched; standard input, output and error are never changed. (A driver that
/// keeps no descriptor, such as HDF5's in-memory `core`, leaves nothing to mark.)
pub fn close_on_exec(path: &Path) -> Result<(), String> {
    let target = path
        .canonicalize()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let entries = std::fs::read_dir("/proc/self/fd").map_err(|e| format!("/proc/self/fd: {e}"))?;
    for entry in entries.filter_map(|e| e.ok()) {
        let Some(fd) = entry
            .file_name()
            .to_str()
            .and_then(|n| n.parse::<i32>().ok())
            .filter(|&fd| fd > 2)
        else {
            continue;
        };
        if std::fs::read_link(entry.path()).ok().as_deref() != Some(target.as_path()) {
            continue;
        }
        let flags = fcntl(fd, FcntlArg::F_GETFD)
            .map_err(|e| format!("fcntl(F_GETFD) on descriptor {fd}: {e}"))?;
        fcntl(
            fd,
            FcntlArg::F_SETFD(FdFlag::from_bits_truncate(flags) | FdFlag::FD_CLOEXEC),
        )
        .map_err(|e| format!("fcntl(FD_CLOEXEC) on descriptor {fd}: {e}"))?;
    }
    Ok(())
}
