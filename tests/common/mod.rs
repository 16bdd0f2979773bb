//! Shared helpers of the end-to-end tests: each test runs the real `pns`
//! binary under a service prefix of its own (in one test domain apart from
//! any running system), kills what it started by PID, and checks that
//! nothing of its own is left in iceoryx2.

#![allow(
    dead_code,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

pub mod fake_iio;
pub mod golden;
pub mod notify;
pub mod private;
pub mod team;
pub mod watch;

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The iceoryx2 domain all tests share (not the user's default `iox2_`).
pub const TEST_DOMAIN: &str = "pnstest_";

/// A test's own corner: service prefix and output directory.
pub struct Sandbox {
    /// Service prefix, unique to the test.
    pub prefix: String,
    /// A fresh directory for outputs.
    pub dir: PathBuf,
}

impl Sandbox {
    /// A sandbox named after the test.
    pub fn new(test: &str) -> Self {
        let prefix = format!("t{}{}/", std::process::id(), test.replace('_', ""));
        let dir = std::env::temp_dir().join(format!("pns-e2e-{}-{test}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self { prefix, dir }
    }

    /// A path inside the sandbox directory.
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// `pns` with the sandbox's prefix and the test domain.
    pub fn pns(&self, args: &[&str]) -> Command {
        let mut c = Command::new(env!("CARGO_BIN_EXE_pns"));
        c.args(args);
        if matches!(args.first(), Some(&"run") | Some(&"replay")) {
            c.args(["--prefix", &self.prefix, "--domain", TEST_DOMAIN]);
        }
        c.env("RUST_LOG", "warn");
        c
    }

    /// Starts `pns` in the background (stderr into a file of the sandbox,
    /// which [`watch::Background::wait`] returns).
    pub fn spawn(&self, args: &[&str]) -> watch::Background {
        let stderr = self.path(&format!("stderr-{}.txt", std::process::id()));
        let file = std::fs::File::create(&stderr).unwrap();
        watch::Background {
            child: self
                .pns(args)
                .stdout(Stdio::null())
                .stderr(Stdio::from(file))
                .spawn()
                .expect("spawn pns"),
            stderr,
        }
    }

    /// Runs `pns` to completion (killed after `timeout`).
    pub fn run(&self, args: &[&str], timeout: Duration) -> Output {
        run_to_end(self.pns(args), timeout)
    }

    /// `pns TOOL ...` (`echo`, `top`, `topic`, `hz`, `record`) attached to
    /// the sandbox's system: its prefix and the test domain.
    pub fn tool(&self, args: &[&str]) -> Command {
        let mut c = self.pns(args);
        c.args(["--prefix", &self.prefix, "--domain", TEST_DOMAIN]);
        c
    }

    /// A tool of [`Sandbox::tool`] to completion, its output captured
    /// (killed after `timeout`).
    pub fn run_tool(&self, args: &[&str], timeout: Duration) -> Output {
        run_to_end(self.tool(args), timeout)
    }

    /// `pns <args> --out <out>` to completion (killed after `timeout`).
    pub fn run_out(&self, args: &[&str], out: &Path, timeout: Duration) -> Output {
        self.run(&with_out(args, out), timeout)
    }

    /// `pns <args> --out <out>` in the background.
    pub fn spawn_out(&self, args: &[&str], out: &Path) -> watch::Background {
        self.spawn(&with_out(args, out))
    }

    /// `pns sim <args> --out <out>`, which must succeed within a minute.
    pub fn sim(&self, args: &[&str], out: &Path) {
        let args = [&["sim"][..], args].concat();
        assert_success(&self.run_out(&args, out, Duration::from_secs(60)));
    }

    /// `pns replay <input> --out <out> <extra>` to completion (killed
    /// after `timeout`).
    pub fn replay(&self, input: &Path, out: &Path, extra: &[&str], timeout: Duration) -> Output {
        let args = [
            &[
                "replay",
                input.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ][..],
            extra,
        ]
        .concat();
        self.run(&args, timeout)
    }

    /// The sandbox's system in the test domain, live delivery, and a node
    /// `{prefix}{name}` of the test's own in it.
    pub fn live_node(
        &self,
        name: &str,
        timeout: Duration,
    ) -> (pns_ipc::Domain, pns_ipc::Node<ipc::Service>) {
        let domain = pns_ipc::Domain::new(
            test_config(),
            &self.prefix,
            pns_ipc::Delivery::Live,
            timeout,
        )
        .unwrap();
        let node = domain
            .node::<ipc::Service>(&format!("{}{name}", self.prefix))
            .unwrap();
        (domain, node)
    }

    /// Asserts that no service or node of this sandbox is left.
    pub fn assert_clean(&self) {
        let config = test_config();
        let mut services = Vec::new();
        ipc::Service::list(&config, |s| {
            let name = s.static_details.name().to_string();
            if name.starts_with(&self.prefix) {
                services.push(name);
            }
            CallbackProgression::Continue
        })
        .unwrap();
        assert!(services.is_empty(), "services left behind: {services:?}");
        let mut nodes = Vec::new();
        Node::<ipc::Service>::list(&config, |n| {
            let name = match &n {
                NodeState::Alive(v) => v.details().as_ref().map(|d| d.name().to_string()),
                NodeState::Dead(v) => v.details().as_ref().map(|d| d.name().to_string()),
                NodeState::Inaccessible(_) | NodeState::Undefined(_) => None,
            };
            if let Some(name) = name
                && name.starts_with(&self.prefix)
            {
                nodes.push(name);
            }
            CallbackProgression::Continue
        })
        .unwrap();
        assert!(nodes.is_empty(), "nodes left behind: {nodes:?}");
        // The stages' wake-up semaphores (`/dev/shm/sem.pns.<domain>.<prefix>…`).
        let semaphores = pns_ipc::wakeup::semaphore_name(TEST_DOMAIN, &self.prefix);
        let stem = semaphores.trim_end_matches(".wake");
        let left: Vec<String> = std::fs::read_dir("/dev/shm")
            .map(|dir| {
                dir.flatten()
                    .filter_map(|e| e.file_name().into_string().ok())
                    .filter(|n| n.strip_prefix("sem.").is_some_and(|n| n.starts_with(stem)))
                    .collect()
            })
            .unwrap_or_default();
        assert!(left.is_empty(), "wake-up semaphores left behind: {left:?}");
    }
}

impl Drop for Sandbox {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// The third-party recordings beside the checkout (`../shared/data`), if
/// they are there: the tests that use them skip, saying so, without.
pub fn data_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data");
    dir.is_dir().then_some(dir)
}

/// `run --source <source> --duration <duration> --speed <speed>`.
pub fn run_args<'a>(source: &'a str, duration: &'a str, speed: &'a str) -> Vec<&'a str> {
    vec![
        "run",
        "--source",
        source,
        "--duration",
        duration,
        "--speed",
        speed,
    ]
}

/// `args`, then `--out <out>`.
pub fn with_out<'a>(args: &[&'a str], out: &'a Path) -> Vec<&'a str> {
    let mut all = args.to_vec();
    all.extend(["--out", out.to_str().unwrap()]);
    all
}

