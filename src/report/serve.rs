//! `report --serve PORT`: the report folder over HTTP on localhost, for browsers that refuse
//! videos or scripts from `file://` pages.
//!
//! A small HTTP/1.0 static-file server on `std::net`, made to stay up for one reader while any
//! other local program talks to it: the request head is bounded, every connection has read and
//! write timeouts and a thread of its own (so a client that stops reading holds up only itself),
//! connections beyond a cap are turned away, and only regular files under the folder are served,
//! never through a symbolic link.

use std::fs::File;
use std::io::{self, Read, Write};
use std::net::{Ipv4Addr, SocketAddr, TcpListener, TcpStream};
use std::path::{Component, Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::ReportError;

/// Largest request head (request line and headers) read; a longer one gets 431.
pub const MAX_HEAD: usize = 16 * 1024;
/// Connections served at once; one more gets 503.
pub const MAX_CONNECTIONS: usize = 32;
/// Longest wait for a client's next bytes or for it to take ours, and for its whole request head.
pub const TIMEOUT: Duration = Duration::from_secs(10);

/// A report folder bound to a port on 127.0.0.1, not yet answering.
pub struct Server {
    listener: TcpListener,
    root: PathBuf,
}

impl Server {
    /// Binds 127.0.0.1:`port` (0: a free port the system picks) for the files under `root`.
    pub fn bind(root: &Path, port: u16) -> Result<Server, ReportError> {
        // Canonical once, so each request's resolved path can be checked against it.
        let root = root.canonicalize().map_err(ReportError::io(root))?;
        let listener = TcpListener::bind((Ipv4Addr::LOCALHOST, port))
            .map_err(|source| ReportError::Listen { port, source })?;
        Ok(Server { listener, root })
    }

    /// The address it listens on (the real port, also when 0 was asked for).
    pub fn addr(&self) -> io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// Answers connections until the process ends, each on a thread of its own.
    pub fn run(self) -> ! {
        let open = Arc::new(AtomicUsize::new(0));
        let root = Arc::new(self.root);
        loop {
            let stream = match self.listener.accept() {
                Ok((stream, _)) => stream,
                Err(_) => {
                    // Out of descriptors or a connection gone before it was taken: try again
                    // shortly rather than spin.
                    std::thread::sleep(Duration::from_millis(50));
                    continue;
                }
            };
            let Some(slot) = Slot::take(&open) else {
                // Answered here without waiting on the client: a few bytes the socket's
                // buffer takes at once (the timeout only in case it does not).
                let _ = stream.set_write_timeout(Some(Duration::from_secs(1)));
                let _ = write_error(&stream, 503, "Service Unavailable");
                let _ = stream.shutdown(std::net::Shutdown::Both);
                continue;
            };
            let root = Arc::clone(&root);
            // If the thread cannot start, the closure and its slot are dropped: freed too.
            let _ = std::thread::Builder::new()
                .name("serve".into())
                .spawn(move || {
                    let _slot = slot;
                    // A client that goes away is its own business: nothing to report.
                    let _ = answer(stream, &root);
                });
        }
    }
}

/// One of the [`MAX_CONNECTIONS`] places, given back when dropped.
struct Slot(Arc<AtomicUsize>);

impl Slot {
    /// A place, if fewer than [`MAX_CONNECTIONS`] are taken.
    fn take(open: &Arc<AtomicUsize>) -> Option<Slot> {
        let taken = open.fetch_add(1, Ordering::SeqCst);
        let slot = Slot(Arc::clone(open));
        (taken < MAX_CONNECTIONS).then_some(slot)
    }
}

impl Drop for Slot {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

/// Serves the files under `root` on 127.0.0.1:`port` until the process is interrupted.
pub fn serve(root: &Path, port: u16) -> Result<(), ReportError> {
    let server = Server::bind(root, port)?;
    let port = server
        .addr()
        .map_err(|source| ReportError::Listen { port, source })?
        .port();
    eprintln!(
        "serving {} on http://127.0.0.1:{port}/ (Ctrl-C stops)",
        root.display()
    );
    server.run()
}

/// Reads one request from `stream` and answers it.
fn answer(mut stream: TcpStream, root: &Path) -> io::Result<()> {
    stream.set_read_timeout(Some(TIMEOUT))?;
    stream.set_write_timeout(Some(TIMEOUT))?;
    let head = match read_head(&mut stream) {
        Ok(Some(head)) => head,
        Ok(None) => return respond_error(stream, 431, "Request Header Fields Too Large"),
        Err(e) if e.kind() == io::ErrorKind::InvalidData => {
            return respond_error(stream, 400, "Bad Request")
        }
        // Gone before it asked, or too slow to: nobody to answer.
        Err(e) => return Err(e),
    };
    let line = head.lines().next().unwrap_or("");
    let mut parts = line.split(' ');
    let (Some(method), Some(target), Some(version), None) =
        (parts.next(), parts.next(), parts.next(), parts.next())
    else {
        return respond_error(stream, 400, "Bad Request");
    };
    if !version.starts_with("HTTP/") || !target.starts_with('/') {
        return respond_error(stream, 400, "Bad Request");
    }
    let head_only = match method {
        "GET" => false,
        "HEAD" => true,
        _ => return respond_error(stream, 405, "Method Not Allowed"),
    };
    let Some(path) = resolve(root, target) else {
        return respond_error(stream, 400, "Bad Request");
    };
    let file = match open_inside(root, &path) {
        Ok(file) => file,
        Err(Refused::Missing) => return respond_error(stream, 404, "Not Found"),
        Err(Refused::Forbidden) => return respond_error(stream, 403, "Forbidden"),
    };
    let len = file.metadata()?.len();
    // The folder can hold files from others (a suite's records): any page or SVG but the
    // report's own index.html opens sandboxed, so that no script in it runs as this origin.
    let sandbox = if path == root.join("index.html") {
        ""
    } else {
        "Content-Security-Policy: sandbox\r\n"
    };
    write!(
        stream,
        "HTTP/1.0 200 OK\r\nContent-Type: {}\r\nContent-Length: {len}\r\nX-Content-Type-Options: nosniff\r\n{sandbox}Connection: close\r\n\r\n",
        content_type(&path)
    )?;
    if !head_only {
        io::copy(&mut file.take(len), &mut stream)?;
    }
    stream.flush()
}

/// The request head up to its blank line, as text; `None` when it runs past [`MAX_HEAD`]. An
/// error of kind `InvalidData` for a head that is not UTF-8, `UnexpectedEof` for a client gone
/// before its blank line.
fn read_head(stream: &mut TcpStream) -> io::Result<Option<String>> {
    let started = Instant::now();
    let mut head = Vec::new();
    let mut buf = [0u8; 2048];
    loop {
        // Per-read timeouts alone would let a client drip one byte every few seconds forever.
        if started.elapsed() > TIMEOUT {
            return Err(io::ErrorKind::TimedOut.into());
        }
        let n = stream.read(&mut buf)?;
        if n == 0 {
            return Err(io::ErrorKind::UnexpectedEof.into());
        }
        let from = head.len().saturating_sub(3);
        head.extend_from_slice(&buf[..n]);
        if let Some(end) = find_blank_line(&head[from..]) {
            head.truncate(from + end);
            return String::from_utf8(head)
                .map(Some)
                .map_err(|_| io::ErrorKind::InvalidData.into());
        }
        if head.len() > MAX_HEAD {
            return Ok(None);
        }
    }
}

/// Where the head's blank line (`\r\n\r\n` or `\n\n`) starts in `bytes`.
fn find_blank_line(bytes: &[u8]) -> Option<usize> {
    (0..bytes.len())
        .find(|&i| bytes[i..].starts_with(b"\r\n\r\n") || bytes[i..].starts_with(b"\n\n"))
}

/// Sends a short error page and closes, reading what the client still sends for a moment
/// first: closing on unread bytes resets the connection, and the client might lose the answer.
fn respond_error(stream: TcpStream, status: u16, reason: &str) -> io::Result<()> {
    write_error(&stream, status, reason)?;
    stream.shutdown(std::net::Shutdown::Write)?;
    stream.set_read_timeout(Some(Duration::from_secs(1)))?;
    // Bounded: at most 1 MiB drained, then the connection is dropped whatever it holds.
    let _ = io::copy(&mut (&stream).take(1 << 20), &mut io::sink());
    Ok(())
}

/// Writes a short error page with its status line.
fn write_error(mut stream: &TcpStream, status: u16, reason: &str) -> io::Result<()> {
    let allow = if status == 405 {
        "Allow: GET, HEAD\r\n"
    } else {
        ""
    };
    write!(
        stream,
        "HTTP/1.0 {status} {reason}\r\nContent-Type: text/plain; charset=utf-8\r\nContent-Length: {}\r\n{allow}Connection: close\r\n\r\n{reason}\n",
        reason.len() + 1
    )?;
    stream.flush()
}

/// Why a path is not served.
enum Refused {
    Missing,
    /// A symbolic link on the way, or a path whose canonical form leaves the folder.
    Forbidden,
}

/// Opens `path`, a regular file under `root` (canonical), reached without a symbolic link.
fn open_inside(root: &Path, path: &Path) -> Result<File, Refused> {
    let rel = path.strip_prefix(root).map_err(|_| Refused::Forbidden)?;
    let mut at = root.to_path_buf();
    for part in rel.components() {
        at.push(part);
        match std::fs::symlink_metadata(&at) {
            Ok(m) if m.file_type().is_symlink() => return Err(Refused::Forbidden),
            Ok(_) => {}
            Err(_) => return Err(Refused::Missing),
        }
    }
    let canonical = path.canonicalize().map_err(|_| Refused::Missing)?;
    if !canonical.starts_with(root) {
        return Err(Refused::Forbidden);
    }
    // Before opening: opening a FIFO would wait for a writer.
    if !std::fs::symlink_metadata(&canonical).is_ok_and(|m| m.is_file()) {
        return Err(Refused::Missing);
    }
    // O_NOFOLLOW: a link put in place since the checks above is not opened either.
    use std::os::unix::fs::OpenOptionsExt;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW)
        .open(&canonical)
        .map_err(|_| Refused::Forbidden)?;
    Ok(file)
}

/// The file a URL names under `root` (`/` is index.html); None for paths that leave it.
fn resolve(root: &Path, url: &str) -> Option<PathBuf> {
    let path = url.split(['?', '#']).next().unwrap_or("/");
    let path = percent_decode(path)?;
    let rel = Path::new(path.trim_start_matches('/'));
    if rel.components().any(|c| !matches!(c, Component::Normal(_))) {
        return None;
    }
    let full = root.join(rel);
    // symlink_metadata: a link to a folder is not a folder here (open_inside refuses it).
    Some(
        if std::fs::symlink_metadata(&full).is_ok_and(|m| m.is_dir()) {
            full.join("index.html")
        } else {
            full
        },
    )
}

fn percent_decode(s: &str) -> Option<String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = std::str::from_utf8(bytes.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

fn content_type(path: &Path) -> &'static str {
    match path.extension().and_then(|e| e.to_str()) {
        Some("html") => "text/html; charset=utf-8",
        Some("png") => "image/png",
        Some("svg") => "image/svg+xml",
        Some("gif") => "image/gif",
        Some("mp4") => "video/mp4",
        Some("json") => "application/json",
        Some("csv") | Some("md") | Some("toml") => "text/plain; charset=utf-8",
        _ => "application/octet-stream",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_stay_inside_the_report_folder() {
        let root = Path::new("/r");
        assert_eq!(
            resolve(root, "/figures/a%20b.png?x=1"),
            Some(PathBuf::from("/r/figures/a b.png"))
        );
        assert_eq!(resolve(root, "/../etc/passwd"), None);
        assert_eq!(resolve(root, "/runs/%2e%2e/%2e%2e/x"), None);
        assert_eq!(resolve(root, "/bad%zz"), None);
    }

    /// A served folder with index.html, a large file, and links pointing out of it.
    fn folder() -> (tempfile::TempDir, tempfile::TempDir, SocketAddr) {
        let dir = tempfile::tempdir().unwrap();
        let outside = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("index.html"), "<p>report</p>").unwrap();
        // Far more than the socket buffers hold, so a client that never reads blocks its writer.
        std::fs::write(dir.path().join("big.mp4"), vec![7u8; 32 << 20]).unwrap();
        std::fs::write(outside.path().join("secret.txt"), "secret").unwrap();
        std::fs::create_dir(dir.path().join("runs")).unwrap();
        std::fs::write(dir.path().join("runs/drawing.svg"), "<svg></svg>").unwrap();
        let link =
            |to: &Path, at: &str| std::os::unix::fs::symlink(to, dir.path().join(at)).unwrap();
        link(&outside.path().join("secret.txt"), "secret.txt");
        link(outside.path(), "out");
        link(&dir.path().join("index.html"), "runs/inside.html");
        let server = Server::bind(dir.path(), 0).unwrap();
        let addr = server.addr().unwrap();
        std::thread::spawn(move || server.run());
        (dir, outside, addr)
    }

    /// The whole answer to `request` (status line first).
    fn ask(addr: SocketAddr, request: &[u8]) -> String {
        let mut s = TcpStream::connect(addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
        s.write_all(request).unwrap();
        // What arrived before the server closed (a reset after a refusal is not a failure).
        let mut out = Vec::new();
        let _ = s.read_to_end(&mut out);
        String::from_utf8_lossy(&out).into_owned()
    }

    #[test]
    fn binding_port_0_gives_the_real_port() {
        let dir = tempfile::tempdir().unwrap();
        let server = Server::bind(dir.path(), 0).unwrap();
        let addr = server.addr().unwrap();
        assert_ne!(addr.port(), 0);
        assert!(addr.ip().is_loopback(), "{addr}");
    }

    #[test]
    fn files_are_served_and_other_methods_refused() {
        let (_dir, _outside, addr) = folder();
        let page = ask(addr, b"GET / HTTP/1.1\r\nHost: x\r\n\r\n");
        assert!(page.starts_with("HTTP/1.0 200 OK\r\n"), "{page}");
        assert!(
            page.contains("Content-Type: text/html; charset=utf-8\r\n")
                && page.contains("Connection: close\r\n")
                && page.ends_with("\r\n\r\n<p>report</p>"),
            "{page}"
        );
        assert!(!page.contains("sandbox"), "{page}");
        // Anything else, which may come from someone else's run folder, runs no script here.
        let svg = ask(addr, b"GET /runs/drawing.svg HTTP/1.0\r\n\r\n");
        assert!(
            svg.contains("Content-Security-Policy: sandbox\r\n")
                && svg.contains("X-Content-Type-Options: nosniff\r\n"),
            "{svg}"
        );
        let head = ask(addr, b"HEAD /index.html HTTP/1.0\r\n\r\n");
        assert!(
            head.starts_with("HTTP/1.0 200") && head.ends_with("\r\n\r\n"),
            "{head}"
        );
        let post = ask(addr, b"POST / HTTP/1.0\r\n\r\n");
        assert!(
            post.starts_with("HTTP/1.0 405") && post.contains("Allow: GET, HEAD"),
            "{post}"
        );
        assert!(ask(addr, b"GET /nothing HTTP/1.0\r\n\r\n").starts_with("HTTP/1.0 404"));
        assert!(ask(addr, b"GET /../x HTTP/1.0\r\n\r\n").starts_with("HTTP/1.0 400"));
    }

    #[test]
    fn symbolic_links_are_not_followed() {
        let (_dir, _outside, addr) = folder();
        for url in [
            "/secret.txt",
            "/out/secret.txt",
            "/out/",
            "/runs/inside.html",
        ] {
            let a = ask(addr, format!("GET {url} HTTP/1.0\r\n\r\n").as_bytes());
            assert!(a.starts_with("HTTP/1.0 403"), "{url}: {a}");
            assert!(!a.contains("secret"), "{url}: {a}");
        }
    }

    #[test]
    fn an_oversized_request_head_gets_431_and_the_server_goes_on() {
        let (_dir, _outside, addr) = folder();
        let mut request = b"GET / HTTP/1.0\r\nX-Big: ".to_vec();
        request.extend(std::iter::repeat_n(b'a', 4 * MAX_HEAD));
        let a = ask(addr, &request);
        assert!(a.starts_with("HTTP/1.0 431"), "{a}");
        assert!(ask(addr, b"GET / HTTP/1.0\r\n\r\n").starts_with("HTTP/1.0 200"));
    }

    #[test]
    fn a_client_that_stops_reading_does_not_hold_up_others() {
        let (_dir, _outside, addr) = folder();
        // One says nothing; one asks for a large file and never reads it.
        let _silent = TcpStream::connect(addr).unwrap();
        let mut stuck = TcpStream::connect(addr).unwrap();
        stuck.write_all(b"GET /big.mp4 HTTP/1.0\r\n\r\n").unwrap();
        std::thread::sleep(Duration::from_millis(300));
        let started = Instant::now();
        let page = ask(addr, b"GET /index.html HTTP/1.0\r\n\r\n");
        assert!(page.starts_with("HTTP/1.0 200"), "{page}");
        assert!(
            started.elapsed() < Duration::from_secs(5),
            "{:?}",
            started.elapsed()
        );
    }

    #[test]
    fn connections_beyond_the_cap_get_503() {
        let (_dir, _outside, addr) = folder();
        let held: Vec<TcpStream> = (0..MAX_CONNECTIONS)
            .map(|_| TcpStream::connect(addr).unwrap())
            .collect();
        std::thread::sleep(Duration::from_millis(300));
        assert!(ask(addr, b"GET / HTTP/1.0\r\n\r\n").starts_with("HTTP/1.0 503"));
        drop(held);
        // The held threads see their clients gone and end; then there is room again.
        let deadline = Instant::now() + Duration::from_secs(5);
        while !ask(addr, b"GET / HTTP/1.0\r\n\r\n").starts_with("HTTP/1.0 200") {
            assert!(Instant::now() < deadline, "no room after the clients left");
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}
