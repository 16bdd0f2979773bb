//! Real-time placement of the calling thread (CPU affinity, SCHED_FIFO)
//! and CPU-time probes, for the benchmark's processes and threads.
//!
//! Affinity and policy are per thread on Linux; every benchmark process is
//! single-threaded on its data path, so setting them on the calling thread
//! at start places the whole process (threads it spawns later inherit them).

use pns_rt::ProcessRt;

/// The `[rt.<process>]` section that places a process at `cpu` with
/// SCHED_FIFO `fifo` (None: the normal scheduler).
pub fn settings(cpu: Option<usize>, fifo: Option<u8>) -> ProcessRt {
    ProcessRt {
        cpus: cpu.into_iter().collect(),
        fifo_priority: fifo.unwrap_or(0),
        lock_memory: false,
    }
}

/// Applies what was asked to the calling thread, as a pipeline process
/// applies its `[rt]` section; returns what could not be done (the caller
/// says so and goes on without it).
pub fn apply(cpu: Option<usize>, fifo: Option<u8>) -> Vec<String> {
    pns_rt::apply("bench", &settings(cpu, fifo))
        .iter()
        .map(ToString::to_string)
        .collect()
}

/// Checks, on a short-lived thread, whether this process may pin to `cpu`
/// and use SCHED_FIFO at `fifo`; returns (pinning allowed, FIFO allowed,
/// reasons for refusals).
pub fn probe(cpu: Option<usize>, fifo: Option<u8>) -> (bool, bool, Vec<String>) {
    std::thread::spawn(move || {
        let mut reasons = Vec::new();
        let mut allowed = |settings: ProcessRt| {
            let refused = pns_rt::apply("bench", &settings);
            reasons.extend(refused.iter().map(ToString::to_string));
            refused.is_empty()
        };
        let pin = cpu.is_some_and(|cpu| allowed(settings(Some(cpu), None)));
        let fifo = fifo.is_some_and(|p| allowed(settings(None, Some(p))));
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

/// Voluntary context switches of a thread (each a sleep that a wake-up
/// ended), from `/proc/<pid>/task/<tid>/status`. None when the task is gone.
pub fn task_wakeups(pid: u32, tid: u32) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/task/{tid}/status")).ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix("voluntary_ctxt_switches:"))
        .and_then(|v| v.trim().parse().ok())
}

/// `per_task` summed over every thread of process `pid`.
fn sum_over_tasks(pid: u32, per_task: fn(u32, u32) -> Option<u64>) -> Option<u64> {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).ok()?;
    let mut total = 0;
    let mut any = false;
    for task in tasks.flatten() {
        if let Some(tid) = task.file_name().to_str().and_then(|t| t.parse().ok())
            && let Some(v) = per_task(pid, tid)
        {
            total += v;
            any = true;
        }
    }
    any.then_some(total)
}

/// CPU time of every thread of process `pid`, ns.
pub fn process_cpu_ns(pid: u32) -> Option<u64> {
    sum_over_tasks(pid, task_cpu_ns)
}

/// Voluntary context switches of every thread of process `pid`.
pub fn process_wakeups(pid: u32) -> Option<u64> {
    sum_over_tasks(pid, task_wakeups)
}

/// CPU time of the calling thread, ns.
pub fn current_thread_cpu_ns() -> Option<u64> {
    task_cpu_ns(std::process::id(), current_tid())
}

/// Voluntary context switches of the calling thread.
pub fn current_thread_wakeups() -> Option<u64> {
    task_wakeups(std::process::id(), current_tid())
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

    #[test]
    fn every_sleep_is_a_wake_up() {
        let before = current_thread_wakeups().unwrap();
        for _ in 0..5 {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        let after = current_thread_wakeups().unwrap();
        assert!(after >= before + 5, "{before} -> {after}");
        assert!(process_wakeups(std::process::id()).unwrap() >= after);
    }
}
