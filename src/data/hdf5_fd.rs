//! HDF5 opens its files without `O_CLOEXEC`. A child process started while a file is open
//! (a sweep's runs, `h5dump`, a test beside another) inherits the descriptor, and with it the
//! `flock` HDF5 takes on open: the file then stays locked for as long as the child lives, and
//! the next open in this process fails with "unable to lock file, errno = 11". Marking the
//! descriptor close-on-exec right after the open keeps the lock in this process only.

use hdf5_sys::h5f::H5Fget_vfd_handle;
use hdf5_sys::h5p::H5P_DEFAULT;

/// Marks the descriptor behind `file` close-on-exec. Only the POSIX driver (`sec2`, the default)
/// hands out a plain descriptor; files on other drivers are left as they are.
pub fn close_on_exec(file: &hdf5::File) -> Result<(), String> {
    let driver = file.access_plist().map_err(|e| e.to_string())?.driver();
    if !matches!(driver, hdf5::file::FileDriver::Sec2) {
        return Ok(());
    }
    let mut handle: *mut std::ffi::c_void = std::ptr::null_mut();
    // SAFETY: `file.id()` is a live file id; for the sec2 driver HDF5 writes a pointer to the
    // driver's `int fd` into `handle`, valid while the file is open (we use it at once).
    let status = hdf5::sync::sync(|| unsafe { H5Fget_vfd_handle(file.id(), H5P_DEFAULT, &mut handle) });
    if status < 0 || handle.is_null() {
        return Err("H5Fget_vfd_handle failed".into());
    }
    let fd = unsafe { *(handle as *const libc::c_int) };
    let flags = unsafe { libc::fcntl(fd, libc::F_GETFD) };
    if flags < 0 || unsafe { libc::fcntl(fd, libc::F_SETFD, flags | libc::FD_CLOEXEC) } < 0 {
        return Err(format!("fcntl(FD_CLOEXEC) on descriptor {fd}: {}", std::io::Error::last_os_error()));
    }
    Ok(())
}
