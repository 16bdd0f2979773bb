//! GNSS through a real gpsd: `gpsfake` plays the NMEA log in
//! `tests/data/walk.nmea` into a gpsd of its own; `pns run --source live`
//! (a fake IIO IMU fed through a FIFO at 100 Hz) connects to it as a
//! client, and the fixes must appear on the `gnss` topic with the log's
//! positions. gpsd is then restarted and PNS must reconnect by itself.
//!
//! gpsd and gpsfake come from Debian's `gpsd` and `gpsd-clients`; the test
//! installs them with apt-get when they are missing and skips, saying why,
//! where that is impossible. Every process it starts is killed by PID
//! (gpsfake with its gpsd, as a process group) whatever happens.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use common::fake_iio::*;
use common::*;
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use pns_ipc::ipc;
use pns_msgs::{Gnss, fix_type};
use std::io::Write as _;
use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

fn have_gpsd() -> bool {
    common::on_path("gpsfake") && (common::on_path("gpsd") || Path::new("/usr/sbin/gpsd").is_file())
}

/// Makes sure gpsd and gpsfake are there; Err says why they cannot be.
fn ensure_gpsd() -> Result<(), String> {
    if have_gpsd() {
        return Ok(());
    }
    let root = nix::unistd::geteuid().is_root();
    if !root && !common::on_path("sudo") {
        return Err("gpsd/gpsfake are missing and this user can neither install packages (not root) nor use sudo".to_owned());
    }
    if !common::on_path("apt-get") {
        return Err("gpsd/gpsfake are missing and there is no apt-get here".to_owned());
    }
    let apt = |args: &[&str]| {
        let mut c = if root {
            Command::new("apt-get")
        } else {
            let mut c = Command::new("sudo");
            c.args(["-n", "apt-get"]);
            c
        };
        c.args(args)
            .env("DEBIAN_FRONTEND", "noninteractive")
            .stdin(Stdio::null())
            .output()
    };
    let install = [
        "install",
        "-y",
        "-q",
        "--no-install-recommends",
        "gpsd",
        "gpsd-clients",
    ];
    eprintln!("gpsd test: installing gpsd and gpsd-clients with apt-get");
    let mut out = apt(&install).map_err(|e| format!("apt-get: {e}"))?;
    if !out.status.success() {
        // A fresh machine has no package lists yet.
        let _ = apt(&["update", "-q"]);
        out = apt(&install).map_err(|e| format!("apt-get: {e}"))?;
    }
    if !have_gpsd() {
        return Err(format!(
            "apt-get could not install gpsd/gpsd-clients: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    Ok(())
}

/// A process (and, for a group leader, its whole group) killed by PID on
/// drop, and the file it leaves behind removed.
struct Killed {
    child: Child,
    group: bool,
    leaves: Option<PathBuf>,
}

impl Killed {
    fn pid(&self) -> Pid {
        Pid::from_raw(self.child.id() as i32)
    }

    fn stop(&mut self) {
        let target = if self.group {
            Pid::from_raw(-self.pid().as_raw())
        } else {
            self.pid()
        };
        let _ = kill(target, Signal::SIGTERM);
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(3) {
            if self.child.try_wait().ok().flatten().is_some() && !self.group_alive() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = kill(target, Signal::SIGKILL);
        let _ = self.child.wait();
    }

    /// True while any process of the group is left (gpsd outliving gpsfake).
    fn group_alive(&self) -> bool {
        self.group && kill(Pid::from_raw(-self.pid().as_raw()), None).is_ok()
    }
}

impl Drop for Killed {
    fn drop(&mut self) {
        self.stop();
        if let Some(path) = &self.leaves {
            let _ = std::fs::remove_file(path);
        }
    }
}

fn gpsfake(port: u16) -> Killed {
    let log = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/walk.nmea");
    let child = Command::new("gpsfake")
        .args(["-q", "-1", "-c", "0.05", "-P", &port.to_string()])
        .arg(&log)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        // Its own process group, so that its gpsd goes with it.
        .process_group(0)
        .spawn()
        .expect("spawn gpsfake");
    // Its gpsd's control socket, which a terminated gpsd does not remove
    // (gpsfake names it after its own PID, in $TMPDIR or /tmp).
    let socket = std::env::temp_dir().join(format!("gpsfake-{}.sock", child.id()));
    Killed {
        child,
        group: true,
        leaves: Some(socket),
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The log's latitude of epoch `k` (1.4 m north per second), degrees.
fn log_lat(k: f64) -> f64 {
    46.5191 + k * 1.4 / 111_132.954
}

/// Checks a fix against the log; returns its epoch.
fn check_fix(g: &Gnss) -> i64 {
    let k = ((g.lat_deg - 46.5191) * 111_132.954 / 1.4).round();
    assert!(
        (0.0..60.0).contains(&k),
        "latitude {} is not on the log's walk",
        g.lat_deg
    );
    // DDMM.MMMMM in the log: 1e-5 minute is 1.7e-7 degree.
    assert!(
        (g.lat_deg - log_lat(k)).abs() < 3e-7,
        "lat {} vs epoch {k}",
        g.lat_deg
    );
    assert!((g.lon_deg - 6.5668).abs() < 3e-7, "lon {}", g.lon_deg);
    // gpsd's first report of a session can be a 2D fix from RMC alone,
    // without any accuracy: flagged invalid, which is right.
    assert!(
        g.status == 0 || !g.hacc_m.is_finite(),
        "a fix flagged invalid despite its accuracy: {g:?}"
    );
    if g.fix_type == fix_type::FIX_3D {
        // Height above the ellipsoid: 400.1 m MSL + 52.2 m geoid separation.
        assert!((g.alt_m - 452.3).abs() < 1e-3, "alt {}", g.alt_m);
    }
    k as i64
}

/// Receives fixes until `want` new epochs arrived after `after` (or the deadline).
fn collect(
    sub: &pns_ipc::Subscriber<ipc::Service, Gnss>,
    want: usize,
    after: i64,
    timeout: Duration,
) -> Vec<Gnss> {
    let start = Instant::now();
    let mut got: Vec<Gnss> = Vec::new();
    while start.elapsed() < timeout {
        while let Some(g) = sub.receive() {
            if !g.header.is_end_of_stream() && check_fix(&g) > after {
                got.push(g);
            }
        }
        if got.len() >= want {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    got
}

#[test]
fn gpsd_fixes_from_gpsfake_reach_the_gnss_topic_and_survive_a_gpsd_restart() {
    if let Err(why) = ensure_gpsd() {
        eprintln!("SKIPPED gpsd test: {why}");
        return;
    }
    let sb = Sandbox::new("gpsd");
    let tree = FakeIio::new(&sb.dir);
    tree.add(&imu_device());
    let fifo = tree.buffer_fifo("iio:device0");
    let port = free_port();
    let config = sb.path("live.toml");
    std::fs::write(
        &config,
        format!(
            "{}{IMU_ENTRY}[live.gnss]\nsource = \"gpsd\"\ngpsd_port = {port}\nreconnect_min_ms = 100\nreconnect_max_ms = 400\n",
            tree.config()
        ),
    )
    .unwrap();

    // The IMU: a FIFO kept open for writing (so PNS sees no end of stream
    // until the test closes it), fed at 100 Hz by a thread.
    let writer = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(&fifo)
        .unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let feeder = std::thread::spawn({
        let stop = stop.clone();
        move || {
            let mut writer = writer;
            let mut k = 0i64;
            // At most two minutes, whatever happens to the test.
            while !stop.load(Ordering::Relaxed) && k < 12_000 {
                let w = still_imu_scan(k);
                if writer.write_all(w.bytes()).is_err() {
                    break;
                }
                k += 1;
                std::thread::sleep(Duration::from_millis(10));
            }
            k
        }
    });
    let stop_feeder = || stop.store(true, Ordering::Relaxed);

    let out_dir = sb.path("run");
    let log = sb.path("pns.stderr");
    let mut pns = Killed {
        child: sb
            .pns(&with_out(
                &["run", "--config", arg(&config), "--source", "live"],
                &out_dir,
            ))
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap(),
        group: false,
        leaves: None,
    };

    // Attach to `gnss` once the supervisor created it.
    let (domain, node) = sb.live_node("gpsdtest", Duration::from_secs(1));
    let start = Instant::now();
    let service = loop {
        match domain.attach::<ipc::Service, Gnss>(&node) {
            Ok(s) => break s,
            Err(e) if start.elapsed() > Duration::from_secs(30) => {
                stop_feeder();
                panic!("gnss never appeared: {e}");
            }
            Err(_) => std::thread::sleep(Duration::from_millis(50)),
        }
    };
    let sub = service.subscriber().unwrap();
    sub.connect().unwrap();

    // gpsd comes up after PNS: the client's retries find it.
    let mut first_gpsd = gpsfake(port);
    let first = collect(&sub, 5, -1, Duration::from_secs(60));
    assert!(
        first.len() >= 5,
        "only {} fixes from gpsd on {}gnss",
        first.len(),
        sb.prefix
    );
    let epochs: Vec<i64> = first.iter().map(check_fix).collect();
    assert!(
        epochs.windows(2).all(|w| w[1] >= w[0]),
        "fixes out of order: {epochs:?}"
    );
    // After the first GST relayed by gpsd, accuracies are the log's standard deviations.
    let later = first.last().unwrap();
    assert_eq!((later.fix_type, later.status), (fix_type::FIX_3D, 0));
    assert!((later.hacc_m - 3.0).abs() < 1e-6, "hacc {}", later.hacc_m); // hypot(2.4, 1.8)
    assert!((later.vacc_m - 4.0).abs() < 1e-6, "vacc {}", later.vacc_m);
    assert!(
        (later.speed_mps - 1.399).abs() < 0.01,
        "speed {}",
        later.speed_mps
    );
    assert!(later.header.sensor_time_ns > 0);

    // gpsd goes away and comes back on the same port: PNS reconnects.
    first_gpsd.stop();
    assert!(!first_gpsd.group_alive(), "gpsfake's gpsd survived");
    while sub.receive().is_some() {}
    let mut second_gpsd = gpsfake(port);
    let second = collect(&sub, 3, -1, Duration::from_secs(60));
    assert!(
        second.len() >= 3,
        "no fixes after gpsd restarted ({} before)",
        first.len()
    );
    second_gpsd.stop();

    // Closing the FIFO ends the IMU stream: the pipeline finishes cleanly.
    stop_feeder();
    let scans = feeder.join().unwrap();
    drop(sub);
    drop(service);
    drop(node);
    let start = Instant::now();
    let status = loop {
        if let Some(status) = pns.child.try_wait().unwrap() {
            break status;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "pns run did not finish after its IMU stream ended"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let stderr = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(status.success(), "pns run failed ({status:?}):\n{stderr}");
    let s = summary(&out_dir);
    assert_eq!(s["source"], "live");
    assert!(s["samples_in"].as_u64().unwrap() > 0);
    assert!(s["samples_in"].as_u64().unwrap() <= scans as u64);
    sb.assert_clean();
}
