//! The pipeline sleeps between samples: a real-time run of a few seconds
//! costs its processes a small fraction of one core. A process that spins
//! (a WaitSet woken by an undrained event returns at once, forever) would
//! burn a whole core, and under SCHED_FIFO starve every process below it
//! on that core: on the wearable, a hang.
//!
//! Measured as CPU time (user + system) of the terminated, waited-for
//! descendants, from /proc/self/stat: the time the processes consumed, not
//! how long anything took, so a busy machine does not change it much. This
//! test is alone in its binary so that no other test's processes count.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

mod common;

use common::*;
use std::time::{Duration, Instant};

/// CPU seconds of this process's waited-for descendants.
fn children_cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap();
    let fields: Vec<&str> = stat
        .rsplit_once(')')
        .unwrap()
        .1
        .split_whitespace()
        .collect();
    // cutime and cstime: fields 16 and 17 of proc(5), 14 and 15 after the name.
    let ticks: f64 = fields[13].parse::<f64>().unwrap() + fields[14].parse::<f64>().unwrap();
    let hz = nix::unistd::sysconf(nix::unistd::SysconfVar::CLK_TCK)
        .unwrap()
        .unwrap() as f64;
    ticks / hz
}

#[test]
fn pipeline_processes_sleep_between_samples_instead_of_spinning() {
    let sb = Sandbox::new("idlecpu");
    let out = sb.path("run");
    let before = children_cpu_s();
    let start = Instant::now();
    let result = sb.run(
        &[
            "run",
            "--source",
            "sim:stadium",
            "--duration",
            "4",
            "--out",
            out.to_str().unwrap(),
        ],
        Duration::from_secs(60),
    );
    let wall = start.elapsed().as_secs_f64();
    assert_success(&result);
    let cpu = children_cpu_s() - before;
    eprintln!("4 processes, {wall:.2} s of a real-time run: {cpu:.2} s of CPU");
    // Measured: ~0.3 s; one process spinning makes it 2.5 s or more.
    assert!(
        cpu < 0.25 * wall,
        "the pipeline used {cpu:.2} s of CPU in {wall:.2} s: something spins"
    );
    sb.assert_clean();
}