/// The lines of the `input.csv` that `pns sim` wrote into `sim_dir`.
pub fn input_lines(sim_dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(sim_dir.join("input.csv")).unwrap();
    text.lines().map(String::from).collect()
}

/// The configuration a real recording of `../shared/data` is replayed
/// with, by the device its collection has (as
/// `tools/scripts/real-recordings.py` does): every device calibrates its
/// magnetometer, and the phones (`ipin/`, `tyrex/`) are not on the
/// trunk, so their steps are not the pelvis's pendulum
/// (`config/phone.toml`); IPOL's Xsens is at the lower back
/// (`config/calibrated-magnetometer.toml`).
pub fn device_config(recording: &Path) -> String {
    let phone = recording
        .components()
        .any(|c| c.as_os_str() == "ipin" || c.as_os_str() == "tyrex");
    let file = if phone {
        "config/phone.toml"
    } else {
        "config/calibrated-magnetometer.toml"
    };
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(file)
        .to_string_lossy()
        .into_owned()
}

/// [`data_dir`] and a sandbox for `test`, or `None`, saying that the test
/// is skipped, when the data is not there.
pub fn data_sandbox(test: &str) -> Option<(PathBuf, Sandbox)> {
    let Some(data) = data_dir() else {
        eprintln!("no ../shared/data beside the checkout: skipped");
        return None;
    };
    Some((data, Sandbox::new(test)))
}

/// A path as a command-line argument.
pub fn arg(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// True when `program` is an executable file in a directory of `PATH`.
pub fn on_path(program: &str) -> bool {
    find_on_path(program).is_some()
}

/// Where `program` is on the PATH.
pub fn find_on_path(program: &str) -> Option<PathBuf> {
    let paths = std::env::var_os("PATH")?;
    std::env::split_paths(&paths)
        .map(|dir| dir.join(program))
        .find(|p| p.is_file())
}

/// The target directory this test was built into (`CARGO_BIN_EXE_pns` is
/// `<target dir>/<profile>/pns`).
pub fn target_dir() -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_pns"))
        .parent()
        .and_then(Path::parent)
        .unwrap()
        .to_path_buf()
}

