//! System calls per sample (`pns bench --breakdown`): `strace -c` attached
//! to each pipeline process over the middle half of a paced run, away from
//! start-up and shutdown. ptrace slows every call, so the traced run is
//! a run of its own, and its latencies are not reported.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The traced part of a run: from a quarter to three quarters of it.
#[derive(Debug, Clone, Copy)]
pub struct Span {
    /// When tracing starts, after the stream began.
    pub from: Duration,
    /// When it stops.
    pub to: Duration,
}

impl Span {
    /// The middle half of a stream of `duration`.
    pub fn middle_half(duration: Duration) -> Self {
        Self {
            from: duration / 4,
            to: duration * 3 / 4,
        }
    }
}

/// What a traced run is asked to do.
#[derive(Debug, Clone, Copy)]
pub struct Plan<'a> {
    /// Where the summaries go.
    pub dir: &'a Path,
    /// Which part of the stream.
    pub span: Span,
    /// IMU samples per second of the run.
    pub rate_hz: f64,
}

/// One `strace -c` per traced process.
pub struct Tracer {
    traces: Vec<(usize, Child, PathBuf)>,
    attached: Instant,
}

impl Tracer {
    /// Attaches to every `(key, pid)` in `targets`; summaries go to `dir`.
    pub fn attach(targets: &[(usize, u32)], dir: &Path) -> Result<Self, String> {
        let mut traces = Vec::new();
        for (key, pid) in targets {
            let out = dir.join(format!("strace-{key}-{pid}.txt"));
            let spawned = Command::new("strace")
                .args(["-c", "-f", "-q", "-o"])
                .arg(&out)
                .args(["-p", &pid.to_string()])
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn();
            match spawned {
                Ok(child) => traces.push((*key, child, out)),
                Err(e) => {
                    // Those already attached go too.
                    for (_, mut child, out) in traces {
                        let _ = child.kill();
                        let _ = child.wait();
                        let _ = std::fs::remove_file(out);
                    }
                    return Err(format!("cannot run strace ({e}): no system-call counts"));
                }
            }
        }
        Ok(Self {
            traces,
            attached: Instant::now(),
        })
    }

    /// Detaches (strace writes its summary on SIGINT); returns each
    /// key's system calls per IMU sample at `rate_hz`.
    pub fn detach(self, rate_hz: f64) -> Vec<(usize, Option<f64>)> {
        let samples = self.attached.elapsed().as_secs_f64() * rate_hz;
        let mut counts = Vec::new();
        for (key, mut child, out) in self.traces {
            if let Ok(pid) = i32::try_from(child.id()) {
                let _ = nix::sys::signal::kill(
                    nix::unistd::Pid::from_raw(pid),
                    nix::sys::signal::Signal::SIGINT,
                );
            }
            let _ = child.wait();
            let calls = std::fs::read_to_string(&out)
                .ok()
                .and_then(|t| total_calls(&t));
            let _ = std::fs::remove_file(&out);
            counts.push((
                key,
                calls.filter(|_| samples > 0.0).map(|c| c as f64 / samples),
            ));
        }
        counts
    }
}

/// A traced run's strace over the middle of its stream: attached once the
/// stream is `span.from` old, detached at `span.to` (or when it ends).
pub struct Tracing<'a> {
    plan: Option<Plan<'a>>,
    tracer: Option<Tracer>,
    /// System calls per IMU sample, by the caller's key, once detached.
    counts: Vec<(usize, Option<f64>)>,
    done: bool,
}

impl<'a> Tracing<'a> {
    /// Traces as `plan` says (None: an untraced run, nothing happens).
    pub fn new(plan: Option<Plan<'a>>) -> Self {
        Self {
            plan,
            tracer: None,
            counts: Vec::new(),
            done: plan.is_none(),
        }
    }

    /// Attaches or detaches, the stream being `since` old; `targets` gives
    /// the `(key, pid)` of each process to trace, when it is time.
    pub fn step(
        &mut self,
        since: Duration,
        targets: impl FnOnce() -> Vec<(usize, u32)>,
        notes: &mut Vec<String>,
    ) {
        let Some(plan) = self.plan.filter(|_| !self.done) else {
            return;
        };
        if self.tracer.is_none() && since >= plan.span.from {
            match Tracer::attach(&targets(), plan.dir) {
                Ok(t) => self.tracer = Some(t),
                Err(e) => {
                    notes.push(e);
                    self.done = true;
                }
            }
        } else if self.tracer.is_some() && since >= plan.span.to {
            self.detach();
        }
    }

    fn detach(&mut self) {
        if let (Some(tracer), Some(plan)) = (self.tracer.take(), self.plan) {
            self.counts = tracer.detach(plan.rate_hz);
        }
        self.done = true;
    }

    /// System calls per IMU sample by key (empty when nothing was traced).
    pub fn finish(mut self, notes: &mut Vec<String>) -> Vec<(usize, Option<f64>)> {
        if self.plan.is_some() && !self.done {
            notes.push("the stream ended before the trace span was over".to_owned());
        }
        self.detach();
        self.counts
    }
}

/// The `calls` column of the `total` line of an `strace -c` summary.
fn total_calls(summary: &str) -> Option<u64> {
    let line = summary
        .lines()
        .find(|l| l.split_whitespace().last() == Some("total"))?;
    // % time, seconds, usecs/call, calls, [errors], total
    line.split_whitespace().nth(3)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_total_line_gives_the_calls() {
        let summary = "\
% time     seconds  usecs/call     calls    errors syscall
------ ----------- ----------- --------- --------- ----------------
 61.54    0.000016           0       402       201 recvfrom
 38.46    0.000010           0       200           epoll_wait
------ ----------- ----------- --------- --------- ----------------
100.00    0.000026           0       602       201 total
";
        assert_eq!(total_calls(summary), Some(602));
        assert_eq!(
            total_calls("strace: attach: ptrace(PTRACE_SEIZE, 1): Operation not permitted\n"),
            None
        );
    }
}
