//! Real-time placement of the calling thread (CPU affinity, SCHED_FIFO)
//! and CPU-time probes, for the benchmark's processes and threads.
//!
//! Affinity and policy are per thread on Linux; every benchmark process is
//! single-threaded on its data path, so setting them on the calling thread
//! at start places the whole process (threads it spawns later inherit them).

use nix::sched::{CpuSet, sched_setaffinity};
use nix::unistd::Pid;
use thread_priority::{
    RealtimeThreadSchedulePolicy, ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
    set_thread_priority_and_policy, thread_native_id,
};

/// Pins the calling thread to `cpu`.
pub fn pin_current_thread(cpu: usize) -> Result<(), String> {
    let mut set = CpuSet::new();
    set.set(cpu).map_err(|e| format!("CPU {cpu}: {e}"))?;
    // Pid 0 is the calling thread.
    sched_setaffinity(Pid::from_raw(0), &set).map_err(|e| format!("pin to CPU {cpu}: {e}"))
}

/// Gives the calling thread SCHED_FIFO at `priority` (1..=99).
pub fn fifo_current_thread(priority: u8) -> Result<(), String> {
    let value = ThreadPriorityValue::try_from(priority)
        .map_err(|e| format!("SCHED_FIFO priority {priority}: {e}"))?;
    set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    )
    .map_err(|e| format!("SCHED_FIFO priority {priority}: {e:?}"))
}

/// Applies what was asked; returns what could not be done (the caller
/// says so and goes on without it).
pub fn apply(cpu: Option<usize>, fifo: Option<u8>) -> Vec<String> {
    let mut refused = Vec::new();
    if let Some(cpu) = cpu
        && let Err(e) = pin_current_thread(cpu)
    {
        refused.push(e);
    }
    if let Some(priority) = fifo
        && let Err(e) = fifo_current_thread(priority)
    {
        refused.push(e);
    }
    refused
}

/// Checks, on a short-lived thread, whether this process may pin to `cpu`
/// and use SCHED_FIFO at `fifo`; returns (pinning allowed, FIFO allowed,
/// reasons for refusals).
pub fn probe(cpu: Option<usize>, fifo: Option<u8>) -> (bool, bool, Vec<String>) {
    std::thread::spawn(move || {
        let mut reasons = Vec::new();
        let pin = match cpu {
            Some(cpu) => pin_current_thread(cpu).map_err(|e| reasons.push(e)).is_ok(),
            None => false,
        };
        let fifo = match fifo {
            Some(p) => fifo_current_thread(p).map_err(|e| reasons.push(e)).is_ok(),
            None => false,
        };
        (pin, fifo, reasons)
    })
    .join()
    .unwrap_or((false, false, vec!["probe thread failed".to_owned()]))
}

/// CPU time (user + system) a thread has used, ns, from
/// `/proc/<pid>/task/<tid>/schedstat` (exact run time), falling back to
/// `stat` (clock ticks). None when the task is gone.
pub fn task_cpu_ns(pid: u32, tid: u32) -> Option<u64> {
    let base = format!("/proc/{pid}/task/{tid}");
    if let Ok(text) = std::fs::read_to_string(format!("{base}/schedstat"))
        && let Some(ns) = text.split_whitespace().next().and_then(|v| v.parse().ok())
    {
        return Some(ns);
    }
    stat_cpu_ns(&format!("{base}/stat"))
}

/// CPU time of every thread of process `pid`, ns.
pub fn process_cpu_ns(pid: u32) -> Option<u64> {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).ok()?;
    let mut total = 0;
    let mut any = false;
    for task in tasks.flatten() {
        if let Some(tid) = task.file_name().to_str().and_then(|t| t.parse().ok())
            && let Some(ns) = task_cpu_ns(pid, tid)
        {
            total += ns;
            any = true;
        }
    }
    any.then_some(total)
}

/// CPU time of the calling thread, ns.
pub fn current_thread_cpu_ns() -> Option<u64> {
    task_cpu_ns(std::process::id(), current_tid())
}

/// The calling thread's kernel id.
pub fn current_tid() -> u32 {
    u32::try_from(nix::unistd::gettid().as_raw()).unwrap_or(0)
}

fn stat_cpu_ns(path: &str) -> Option<u64> {
    let text = std::fs::read_to_string(path).ok()?;
    // Fields after the parenthesised command name; utime and stime are 14 and 15.
    let rest = text.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: u64 = fields.get(11)?.parse().ok()?;
    let stime: u64 = fields.get(12)?.parse().ok()?;
    // /proc counts in USER_HZ, which Linux fixes at 100 for user space.
    Some((utime + stime) * 10_000_000)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_busy_thread_accumulates_cpu_time() {
        let before = current_thread_cpu_ns().unwrap();
        let mut x = 0u64;
        let start = std::time::Instant::now();
        while start.elapsed() < std::time::Duration::from_millis(30) {
            x = std::hint::black_box(x.wrapping_add(1));
        }
        let after = current_thread_cpu_ns().unwrap();
        assert!(after > before, "{before} -> {after}");
        assert!(process_cpu_ns(std::process::id()).unwrap() >= after - before);
    }
}
