//! Real-time settings of one PNS process (`[rt]` in `pns.toml`), applied
//! once at start-up: CPU affinity, a SCHED_FIFO priority and `mlockall`.
//!
//! They are applied on the main thread before any other thread or IPC port
//! exists, so that everything created later inherits them (threads inherit
//! the scheduling policy and affinity of the thread that creates them;
//! `MCL_FUTURE` covers every later mapping, iceoryx2's shared memory
//! included).
//!
//! A setting the kernel refuses — most often a missing permission (EPERM) —
//! becomes an [`RtError`] naming the setting (`rt.acquisition.fifo_priority`),
//! its value, the kernel's reason and what would grant it. Whether that
//! stops the process is the configuration's choice (`rt.required`).
//!
//! The defaults change nothing: no pinning, the normal scheduler, no locking.

use nix::errno::Errno;
use nix::sched::{CpuSet, sched_getaffinity, sched_setaffinity};
use nix::sys::mman::{MlockAllFlags, mlockall};
use nix::unistd::Pid;
use serde::{Deserialize, Serialize};
use thread_priority::{
    NormalThreadSchedulePolicy, RealtimeThreadSchedulePolicy, ThreadPriority,
    ThreadPriorityOsValue, ThreadPriorityValue, ThreadSchedulePolicy,
};

/// Highest SCHED_FIFO priority Linux accepts.
pub const MAX_FIFO_PRIORITY: u8 = 99;

/// The real-time settings of one process.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[derive(documented::DocumentedFields)]
pub struct ProcessRt {
    /// CPUs the process may run on (e.g. `[1]`); empty: keep the affinity it
    /// was started with (the supervisor's, or a `taskset` around `pns`).
    pub cpus: Vec<usize>,
    /// SCHED_FIFO priority, 1..99; 0: the normal time-sharing scheduler
    /// (a real-time policy inherited from the parent is reset).
    pub fifo_priority: u8,
    /// Lock all current and future memory (`mlockall`), so that no page
    /// fault stalls the sample loop.
    pub lock_memory: bool,
}

impl ProcessRt {
    /// True when applying these settings changes nothing.
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// Checks the values; `process` names the section in the message.
    pub fn validate(&self, process: &str) -> Result<(), String> {
        if self.fifo_priority > MAX_FIFO_PRIORITY {
            return Err(format!(
                "rt.{process}.fifo_priority = {} is above {MAX_FIFO_PRIORITY}",
                self.fifo_priority
            ));
        }
        let limit = CpuSet::count();
        if let Some(cpu) = self.cpus.iter().find(|c| **c >= limit) {
            return Err(format!(
                "rt.{process}.cpus: CPU {cpu} is beyond the {limit} a CPU set can hold"
            ));
        }
        Ok(())
    }
}

/// `[rt]`: real-time settings per process.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[derive(documented::DocumentedFields)]
pub struct RtSettings {
    /// A setting that cannot be applied (missing permission, no such CPU)
    /// stops the process with an error; false: a warning, and it runs without.
    pub required: bool,
    /// `pns run`, the supervisor.
    pub supervisor: ProcessRt,
    /// The acquisition process (sensor reading: the one that most needs it).
    pub acquisition: ProcessRt,
    /// The heading-fusion process.
    pub heading: ProcessRt,
    /// The navigation process.
    pub navigation: ProcessRt,
}

impl RtSettings {
    /// The settings of `process` (`supervisor`, `acquisition`, `heading`,
    /// `navigation`); None for another name.
    pub fn for_process(&self, process: &str) -> Option<&ProcessRt> {
        match process {
            "supervisor" => Some(&self.supervisor),
            "acquisition" => Some(&self.acquisition),
            "heading" => Some(&self.heading),
            "navigation" => Some(&self.navigation),
            _ => None,
        }
    }

    /// Checks every process's values.
    pub fn validate(&self) -> Result<(), String> {
        self.supervisor.validate("supervisor")?;
        self.acquisition.validate("acquisition")?;
        self.heading.validate("heading")?;
        self.navigation.validate("navigation")
    }
}

/// Which setting an error is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Setting {
    /// `cpus`.
    Cpus,
    /// `fifo_priority`.
    FifoPriority,
    /// `lock_memory`.
    LockMemory,
}

impl Setting {
    /// The key in `[rt.<process>]`.
    pub fn key(self) -> &'static str {
        match self {
            Setting::Cpus => "cpus",
            Setting::FifoPriority => "fifo_priority",
            Setting::LockMemory => "lock_memory",
        }
    }
}

/// A real-time setting the kernel refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("rt.{process}.{} = {value}: {}: {} ({}){}", setting.key(), self.action(), errno, errno.desc(), self.hint())]
pub struct RtError {
    /// The process whose section it is.
    pub process: String,
    /// Which setting.
    pub setting: Setting,
    /// Its value, as written in the configuration.
    pub value: String,
    /// The kernel's reason.
    pub errno: Errno,
}

