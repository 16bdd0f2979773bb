//! Live GNSS fixes on a thread of their own: a gpsd client (JSON over TCP,
//! reconnecting with exponential back-off when gpsd restarts) or an NMEA
//! receiver on a serial port (reopened the same way when it disappears).
//!
//! The thread hands fixes to the sample loop through a bounded channel
//! allocated at start; the loop takes one on each IMU sample, so a fix
//! travels on the next `imu` row (at 100 Hz, within 10 ms). Blocking
//! connects and reads stay off the sample loop. The thread checks a stop
//! flag at least every [`POLL`] and ends when the feed is dropped.

use super::LiveError;
use crossbeam_channel::{Receiver, Sender, TrySendError, bounded};
use pns_acquisition_core::GnssFix;
use pns_acquisition_core::gpsd::{self, Event};
use pns_acquisition_core::nmea::Assembler;
use pns_config::LiveGnssSettings;
use std::io::{BufRead as _, BufReader, ErrorKind, Read as _, Write as _};
use std::net::{TcpStream, ToSocketAddrs as _};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// Longest a feed thread blocks before looking at its stop flag.
pub const POLL: Duration = Duration::from_millis(200);
/// Longest line taken from gpsd (a SKY report with many satellites is a few kB).
const MAX_GPSD_LINE: usize = 64 * 1024;
/// Longest NMEA sentence taken (the standard says 82 characters).
const MAX_NMEA_LINE: usize = 1024;

/// Counters a feed keeps, readable from the sample loop.
#[derive(Debug, Default)]
pub struct FeedStats {
    /// Fixes handed over.
    pub fixes: AtomicU64,
    /// Lines that did not parse (bad JSON, bad checksum).
    pub bad_lines: AtomicU64,
    /// Fixes dropped because the sample loop did not take them.
    pub dropped: AtomicU64,
    /// Successful (re)connections.
    pub connections: AtomicU64,
}

/// A running GNSS feed.
pub struct GnssFeed {
    rx: Receiver<(GnssFix, u32)>,
    stop: Arc<AtomicBool>,
    stats: Arc<FeedStats>,
    thread: Option<JoinHandle<()>>,
}

struct Backoff {
    next: Duration,
    min: Duration,
    max: Duration,
}

impl Backoff {
    fn new(s: &LiveGnssSettings) -> Self {
        let min = Duration::from_millis(s.reconnect_min_ms);
        Self {
            next: min,
            min,
            max: Duration::from_millis(s.reconnect_max_ms),
        }
    }

    fn reset(&mut self) {
        self.next = self.min;
    }

    /// Sleeps the current back-off (in slices, watching `stop`), then doubles it.
    fn wait(&mut self, stop: &AtomicBool) {
        let mut left = self.next;
        while !left.is_zero() && !stop.load(Ordering::Relaxed) {
            let slice = left.min(POLL);
            std::thread::sleep(slice);
            left -= slice;
        }
        self.next = (self.next * 2).min(self.max);
    }
}

