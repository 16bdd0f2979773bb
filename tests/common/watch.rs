//! Watching a running system from a test: a thread that records every
//! `health` and `heartbeat` sample of a sandbox's services with the time it
//! saw them (CLOCK_MONOTONIC, the clock the processes stamp with), and the
//! processes the test starts, killed by PID whatever happens.

use super::TEST_DOMAIN;
use pns_ipc::clock::monotonic_ns;
use pns_ipc::{Delivery, Domain, ipc};
use pns_msgs::{Health, Heartbeat};
use std::process::Child;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// What the watcher saw, in order.
#[derive(Debug, Default, Clone)]
pub struct Seen {
    /// (judged at, CLOCK_MONOTONIC ns; sample).
    pub health: Vec<(u64, Health)>,
    /// (publish time, CLOCK_MONOTONIC ns; sample).
    pub heartbeats: Vec<(u64, Heartbeat)>,
}

impl Seen {
    /// First time at or after `after_ns` when `process` was in `state`.
    pub fn first_state(&self, process: u32, state: u32, after_ns: u64) -> Option<u64> {
        self.health
            .iter()
            .find(|(t, h)| *t >= after_ns && h.states.get(process as usize) == Some(&state))
            .map(|(t, _)| *t)
    }

    /// When the supervisor judged its first verdict at or after `t_ns`.
    pub fn first_verdict_at_or_after(&self, t_ns: u64) -> Option<u64> {
        self.health.iter().map(|(t, _)| *t).find(|t| *t >= t_ns)
    }

    /// The supervisor's verdicts on `process` judged in `[from_ns, to_ns)`.
    pub fn verdicts_between(&self, process: u32, from_ns: u64, to_ns: u64) -> Vec<u32> {
        self.health
            .iter()
            .filter(|(t, _)| (from_ns..to_ns).contains(t))
            .filter_map(|(_, h)| h.states.get(process as usize).copied())
            .collect()
    }

    /// First time at or after `after_ns` when `process` beat `run_state` with a pid other than `old_pid`.
    pub fn first_beat_of_new_pid(
        &self,
        process: u32,
        old_pid: u32,
        run_state: u32,
        after_ns: u64,
    ) -> Option<u64> {
        self.heartbeats
            .iter()
            .find(|(t, hb)| {
                *t >= after_ns
                    && hb.process == process
                    && hb.pid != old_pid
                    && hb.state == run_state
            })
            .map(|(t, _)| *t)
    }

    /// Every state `process` went through, deduplicated in order.
    pub fn states_of(&self, process: u32) -> Vec<u32> {
        let mut out: Vec<u32> = Vec::new();
        for (_, h) in &self.health {
            if let Some(s) = h.states.get(process as usize)
                && out.last() != Some(s)
            {
                out.push(*s);
            }
        }
        out
    }
}

/// The watcher thread; stop it (or drop it) before `assert_clean`.
pub struct Watcher {
    stop: Arc<AtomicBool>,
    seen: Arc<Mutex<Seen>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Watcher {
    /// Watches the services under `prefix` in the test domain.
    pub fn start(prefix: &str) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let seen = Arc::new(Mutex::new(Seen::default()));
        let (stop2, seen2, prefix) = (Arc::clone(&stop), Arc::clone(&seen), prefix.to_owned());
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || {
            let config = pns_ipc::load_iceoryx2_config(None, Some(TEST_DOMAIN)).unwrap();
            let domain = Domain::new(config, &prefix, Delivery::Live, Duration::ZERO).unwrap();
            let node = domain
                .node::<ipc::Service>(&format!("{prefix}testwatcher"))
                .unwrap();
            let health = domain.open::<ipc::Service, Health>(&node).unwrap();
            let heartbeat = domain.open::<ipc::Service, Heartbeat>(&node).unwrap();
            let health_sub = health.subscriber().unwrap();
            let heartbeat_sub = heartbeat.subscriber().unwrap();
            let _ = ready_tx.send(());
            while !stop2.load(Ordering::Relaxed) {
                let now = monotonic_ns();
                let mut s = seen2.lock().unwrap();
                // When the sample was made (CLOCK_MONOTONIC, the
                // publisher's): a verdict when the supervisor judged, a
                // heartbeat when it was sent; not when this thread, on a
                // loaded machine, got to look.
                let published = |t: u64| if t > 0 { t } else { now };
                while let Some(h) = health_sub.receive() {
                    s.health.push((published(h.header.origin_ns), h));
                }
                while let Some(hb) = heartbeat_sub.receive() {
                    s.heartbeats.push((published(hb.header.publish_ns), hb));
                }
                drop(s);
                health_sub.drain_events();
                std::thread::sleep(Duration::from_millis(1));
            }
        });
        ready_rx.recv_timeout(Duration::from_secs(10)).unwrap();
        Self {
            stop,
            seen,
            thread: Some(thread),
        }
    }

    /// What it saw so far.
    pub fn seen(&self) -> Seen {
        self.seen.lock().unwrap().clone()
    }

    /// Stops watching (its node and ports go away).
    pub fn stop(mut self) -> Seen {
        self.halt();
        self.seen()
    }

    fn halt(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Watcher {
    fn drop(&mut self) {
        self.halt();
    }
}

/// A background `pns run`, killed (with its children, which follow their
/// parent by PR_SET_PDEATHSIG) if the test ends before it does.
pub struct Background {
    /// The supervisor.
    pub child: Child,
    /// Where its stderr goes.
    pub stderr: std::path::PathBuf,
}

impl Background {
    /// The supervisor's pid.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Waits for it to exit, at most `timeout`; its exit status and stderr.
    pub fn wait(mut self, timeout: Duration) -> (std::process::ExitStatus, String) {
        let start = std::time::Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                let stderr = std::fs::read_to_string(&self.stderr).unwrap_or_default();
                return (status, stderr);
            }
            assert!(
                start.elapsed() < timeout,
                "pns run did not finish within {timeout:?}:\n{}",
                std::fs::read_to_string(&self.stderr).unwrap_or_default()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Background {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The pid of the pipeline process `service` (`heading`, ...) started
/// under `prefix`, waiting for it at most `timeout`.
pub fn service_pid(prefix: &str, service: &str, timeout: Duration) -> u32 {
    let start = std::time::Instant::now();
    loop {
        for entry in std::fs::read_dir("/proc").unwrap().flatten() {
            let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else {
                continue;
            };
            let args: Vec<String> = cmdline
                .split(|b| *b == 0)
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect();
            let is_service = args
                .windows(2)
                .any(|w| w[0] == "service" && w[1] == service);
            let has_prefix = args
                .windows(2)
                .any(|w| w[0] == "--prefix" && w[1] == prefix);
            if is_service && has_prefix && super::process_exists(pid) {
                return pid;
            }
        }
        assert!(
            start.elapsed() < timeout,
            "no {service} process under {prefix}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Sends `signal` to `pid`.
pub fn signal(pid: u32, signal: nix::sys::signal::Signal) {
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(i32::try_from(pid).unwrap()),
        signal,
    )
    .unwrap();
}
