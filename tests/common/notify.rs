//! The notification socket systemd gives a `Type=notify` unit
//! (`NOTIFY_SOCKET`), stood in for by the tests.

use crate::common::Sandbox;
use pns_ipc::clock::monotonic_ns;
use std::os::unix::fs::PermissionsExt as _;
use std::os::unix::net::UnixDatagram;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// The notification socket systemd would give the unit: every line of
/// every datagram, with when it arrived (monotonic ns).
pub struct NotifySocket {
    /// Where it is bound.
    pub path: PathBuf,
    seen: Arc<Mutex<Vec<(u64, String)>>>,
    stop: Arc<AtomicBool>,
    reader: Option<std::thread::JoinHandle<()>>,
}

impl NotifySocket {
    /// Bound in the sandbox's directory.
    pub fn bind(sb: &Sandbox) -> Self {
        Self::bind_at(sb.path("notify.sock"))
    }

    /// Bound at `path` (replacing what is there), writable by any user, as
    /// systemd's is for a unit's `User=`.
    pub fn bind_at(path: PathBuf) -> Self {
        let _ = std::fs::remove_file(&path);
        let socket = UnixDatagram::bind(&path).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o777)).unwrap();
        socket
            .set_read_timeout(Some(Duration::from_millis(20)))
            .unwrap();
        let seen = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let reader = {
            let (seen, stop) = (seen.clone(), stop.clone());
            std::thread::spawn(move || {
                let mut buffer = [0u8; 4096];
                while !stop.load(Ordering::Relaxed) {
                    if let Ok(n) = socket.recv(&mut buffer) {
                        let at = monotonic_ns();
                        let text = String::from_utf8_lossy(&buffer[..n]).into_owned();
                        let mut seen = seen.lock().unwrap();
                        seen.extend(text.lines().map(|l| (at, l.to_owned())));
                    }
                }
            })
        };
        Self {
            path,
            seen,
            stop,
            reader: Some(reader),
        }
    }

    /// Every line so far, with when it arrived.
    pub fn seen(&self) -> Vec<(u64, String)> {
        self.seen.lock().unwrap().clone()
    }

    /// When `line` first arrived, waiting for it at most `timeout`.
    pub fn wait_for(&self, line: &str, timeout: Duration) -> u64 {
        let start = std::time::Instant::now();
        loop {
            if let Some((t, _)) = self.seen().iter().find(|(_, l)| l == line) {
                return *t;
            }
            assert!(
                start.elapsed() < timeout,
                "no {line} within {timeout:?}: {:?}",
                self.seen()
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Stops reading; every line that arrived.
    pub fn stop(mut self) -> Vec<(u64, String)> {
        self.halt();
        self.seen()
    }

    fn halt(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(reader) = self.reader.take() {
            let _ = reader.join();
        }
        let _ = std::fs::remove_file(&self.path);
    }
}

impl Drop for NotifySocket {
    fn drop(&mut self) {
        self.halt();
    }
}