fn hand_over(tx: &Sender<(GnssFix, u32)>, stats: &FeedStats, fix: GnssFix, satellites: u32) {
    match tx.try_send((fix, satellites)) {
        Ok(()) => {
            stats.fixes.fetch_add(1, Ordering::Relaxed);
        }
        Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
            stats.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

impl GnssFeed {
    fn spawn(
        name: &str,
        body: impl FnOnce(Sender<(GnssFix, u32)>, Arc<AtomicBool>, Arc<FeedStats>) + Send + 'static,
    ) -> Result<Self, LiveError> {
        let (tx, rx) = bounded(16);
        let stop = Arc::new(AtomicBool::new(false));
        let stats = Arc::new(FeedStats::default());
        let thread = std::thread::Builder::new()
            .name(name.to_owned())
            .spawn({
                let stop = stop.clone();
                let stats = stats.clone();
                move || body(tx, stop, stats)
            })
            .map_err(|e| LiveError::Config(format!("cannot start the {name} thread: {e}")))?;
        Ok(Self {
            rx,
            stop,
            stats,
            thread: Some(thread),
        })
    }

    /// A gpsd client of `settings.gpsd_host:gpsd_port`. It connects in the
    /// background: a gpsd that is not up yet is retried, not an error.
    pub fn gpsd(settings: &LiveGnssSettings) -> Result<Self, LiveError> {
        let s = settings.clone();
        Self::spawn("pns-gpsd", move |tx, stop, stats| {
            gpsd_loop(&s, &tx, &stop, &stats);
        })
    }

    /// A reader of the NMEA receiver at `settings.nmea_device`. The first
    /// open happens here, so a wrong path or a missing permission is an
    /// error naming the device; later failures are retried.
    pub fn nmea(settings: &LiveGnssSettings) -> Result<Self, LiveError> {
        let path = PathBuf::from(&settings.nmea_device);
        let baud = baud_rate(settings.nmea_baud)?;
        let first = open_serial(&path, baud)?;
        let s = settings.clone();
        Self::spawn("pns-nmea", move |tx, stop, stats| {
            nmea_loop(&s, &path, baud, Some(first), &tx, &stop, &stats);
        })
    }

    /// The oldest fix not yet taken: one per IMU sample, so a burst (a
    /// receiver catching up) spreads over the next samples, none lost.
    pub fn next_fix(&self) -> Option<(GnssFix, u32)> {
        self.rx.try_recv().ok()
    }

    /// The feed's counters.
    pub fn stats(&self) -> &FeedStats {
        &self.stats
    }
}

impl Drop for GnssFeed {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn gpsd_loop(
    s: &LiveGnssSettings,
    tx: &Sender<(GnssFix, u32)>,
    stop: &AtomicBool,
    stats: &FeedStats,
) {
    let target = format!("{}:{}", s.gpsd_host, s.gpsd_port);
    let mut backoff = Backoff::new(s);
    let mut failures = 0u64;
    let mut line = Vec::with_capacity(4096);
    while !stop.load(Ordering::Relaxed) {
        match connect(&target, Duration::from_millis(s.connect_timeout_ms)) {
            Ok(stream) => {
                stats.connections.fetch_add(1, Ordering::Relaxed);
                tracing::info!("gpsd at {target}: connected");
                failures = 0;
                let served = serve_gpsd(stream, &mut line, tx, stop, stats);
                match served {
                    Ok(true) => backoff.reset(),
                    Ok(false) => {}
                    Err(e) => tracing::warn!("gpsd at {target}: {e}; reconnecting"),
                }
                if stop.load(Ordering::Relaxed) {
                    return;
                }
                tracing::warn!("gpsd at {target}: connection closed; reconnecting");
            }
            Err(e) => {
                failures += 1;
                // Say it once, then every 30 attempts: gpsd may simply be starting.
                if failures == 1 || failures.is_multiple_of(30) {
                    tracing::warn!(
                        "gpsd at {target}: {e}; retrying (every {:?} at most)",
                        backoff.max
                    );
                }
            }
        }
        backoff.wait(stop);
    }
}

fn connect(target: &str, timeout: Duration) -> std::io::Result<TcpStream> {
    let mut last = std::io::Error::new(ErrorKind::NotFound, "no address");
    for addr in target.to_socket_addrs()? {
        match TcpStream::connect_timeout(&addr, timeout) {
            Ok(s) => return Ok(s),
            Err(e) => last = e,
        }
    }
    Err(last)
}

/// Reads reports until the connection ends; true when it delivered a fix
/// (so the next reconnection starts from the shortest back-off).
fn serve_gpsd(
    stream: TcpStream,
    line: &mut Vec<u8>,
    tx: &Sender<(GnssFix, u32)>,
    stop: &AtomicBool,
    stats: &FeedStats,
) -> std::io::Result<bool> {
    stream.set_read_timeout(Some(POLL))?;
    stream.set_nodelay(true)?;
    (&stream).write_all(gpsd::WATCH.as_bytes())?;
    let mut reader = BufReader::with_capacity(8192, stream);
    let mut decoder = gpsd::Decoder::new();
    let mut delivered = false;
    line.clear();
    while !stop.load(Ordering::Relaxed) {
        match reader.read_until(b'\n', line) {
            Ok(0) => return Ok(delivered),
            Ok(_) if line.last() != Some(&b'\n') => continue,
            Ok(_) => {
                match decoder.push(line) {
                    Ok(Event::Fix(f)) => {
                        hand_over(tx, stats, f.fix, f.satellites);
                        delivered = true;
                    }
                    Ok(_) => {}
                    Err(e) => {
                        stats.bad_lines.fetch_add(1, Ordering::Relaxed);
                        tracing::debug!("gpsd: {e}");
                    }
                }
                line.clear();
            }
            // A timeout keeps the partial line; the next read appends to it.
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                ) => {}
            Err(e) => return Err(e),
        }
        if line.len() > MAX_GPSD_LINE {
            stats.bad_lines.fetch_add(1, Ordering::Relaxed);
            line.clear();
        }
    }
    Ok(delivered)
}

fn baud_rate(baud: u32) -> Result<nix::sys::termios::BaudRate, LiveError> {
    use nix::sys::termios::BaudRate as B;
    Ok(match baud {
        4800 => B::B4800,
        9600 => B::B9600,
        19200 => B::B19200,
        38400 => B::B38400,
        57600 => B::B57600,
        115200 => B::B115200,
        230400 => B::B230400,
        460800 => B::B460800,
        921600 => B::B921600,
        other => {
            return Err(LiveError::Config(format!(
                "live.gnss.nmea_baud = {other}: not a serial speed (4800, 9600, ..., 921600)"
            )));
        }
    })
}

/// Opens the receiver non-blocking; a terminal is set raw at `baud`
/// (a pipe or file, as in tests, is read as it is).
fn open_serial(
    path: &std::path::Path,
    baud: nix::sys::termios::BaudRate,
) -> Result<std::fs::File, LiveError> {
    use nix::sys::termios::{SetArg, cfmakeraw, cfsetspeed, tcgetattr, tcsetattr};
    use std::os::unix::fs::OpenOptionsExt as _;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags((nix::fcntl::OFlag::O_NONBLOCK | nix::fcntl::OFlag::O_NOCTTY).bits())
        .open(path)
        .map_err(|source| LiveError::Io {
            path: path.display().to_string(),
            op: "open the NMEA receiver",
            source,
        })?;
    if let Ok(mut t) = tcgetattr(&file) {
        cfmakeraw(&mut t);
        let set = cfsetspeed(&mut t, baud).and_then(|()| tcsetattr(&file, SetArg::TCSANOW, &t));
        if let Err(e) = set {
            return Err(LiveError::Io {
                path: path.display().to_string(),
                op: "set the serial speed of",
                source: std::io::Error::from(e),
            });
        }
    }
    Ok(file)
}

fn nmea_loop(
    s: &LiveGnssSettings,
    path: &std::path::Path,
    baud: nix::sys::termios::BaudRate,
    mut file: Option<std::fs::File>,
    tx: &Sender<(GnssFix, u32)>,
    stop: &AtomicBool,
    stats: &FeedStats,
) {
    use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
    use std::os::fd::AsFd as _;
    let mut backoff = Backoff::new(s);
    let mut assembler = Assembler::new(s.uere_m);
    let mut chunk = [0u8; 1024];
    let mut line: Vec<u8> = Vec::with_capacity(MAX_NMEA_LINE);
    let regular_file = std::fs::metadata(path).is_ok_and(|m| m.is_file());
    while !stop.load(Ordering::Relaxed) {
        let Some(f) = file.as_mut() else {
            backoff.wait(stop);
            match open_serial(path, baud) {
                Ok(f) => {
                    tracing::info!("{}: NMEA receiver reopened", path.display());
                    file = Some(f);
                }
                Err(e) => tracing::debug!("{e}"),
            }
            continue;
        };
        let timeout = PollTimeout::try_from(POLL).unwrap_or(PollTimeout::NONE);
        let ready = {
            let mut fds = [PollFd::new(f.as_fd(), PollFlags::POLLIN)];
            poll(&mut fds, timeout).unwrap_or(0)
        };
        if ready == 0 {
            continue;
        }
        match f.read(&mut chunk) {
            Ok(0) => {
                if regular_file {
                    tracing::info!("{}: end of the NMEA log", path.display());
                    return;
                }
                tracing::warn!("{}: NMEA receiver closed; reopening", path.display());
                file = None;
            }
            Ok(n) => {
                backoff.reset();
                for &b in chunk.get(..n).unwrap_or(&[]) {
                    if b == b'\n' {
                        if let Ok(text) = std::str::from_utf8(&line) {
                            match assembler.push(text) {
                                Ok(Some(fix)) => hand_over(tx, stats, fix.fix, fix.satellites),
                                Ok(None) => {}
                                Err(e) => {
                                    stats.bad_lines.fetch_add(1, Ordering::Relaxed);
                                    tracing::debug!("{}: {e}", path.display());
                                }
                            }
                        } else {
                            stats.bad_lines.fetch_add(1, Ordering::Relaxed);
                        }
                        line.clear();
                    } else if line.len() < MAX_NMEA_LINE {
                        line.push(b);
                    }
                }
            }
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::Interrupted) => {}
            Err(e) => {
                tracing::warn!("{}: {e}; reopening", path.display());
                file = None;
            }
        }
    }
}