/// The iceoryx2 configuration of the test domain.
pub fn test_config() -> iceoryx2::config::Config {
    pns_ipc::load_iceoryx2_config(None, Some(TEST_DOMAIN)).unwrap()
}

/// Writes a session and `n` IMU samples of a unit at rest into `w`,
/// received from `recv_from` ns on (the session first), and returns the
/// stream: the small `.pnsrec` recordings of the tests.
pub fn still_recording<W: std::io::Write>(
    mut w: pns_formats::pnsrec::Writer<W>,
    n: u64,
    recv_from: u64,
) -> W {
    w.write(
        recv_from,
        &pns_msgs::Session {
            imu_rate_hz: 100.0,
            declination_deg: 1.0,
            ..pns_msgs::Session::default()
        },
    )
    .unwrap();
    for i in 0..n {
        let imu = pns_msgs::Imu {
            header: pns_msgs::Header {
                seq: i,
                sensor_time_ns: i * 10_000_000,
                ..pns_msgs::Header::default()
            },
            acc_mps2: [0.0, 0.0, -9.81],
            mag_ut: [20.0, 0.0, 40.0],
            ..pns_msgs::Imu::default()
        };
        w.write(recv_from + 1 + i, &imu).unwrap();
    }
    w.finish().unwrap()
}

/// Runs `command` to completion with its output captured (killed after
/// `timeout`).
pub fn run_to_end(mut command: Command, timeout: Duration) -> Output {
    let child = command
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    wait_with_timeout(child, timeout)
}

/// A run's standard error, as text.
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Waits for `child`, killing it (by PID) after `timeout`.
pub fn wait_with_timeout(mut child: Child, timeout: Duration) -> Output {
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if start.elapsed() > timeout {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "pns did not finish within {timeout:?}; stderr:\n{}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Asserts success, showing stderr otherwise.
pub fn assert_success(out: &Output) {
    assert!(
        out.status.success(),
        "pns failed ({:?}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `summary.json` of a run.
pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).unwrap()
}

/// One row of a run's `track.csv`: the columns the tests judge.
#[derive(Debug, Clone, Copy)]
pub struct TrackRow {
    /// Sensor time, ns.
    pub t_ns: u64,
    /// East, m.
    pub east: f64,
    /// North, m.
    pub north: f64,
    /// 1-sigma east, m.
    pub sigma_east: f64,
    /// 1-sigma north, m.
    pub sigma_north: f64,
    /// Distance walked so far, m.
    pub distance: f64,
    /// `health_flags` of the solution.
    pub health_flags: u32,
}

/// The rows of `dir/track.csv`.
pub fn track(dir: &Path) -> Vec<TrackRow> {
    let (header, rows) = read_csv(&dir.join("track.csv"));
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    let (e, n, se, sn) = (
        col("east_m"),
        col("north_m"),
        col("sigma_east_m"),
        col("sigma_north_m"),
    );
    let (d, f) = (col("distance_m"), col("health_flags"));
    rows.iter()
        .map(|r| TrackRow {
            t_ns: pns_acquisition_core::csv_v1::parse_seconds_to_ns(&r[0]).unwrap(),
            east: r[e].parse().unwrap(),
            north: r[n].parse().unwrap(),
            sigma_east: r[se].parse().unwrap(),
            sigma_north: r[sn].parse().unwrap(),
            distance: r[d].parse().unwrap(),
            health_flags: r[f].parse().unwrap(),
        })
        .collect()
}

/// Rows of a CSV file as string records, with its header.
pub fn read_csv(path: &Path) -> (Vec<String>, Vec<csv::StringRecord>) {
    let mut reader =
        csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = reader.headers().unwrap().iter().map(String::from).collect();
    let rows = reader.records().map(Result::unwrap).collect();
    (header, rows)
}

/// True when a process with `pid` exists.
pub fn process_exists(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
        && std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .map(|s| !s.contains(") Z "))
            .unwrap_or(false)
}

/// Every topic's name, in the registry's order (`pns_msgs::Topic::ALL`).
pub fn topic_names() -> Vec<&'static str> {
    pns_msgs::Topic::ALL.iter().map(|t| t.name()).collect()
}

/// The topic table of a `.pnsrec` written by a build whose `imu` layout
/// was another (`pns::Imu/v0`, 120 bytes): every other topic as today.
pub fn entries_with_an_old_imu() -> Vec<pns_formats::pnsrec::TopicEntry> {
    let mut entries: Vec<_> = pns_msgs::Topic::ALL
        .into_iter()
        .map(pns_formats::pnsrec::TopicEntry::of)
        .collect();
    let imu = entries.iter_mut().find(|e| e.name == "imu").unwrap();
    imu.type_name = "pns::Imu/v0".to_owned();
    imu.size = 120;
    entries
}