impl RtError {
    fn action(&self) -> &'static str {
        match self.setting {
            Setting::Cpus => "cannot pin the process to these CPUs",
            Setting::FifoPriority => "cannot switch to SCHED_FIFO",
            Setting::LockMemory => "cannot lock memory (mlockall)",
        }
    }

    /// What would grant the setting, when the reason is known.
    pub fn hint(&self) -> String {
        match (self.setting, self.errno) {
            (Setting::FifoPriority, Errno::EPERM) => format!(
                "; needs CAP_SYS_NICE or RLIMIT_RTPRIO >= {} (systemd: LimitRTPRIO={} or AmbientCapabilities=CAP_SYS_NICE)",
                self.value, self.value
            ),
            (Setting::LockMemory, Errno::EPERM | Errno::ENOMEM | Errno::EAGAIN) => {
                "; needs CAP_IPC_LOCK or a large enough RLIMIT_MEMLOCK (systemd: LimitMEMLOCK=infinity)"
                    .to_owned()
            }
            (Setting::Cpus, Errno::EINVAL) => format!(
                "; no such CPU is online here (online: {})",
                online_cpus().map_or_else(|| "unknown".to_owned(), |c| format!("{c:?}"))
            ),
            (Setting::Cpus, Errno::EPERM) => {
                "; the process may not change its affinity (a cpuset cgroup or missing CAP_SYS_NICE)"
                    .to_owned()
            }
            _ => String::new(),
        }
    }
}

/// The CPUs the calling thread may run on now.
pub fn current_cpus() -> Option<Vec<usize>> {
    let set = sched_getaffinity(Pid::from_raw(0)).ok()?;
    Some(
        (0..CpuSet::count())
            .filter(|c| set.is_set(*c).unwrap_or(false))
            .collect(),
    )
}

fn online_cpus() -> Option<Vec<usize>> {
    let text = std::fs::read_to_string("/sys/devices/system/cpu/online").ok()?;
    let mut cpus = Vec::new();
    for part in text.trim().split(',') {
        match part.split_once('-') {
            Some((a, b)) => cpus.extend(a.parse::<usize>().ok()?..=b.parse::<usize>().ok()?),
            None => cpus.push(part.parse().ok()?),
        }
    }
    Some(cpus)
}

/// The calling thread's SCHED_FIFO priority, or None under another policy.
pub fn current_fifo_priority() -> Option<u8> {
    let (policy, params) =
        thread_priority::unix::thread_schedule_policy_param(thread_priority::thread_native_id())
            .ok()?;
    match policy {
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo) => {
            u8::try_from(params.sched_priority).ok()
        }
        _ => None,
    }
}

fn errno_of(e: &thread_priority::Error) -> Errno {
    match e {
        thread_priority::Error::OS(code) => Errno::from_raw(*code),
        _ => Errno::EINVAL,
    }
}

fn set_affinity(cpus: &[usize]) -> Result<(), Errno> {
    let mut set = CpuSet::new();
    for cpu in cpus {
        set.set(*cpu)?;
    }
    sched_setaffinity(Pid::from_raw(0), &set)
}

fn set_fifo(priority: u8) -> Result<(), Errno> {
    let id = thread_priority::thread_native_id();
    if priority == 0 {
        // Reset a real-time policy inherited from the parent; leave a normal one alone.
        if current_fifo_priority().is_none()
            && !matches!(
                thread_priority::unix::thread_schedule_policy(),
                Ok(ThreadSchedulePolicy::Realtime(_))
            )
        {
            return Ok(());
        }
        return thread_priority::unix::set_thread_priority_and_policy(
            id,
            ThreadPriority::Os(ThreadPriorityOsValue::default()),
            ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Other),
        )
        .map_err(|e| errno_of(&e));
    }
    let value = ThreadPriorityValue::try_from(priority).map_err(|_| Errno::EINVAL)?;
    thread_priority::unix::set_thread_priority_and_policy(
        id,
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    )
    .map_err(|e| errno_of(&e))
}

/// Applies `settings` to the calling thread (and, for memory, the process);
/// returns every setting the kernel refused, in the order tried: CPUs,
/// memory, priority.
pub fn apply(process: &str, settings: &ProcessRt) -> Vec<RtError> {
    let mut failures = Vec::new();
    let mut fail = |setting: Setting, value: String, errno: Errno| {
        failures.push(RtError {
            process: process.to_owned(),
            setting,
            value,
            errno,
        });
    };
    if !settings.cpus.is_empty()
        && let Err(errno) = set_affinity(&settings.cpus)
    {
        fail(Setting::Cpus, format!("{:?}", settings.cpus), errno);
    }
    if settings.lock_memory
        && let Err(errno) = mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE)
    {
        fail(Setting::LockMemory, "true".to_owned(), errno);
    }
    if let Err(errno) = set_fifo(settings.fifo_priority) {
        fail(
            Setting::FifoPriority,
            settings.fifo_priority.to_string(),
            errno,
        );
    }
    failures
}

