//! Child processes: spawn, reap, signal.

use nix::sys::resource::{UsageWho, getrusage};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use std::process::{Child, Command};

/// How to start one pipeline process.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChildSpec {
    /// `pns_msgs::process` value.
    pub process: u32,
    /// Program to run.
    pub program: std::path::PathBuf,
    /// Its arguments.
    pub args: Vec<String>,
}

/// A running (or exited) child.
pub struct Running {
    child: Option<Child>,
    /// Its pid.
    pub pid: u32,
    /// Exit status once reaped (None: killed by a signal or not exited).
    pub exit_code: Option<i32>,
    /// The signal that killed it, once reaped.
    pub signal: Option<i32>,
    /// True once reaped.
    pub exited: bool,
}

impl Running {
    /// Starts `spec`.
    pub fn spawn(spec: &ChildSpec) -> std::io::Result<Self> {
        // systemd's notification socket and watchdog are the supervisor's
        // (the unit's main process): a child never speaks for the unit.
        let child = Command::new(&spec.program)
            .args(&spec.args)
            .env_remove("NOTIFY_SOCKET")
            .env_remove("WATCHDOG_USEC")
            .env_remove("WATCHDOG_PID")
            .spawn()
            .map_err(|e| {
                std::io::Error::new(e.kind(), format!("{}: {e}", spec.program.display()))
            })?;
        Ok(Self {
            pid: child.id(),
            child: Some(child),
            exit_code: None,
            signal: None,
            exited: false,
        })
    }

    /// Reaps the child if it exited; returns true exactly once, when it did.
    pub fn poll_exit(&mut self) -> bool {
        let Some(child) = self.child.as_mut() else {
            return false;
        };
        match child.try_wait() {
            Ok(Some(status)) => {
                self.exit_code = status.code();
                self.signal = std::os::unix::process::ExitStatusExt::signal(&status);
                self.exited = true;
                self.child = None;
                true
            }
            _ => false,
        }
    }

    /// True when it exited with status 0.
    pub fn exited_cleanly(&self) -> bool {
        self.exited && self.exit_code == Some(0)
    }

    /// How it ended, once reaped.
    pub fn exit(&self) -> Option<Exit> {
        self.exited.then(|| Exit::of(self.exit_code, self.signal))
    }
    /// Sends `signal` unless it already exited.
    pub fn signal(&self, signal: Signal) {
        if !self.exited
            && let Ok(pid) = i32::try_from(self.pid)
        {
            let _ = kill(Pid::from_raw(pid), signal);
        }
    }
}

/// The CPU time of each child, told apart as it is reaped: the kernel adds
/// a child's user and system time to `RUSAGE_CHILDREN` when it is reaped,
/// and only the supervisor reaps its children, one at a time.
pub struct ReapedCpu {
    counted_s: f64,
}

impl ReapedCpu {
    /// Counts from now (whatever this process reaped before is not ours).
    pub fn new() -> Self {
        Self {
            counted_s: children_cpu_s(),
        }
    }

    /// The CPU time of the child reaped since the last call, s.
    pub fn of_the_reaped(&mut self) -> f64 {
        let total = children_cpu_s();
        let child = (total - self.counted_s).max(0.0);
        self.counted_s = total;
        child
    }
}

impl Default for ReapedCpu {
    fn default() -> Self {
        Self::new()
    }
}

fn seconds(t: nix::sys::time::TimeVal) -> f64 {
    t.tv_sec() as f64 + t.tv_usec() as f64 * 1e-6
}

fn children_cpu_s() -> f64 {
    getrusage(UsageWho::RUSAGE_CHILDREN)
        .map(|u| seconds(u.user_time()) + seconds(u.system_time()))
        .unwrap_or(0.0)
}

/// This process's CPU time so far, s, and its peak resident memory, KiB.
pub fn own_usage() -> Option<(f64, u64)> {
    let u = getrusage(UsageWho::RUSAGE_SELF).ok()?;
    let cpu_s = seconds(u.user_time()) + seconds(u.system_time());
    Some((cpu_s, u64::try_from(u.max_rss()).unwrap_or(0)))
}

