//! `summary.json` from what the supervisor saw.

use pns_formats::{LatencySummary, ProcessSummary, StateSpan, Summary};
use pns_msgs::Heartbeat;
use pns_supervisor_core::{ProcessHealth, State};

/// Name of a state in summaries.
pub fn state_name(state: State) -> &'static str {
    state.name()
}

/// Latency percentiles of a heartbeat, µs.
pub fn latency(hb: &Heartbeat, count: u64) -> LatencySummary {
    let us = |ns: u64| ns as f64 / 1000.0;
    LatencySummary {
        count,
        p50_us: us(hb.latency_p50_ns),
        p99_us: us(hb.latency_p99_ns),
        p999_us: us(hb.latency_p999_ns),
        max_us: us(hb.latency_max_ns),
    }
}

/// One process's entry.
pub struct ProcessRecord<'a> {
    /// Its health history.
    pub health: &'a ProcessHealth,
    /// Its last heartbeat.
    pub heartbeat: Option<&'a Heartbeat>,
    /// Every pid it ran as.
    pub pids: &'a [u32],
    /// Restarts.
    pub restarts: u32,
    /// Largest lag behind acquisition, samples.
    pub max_lag_samples: u64,
    /// Exit status of its last instance.
    pub exit_code: Option<i32>,
    /// How each instance that did not finish ended.
    pub deaths: &'a [String],
    /// Health samples published while in each state.
    pub state_counts: &'a [(State, u64)],
    /// Supervisor start, ns.
    pub start_ns: u64,
    /// CPU time of all its instances, s (None: never started).
    pub cpu_s: Option<f64>,
    /// Peak resident memory of its largest instance, KiB.
    pub peak_rss_kib: Option<u64>,
}

/// The summary entry of one process.
pub fn process_summary(r: &ProcessRecord<'_>) -> ProcessSummary {
    let hb = r.heartbeat.copied().unwrap_or_default();
    ProcessSummary {
        pid: r.pids.last().copied().unwrap_or(0),
        pids: r.pids.to_vec(),
        restarts: r.restarts,
        exit_code: r.exit_code,
        deaths: r.deaths.to_vec(),
        final_state: state_name(r.health.state()).to_owned(),
        states: r
            .health
            .transitions()
            .iter()
            .map(|t| StateSpan {
                t_s: t.t_ns.saturating_sub(r.start_ns) as f64 * 1e-9,
                state: state_name(t.state).to_owned(),
            })
            .collect(),
        time_in_state_s: State::ALL
            .iter()
            .filter(|s| r.health.time_in(**s) > 0)
            .map(|s| {
                (
                    state_name(*s).to_owned(),
                    r.health.time_in(*s) as f64 * 1e-9,
                )
            })
            .collect(),
        state_counts: r
            .state_counts
            .iter()
            .filter(|(_, n)| *n > 0)
            .map(|(s, n)| (state_name(*s).to_owned(), *n))
            .collect(),
        deadline_misses: hb.deadline_misses,
        max_lag_samples: r.max_lag_samples,
        samples_in: hb.samples_in,
        samples_out: hb.samples_out,
        samples_dropped: hb.samples_dropped,
        latency: latency(&hb, hb.samples_out),
        cpu_s: r.cpu_s,
        peak_rss_kib: r.peak_rss_kib,
    }
}

/// An empty summary with the format set.
pub fn new_summary(source: &str, delivery: &str) -> Summary {
    Summary {
        format: Summary::FORMAT.to_owned(),
        source: source.to_owned(),
        pipeline: "multi-process".to_owned(),
        delivery: delivery.to_owned(),
        ..Summary::default()
    }
}