/// Applies `process`'s settings at start-up. With `required`, the first
/// refused setting is returned as an error (the process should stop);
/// otherwise each is logged as a warning and the process goes on without it.
pub fn apply_at_start(process: &str, settings: &ProcessRt, required: bool) -> Result<(), RtError> {
    let failures = apply(process, settings);
    if required && let Some(first) = failures.first() {
        return Err(first.clone());
    }
    for failure in &failures {
        tracing::warn!("{failure}; going on without it (rt.required = false)");
    }
    if !settings.is_default() && failures.is_empty() {
        tracing::info!(
            process,
            cpus = ?settings.cpus,
            fifo_priority = settings.fifo_priority,
            lock_memory = settings.lock_memory,
            "real-time settings applied"
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    #[test]
    fn defaults_change_nothing() {
        let s = RtSettings::default();
        assert!(s.supervisor.is_default() && s.acquisition.is_default());
        // Applying the defaults on a normal thread makes no call that can fail.
        let before = (current_cpus(), current_fifo_priority());
        assert!(apply("acquisition", &ProcessRt::default()).is_empty());
        assert_eq!(before, (current_cpus(), current_fifo_priority()));
    }

    #[test]
    fn a_priority_above_99_is_refused_by_validation() {
        let s = ProcessRt {
            fifo_priority: 120,
            ..ProcessRt::default()
        };
        let err = s.validate("heading").unwrap_err();
        assert!(err.contains("rt.heading.fifo_priority"), "{err}");
    }

    #[test]
    fn permission_errors_say_what_would_grant_them() {
        let e = RtError {
            process: "acquisition".to_owned(),
            setting: Setting::FifoPriority,
            value: "50".to_owned(),
            errno: Errno::EPERM,
        };
        let text = e.to_string();
        assert!(
            text.starts_with(
                "rt.acquisition.fifo_priority = 50: cannot switch to SCHED_FIFO: EPERM"
            ),
            "{text}"
        );
        assert!(text.contains("LimitRTPRIO=50"), "{text}");
        let e = RtError {
            setting: Setting::LockMemory,
            value: "true".to_owned(),
            errno: Errno::ENOMEM,
            ..e
        };
        assert!(e.to_string().contains("LimitMEMLOCK=infinity"), "{e}");
    }

    #[test]
    fn pinning_to_a_cpu_that_is_not_there_names_the_setting() {
        // Run in a thread of its own: affinity is per thread.
        let failures = std::thread::spawn(|| {
            apply(
                "navigation",
                &ProcessRt {
                    cpus: vec![CpuSet::count() - 1],
                    ..ProcessRt::default()
                },
            )
        })
        .join()
        .unwrap();
        assert_eq!(failures.len(), 1, "{failures:?}");
        assert_eq!(failures[0].setting, Setting::Cpus);
        assert_eq!(failures[0].errno, Errno::EINVAL);
        assert!(
            failures[0]
                .to_string()
                .starts_with("rt.navigation.cpus = ["),
            "{}",
            failures[0]
        );
    }

    #[test]
    fn pinning_to_cpu_0_sticks_to_the_thread() {
        let cpus = std::thread::spawn(|| {
            let failures = apply(
                "acquisition",
                &ProcessRt {
                    cpus: vec![0],
                    ..ProcessRt::default()
                },
            );
            assert!(failures.is_empty(), "{failures:?}");
            current_cpus()
        })
        .join()
        .unwrap();
        assert_eq!(cpus, Some(vec![0]));
    }

    #[test]
    fn fifo_priority_is_set_or_refused_with_eperm() {
        let (failures, priority, after_reset) = std::thread::spawn(|| {
            let failures = apply(
                "acquisition",
                &ProcessRt {
                    fifo_priority: 5,
                    ..ProcessRt::default()
                },
            );
            let priority = current_fifo_priority();
            // Priority 0 resets the real-time policy (what a child does with an inherited one).
            let reset = apply("acquisition", &ProcessRt::default());
            assert!(reset.is_empty(), "{reset:?}");
            (failures, priority, current_fifo_priority())
        })
        .join()
        .unwrap();
        match failures.first() {
            None => assert_eq!(priority, Some(5)),
            Some(e) => {
                // Without CAP_SYS_NICE: the honest outcome is the named error.
                eprintln!("SCHED_FIFO not permitted here, checked the error instead: {e}");
                assert_eq!(e.errno, Errno::EPERM);
                assert_eq!(priority, None);
            }
        }
        assert_eq!(after_reset, None);
    }

    #[test]
    fn the_section_reads_from_toml() {
        let s: RtSettings = toml::from_str(
            "required = true\n[acquisition]\ncpus = [1]\nfifo_priority = 40\nlock_memory = true\n",
        )
        .unwrap();
        assert!(s.required);
        assert_eq!(s.for_process("acquisition").unwrap().cpus, vec![1]);
        assert_eq!(s.for_process("heading"), Some(&ProcessRt::default()));
        assert!(toml::from_str::<RtSettings>("[heading]\nprio = 3\n").is_err());
    }
}
