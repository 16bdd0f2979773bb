//! The bounded background load: a busy loop on one CPU, as a process the
//! benchmark starts before a loaded run and kills after it. It also stops
//! by itself after its time limit and when the benchmark dies.

use clap::Args;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// `pns bench-worker load`.
#[derive(Debug, Clone, Args)]
pub struct LoadArgs {
    /// Stop after this many seconds whatever happens.
    #[arg(long, default_value_t = 600.0, value_parser = crate::args::seconds)]
    pub seconds: f64,
}

/// The worker's body: spins until the time limit.
pub fn worker(args: &LoadArgs) {
    let limit = Duration::from_secs_f64(args.seconds.clamp(0.0, 3600.0));
    let start = Instant::now();
    let mut x = 0u64;
    while start.elapsed() < limit {
        for _ in 0..100_000 {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
    }
}

/// A running load process; killed (by its pid) when dropped.
pub struct Load {
    child: Child,
}

impl Load {
    /// Starts a busy loop pinned to `cpu` for at most `seconds`.
    pub fn start(cpu: Option<usize>, seconds: f64) -> Result<Self, String> {
        let program = std::env::current_exe().map_err(|e| e.to_string())?;
        let mut command = Command::new(program);
        command.arg("bench-worker");
        if let Some(cpu) = cpu {
            command.args(["--cpu", &cpu.to_string()]);
        }
        command
            .args(["load", "--seconds", &format!("{seconds:.0}")])
            .stdin(Stdio::null());
        let child = command
            .spawn()
            .map_err(|e| format!("cannot start the load: {e}"))?;
        Ok(Self { child })
    }
}

impl Drop for Load {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
