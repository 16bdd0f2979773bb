//! Child processes: spawn, reap, signal.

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
    /// True once reaped.
    pub exited: bool,
}

impl Running {
    /// Starts `spec`.
    pub fn spawn(spec: &ChildSpec) -> std::io::Result<Self> {
        let child = Command::new(&spec.program)
            .args(&spec.args)
            .spawn()
            .map_err(|e| {
                std::io::Error::new(e.kind(), format!("{}: {e}", spec.program.display()))
            })?;
        Ok(Self {
            pid: child.id(),
            child: Some(child),
            exit_code: None,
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

    /// Sends `signal` unless it already exited.
    pub fn signal(&self, signal: Signal) {
        if !self.exited
            && let Ok(pid) = i32::try_from(self.pid)
        {
            let _ = kill(Pid::from_raw(pid), signal);
        }
    }
}