/// Peak resident memory of a running process, KiB (`VmHWM` of
/// `/proc/PID/status`); None once it has exited.
pub fn peak_rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find_map(|line| line.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

/// Exit status of a Rust program that panicked.
pub const EXIT_PANIC: i32 = 101;

/// Exit status of a process that refused its input (a bad file, bad
/// settings): restarting it cannot help.
pub const EXIT_BAD_INPUT: i32 = 2;

/// How a child ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// Status 0.
    Clean,
    /// Status 2: it refused its input or settings.
    BadInput,
    /// Status 101: it panicked, a bug (its output up to then is suspect).
    Panicked,
    /// Another status.
    Failed(i32),
    /// Killed from outside (SIGKILL, SIGTERM, SIGINT, SIGHUP...).
    Killed(i32),
    /// A signal of its own doing (SIGSEGV, SIGABRT, SIGBUS, SIGILL,
    /// SIGFPE, SIGSYS, SIGTRAP): a crash, a bug as a panic is.
    Crashed(i32),
}

impl Exit {
    /// The verdict on a status (`code`) or a terminating signal.
    pub fn of(code: Option<i32>, signal: Option<i32>) -> Self {
        match (code, signal) {
            (Some(0), _) => Exit::Clean,
            (Some(EXIT_BAD_INPUT), _) => Exit::BadInput,
            (Some(EXIT_PANIC), _) => Exit::Panicked,
            (Some(code), _) => Exit::Failed(code),
            (None, Some(sig)) if is_crash_signal(sig) => Exit::Crashed(sig),
            (None, Some(sig)) => Exit::Killed(sig),
            // Neither a status nor a signal (not on Unix): a failure.
            (None, None) => Exit::Failed(-1),
        }
    }

    /// The process died of a bug of its own: the run cannot be trusted,
    /// whether a restart recovers or not.
    pub fn is_bug(self) -> bool {
        matches!(self, Exit::Panicked | Exit::Crashed(_))
    }

    /// How, in words (`panicked (status 101)`, `killed by SIGKILL`).
    pub fn describe(self) -> String {
        match self {
            Exit::Clean => "exited normally".to_owned(),
            Exit::BadInput => format!("refused its input (status {EXIT_BAD_INPUT})"),
            Exit::Panicked => format!("panicked (status {EXIT_PANIC})"),
            Exit::Failed(code) => format!("exited with status {code}"),
            Exit::Killed(sig) => format!("killed by {}", signal_name(sig)),
            Exit::Crashed(sig) => format!("crashed ({})", signal_name(sig)),
        }
    }
}

/// Signals a process raises on itself by a bug.
fn is_crash_signal(sig: i32) -> bool {
    use nix::sys::signal::Signal::{SIGABRT, SIGBUS, SIGFPE, SIGILL, SIGSEGV, SIGSYS, SIGTRAP};
    [SIGABRT, SIGBUS, SIGFPE, SIGILL, SIGSEGV, SIGSYS, SIGTRAP]
        .iter()
        .any(|s| *s as i32 == sig)
}

fn signal_name(sig: i32) -> String {
    Signal::try_from(sig).map_or_else(|_| format!("signal {sig}"), |s| s.as_str().to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_or_a_crash_is_a_bug_a_kill_from_outside_is_not() {
        assert_eq!(Exit::of(Some(0), None), Exit::Clean);
        assert_eq!(Exit::of(Some(2), None), Exit::BadInput);
        assert_eq!(Exit::of(Some(101), None), Exit::Panicked);
        assert_eq!(Exit::of(Some(3), None), Exit::Failed(3));
        assert_eq!(Exit::of(None, Some(9)), Exit::Killed(9));
        assert_eq!(Exit::of(None, Some(6)), Exit::Crashed(6));
        assert_eq!(Exit::of(None, Some(11)), Exit::Crashed(11));
        assert!(Exit::Panicked.is_bug() && Exit::Crashed(11).is_bug());
        for not_a_bug in [
            Exit::Clean,
            Exit::BadInput,
            Exit::Failed(3),
            Exit::Killed(9),
        ] {
            assert!(!not_a_bug.is_bug(), "{not_a_bug:?}");
        }
        assert_eq!(Exit::Panicked.describe(), "panicked (status 101)");
        assert_eq!(Exit::Killed(9).describe(), "killed by SIGKILL");
        assert_eq!(Exit::Crashed(11).describe(), "crashed (SIGSEGV)");
    }
}
