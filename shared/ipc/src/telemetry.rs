//! What a process tells the supervisor about itself: counters and the
//! end-to-end latency of what it publishes (origin acquisition stamp →
//! its own publish stamp), as a histogram filled without allocating.

use hdrhistogram::Histogram;
use pns_msgs::{Header, Heartbeat};

/// Latencies above this are clamped into the top bucket.
const MAX_TRACKED_NS: u64 = 60_000_000_000;
/// The same for the parts of a hop.
const MAX_SHORT_NS: u64 = 1_000_000_000;

/// Latency percentiles, ns.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Percentiles {
    /// Samples recorded.
    pub count: u64,
    /// Median.
    pub p50_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p999_ns: u64,
    /// Largest.
    pub max_ns: u64,
}

/// A latency histogram (1 ns .. 60 s, 3 significant digits; a short one:
/// 1 ns .. 1 s, 2 digits).
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    histogram: Option<Histogram<u64>>,
    max_ns: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyHistogram {
    /// An empty histogram; all memory is allocated here, none when recording.
    pub fn new() -> Self {
        Self {
            histogram: Histogram::new_with_bounds(1, MAX_TRACKED_NS, 3).ok(),
            max_ns: MAX_TRACKED_NS,
        }
    }

    /// A histogram for the parts of a hop (up to 1 s, 1 %), a tenth of the
    /// memory of [`LatencyHistogram::new`]'s.
    pub fn short() -> Self {
        Self {
            histogram: Histogram::new_with_bounds(1, MAX_SHORT_NS, 2).ok(),
            max_ns: MAX_SHORT_NS,
        }
    }

    /// Records one latency.
    pub fn record(&mut self, latency_ns: u64) {
        if let Some(h) = self.histogram.as_mut() {
            h.saturating_record(latency_ns.clamp(1, self.max_ns));
        }
    }

    /// Percentiles so far.
    pub fn percentiles(&self) -> Percentiles {
        match &self.histogram {
            Some(h) if !h.is_empty() => Percentiles {
                count: h.len(),
                p50_ns: h.value_at_quantile(0.5),
                p99_ns: h.value_at_quantile(0.99),
                p999_ns: h.value_at_quantile(0.999),
                max_ns: h.max(),
            },
            _ => Percentiles::default(),
        }
    }

    /// The largest latency recorded (constant time).
    pub fn max_ns(&self) -> u64 {
        self.histogram
            .as_ref()
            .map_or(0, |h| if h.is_empty() { 0 } else { h.max() })
    }

    /// Forgets everything recorded.
    pub fn reset(&mut self) {
        if let Some(h) = self.histogram.as_mut() {
            h.reset();
        }
    }
}

/// Where a stage's time goes on the hop into it (see
/// [`pns_msgs::HopBreakdown`]). Only a sample that woke the stage is
/// timed: one published after the stage took its previous one.
#[derive(Debug, Clone)]
struct HopTimer {
    wait: LatencyHistogram,
    receive: LatencyHistogram,
    compute: LatencyHistogram,
    notify: LatencyHistogram,
    /// When the stage's last wait returned.
    woke_ns: u64,
    /// When it took its last input sample.
    last_arrival_ns: u64,
    /// The timed sample in hand, until its output is published.
    in_hand_ns: Option<u64>,
}

impl Default for HopTimer {
    fn default() -> Self {
        Self {
            wait: LatencyHistogram::short(),
            receive: LatencyHistogram::short(),
            compute: LatencyHistogram::short(),
            notify: LatencyHistogram::short(),
            woke_ns: 0,
            last_arrival_ns: 0,
            in_hand_ns: None,
        }
    }
}

impl HopTimer {
    fn arrived(&mut self, header: &Header) {
        let now = crate::clock::monotonic_ns();
        let published = header.publish_ns;
        let woke_for_it = published != 0 && published > self.last_arrival_ns;
        self.last_arrival_ns = now;
        if !woke_for_it {
            return;
        }
        // A stage that blocks in its receive (sockets, channels) woke when
        // the receive returned: its wait stamp is older than the sample.
        let awake = if self.woke_ns >= published {
            self.woke_ns
        } else {
            now
        };
        self.wait.record(awake.saturating_sub(published));
        self.receive.record(now.saturating_sub(awake));
        self.in_hand_ns = Some(now);
    }

    fn published(&mut self, header: &Header) {
        if let Some(in_hand) = self.in_hand_ns.take() {
            self.compute
                .record(header.publish_ns.saturating_sub(in_hand));
        }
    }

    fn breakdown(&self) -> pns_msgs::HopBreakdown {
        let (wait, receive, compute, notify) = (
            self.wait.percentiles(),
            self.receive.percentiles(),
            self.compute.percentiles(),
            self.notify.percentiles(),
        );
        let ns = |v: u64| u32::try_from(v).unwrap_or(u32::MAX);
        pns_msgs::HopBreakdown {
            wait_p50_ns: ns(wait.p50_ns),
            wait_p99_ns: ns(wait.p99_ns),
            receive_p50_ns: ns(receive.p50_ns),
            receive_p99_ns: ns(receive.p99_ns),
            compute_p50_ns: ns(compute.p50_ns),
            compute_p99_ns: ns(compute.p99_ns),
            notify_p50_ns: ns(notify.p50_ns),
            notify_p99_ns: ns(notify.p99_ns),
        }
    }
}

/// Counters of one process, turned into heartbeats.
#[derive(Debug, Clone)]
pub struct ProcessStats {
    process: u32,
    pid: u32,
    /// Main-loop iterations.
    pub loop_count: u64,
    /// Input samples taken.
    pub samples_in: u64,
    /// Samples published.
    pub samples_out: u64,
    /// Samples lost or undeliverable.
    pub samples_dropped: u64,
    /// Input rows rejected (acquisition).
    pub rows_rejected: u64,
    /// Bad optional fields of good input rows, read as missing (acquisition).
    pub fields_ignored: u64,
    /// Sensor time of the last input.
    pub last_sensor_time_ns: u64,
    /// Input deadline misses (paced runs).
    pub deadline_misses: u64,
    /// Sequence number of the last sample taken from the main input.
    pub last_input_seq: u64,
    /// What a restart would resume from (heading fusion fills it).
    pub resume: pns_msgs::ResumeState,
    /// The compass calibration of the last output (heading fusion fills it).
    pub calibration: pns_msgs::CalibrationReport,
    latency: LatencyHistogram,
    /// Percentiles as of the last refresh (computing them walks the
    /// histogram, too costly for every heartbeat).
    percentiles: Percentiles,
    percentiles_at_count: u64,
    window_max_ns: u64,
    hop: HopTimer,
    breakdown: pns_msgs::HopBreakdown,
}

/// Percentiles in heartbeats are refreshed after this many new samples
/// (and on every state other than running).
const PERCENTILE_REFRESH_SAMPLES: u64 = 1000;

impl ProcessStats {
    /// Counters for `process` (a `pns_msgs::process` value) running as `pid`.
    pub fn new(process: u32, pid: u32) -> Self {
        Self {
            process,
            pid,
            loop_count: 0,
            samples_in: 0,
            samples_out: 0,
            samples_dropped: 0,
            rows_rejected: 0,
            fields_ignored: 0,
            last_sensor_time_ns: 0,
            deadline_misses: 0,
            last_input_seq: 0,
            resume: pns_msgs::ResumeState::default(),
            calibration: pns_msgs::CalibrationReport::default(),
            latency: LatencyHistogram::new(),
            percentiles: Percentiles::default(),
            percentiles_at_count: 0,
            window_max_ns: 0,
            hop: HopTimer::default(),
            breakdown: pns_msgs::HopBreakdown::default(),
        }
    }

    /// The stage's wait returned (the drive loop calls it).
    pub fn woke(&mut self) {
        self.hop.woke_ns = crate::clock::monotonic_ns();
    }

    /// The stage took a sample of its main input (the one its latency runs
    /// through): if the sample woke it, its wait and receive are timed, and
    /// the compute up to the next publish.
    pub fn arrived(&mut self, header: &Header) {
        self.hop.arrived(header);
    }

    /// The stage's wake-up calls after a publish began at `started_ns`.
    pub fn notified(&mut self, started_ns: u64) {
        self.hop
            .notify
            .record(crate::clock::monotonic_ns().saturating_sub(started_ns));
    }

    /// Where the stage's time went on the hop into it, so far.
    pub fn breakdown(&self) -> pns_msgs::HopBreakdown {
        self.hop.breakdown()
    }

    /// Records a published sample: its end-to-end latency and the output count.
    pub fn published(&mut self, header: &Header) {
        self.samples_out += 1;
        self.hop.published(header);
        if header.origin_ns != 0 && header.publish_ns >= header.origin_ns {
            let latency = header.publish_ns - header.origin_ns;
            self.latency.record(latency);
            self.window_max_ns = self.window_max_ns.max(latency);
        }
    }

    /// Latency percentiles over the run.
    pub fn latency(&self) -> Percentiles {
        self.latency.percentiles()
    }

    /// A heartbeat with the counters so far; starts a new latency window.
    /// The run's percentiles are refreshed every
    /// `PERCENTILE_REFRESH_SAMPLES` samples, and always when the process is
    /// not simply running (its last heartbeats carry the exact figures).
    pub fn heartbeat(&mut self, state: u32) -> Heartbeat {
        let stale = self.samples_out >= self.percentiles_at_count + PERCENTILE_REFRESH_SAMPLES
            || (self.percentiles.count == 0 && self.samples_out > 0);
        if state != pns_msgs::run_state::RUNNING || stale {
            self.percentiles = self.latency.percentiles();
            self.percentiles_at_count = self.samples_out;
            self.breakdown = self.hop.breakdown();
        }
        let p = Percentiles {
            // The largest is kept as it goes: always current.
            max_ns: self.latency.max_ns(),
            ..self.percentiles
        };
        let hb = Heartbeat {
            header: Header {
                sensor_time_ns: self.last_sensor_time_ns,
                ..Header::default()
            },
            process: self.process,
            pid: self.pid,
            state,
            fields_ignored: u32::try_from(self.fields_ignored).unwrap_or(u32::MAX),
            loop_count: self.loop_count,
            samples_in: self.samples_in,
            samples_out: self.samples_out,
            samples_dropped: self.samples_dropped,
            rows_rejected: self.rows_rejected,
            deadline_misses: self.deadline_misses,
            last_input_seq: self.last_input_seq,
            latency_p50_ns: p.p50_ns,
            latency_p99_ns: p.p99_ns,
            latency_p999_ns: p.p999_ns,
            latency_max_ns: p.max_ns,
            latency_window_max_ns: self.window_max_ns,
            resume: self.resume,
            calibration: self.calibration,
            breakdown: self.breakdown,
        };
        self.window_max_ns = 0;
        hb
    }
}

/// A process's heartbeat publisher, beating at a fixed period.
pub struct Heartbeats<S: iceoryx2::service::Service> {
    publisher: crate::Publisher<S, Heartbeat>,
    period_ns: u64,
    next_ns: u64,
}

impl<S: iceoryx2::service::Service> Heartbeats<S> {
    /// Heartbeats every `period` on `service`.
    pub fn new(
        service: &crate::TopicService<S, Heartbeat>,
        period: std::time::Duration,
    ) -> Result<Self, crate::IpcError> {
        Ok(Self {
            publisher: service.publisher()?,
            period_ns: u64::try_from(period.as_nanos()).unwrap_or(u64::MAX),
            next_ns: 0,
        })
    }

    /// The heartbeat period.
    pub fn period(&self) -> std::time::Duration {
        std::time::Duration::from_nanos(self.period_ns)
    }

    /// Beats now. Heartbeats wake nobody: the supervisor reads them on its
    /// own tick, so beating every sensor period costs no extra wake-ups.
    pub fn beat(&mut self, stats: &mut ProcessStats, state: u32) {
        let now = crate::clock::monotonic_ns();
        let mut hb = stats.heartbeat(state);
        hb.header.origin_ns = now;
        // A heartbeat that cannot be sent is itself the symptom the
        // supervisor watches for; nothing else to do here.
        let _ = self.publisher.publish_quiet(hb);
        self.next_ns = now.saturating_add(self.period_ns);
    }

    /// The longest a stage fed every period may sleep without input: until
    /// a quarter period after the next beat is due. A sample due at the
    /// same moment arrives a little early or late; sleeping to exactly the
    /// due time, the stage woke twice a period on every late one (for the
    /// beat, then for the sample). The beat is at most a quarter period
    /// late when the input stops; stalls are judged on several periods.
    pub fn until_overdue(&self) -> std::time::Duration {
        let overdue = self.next_ns.saturating_add(self.period_ns / 4);
        std::time::Duration::from_nanos(overdue.saturating_sub(crate::clock::monotonic_ns()))
    }

    /// Beats if (nearly) a period has passed since the last beat: a process
    /// woken once per period beats on every wake-up even when the wake-up
    /// comes a little early, so its beats stay one period apart.
    pub fn beat_if_due(&mut self, stats: &mut ProcessStats, state: u32) {
        let slack = self.period_ns / 8;
        if crate::clock::monotonic_ns().saturating_add(slack) >= self.next_ns {
            self.beat(stats, state);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_follow_the_recorded_latencies() {
        let mut h = LatencyHistogram::new();
        for us in 1..=1000u64 {
            h.record(us * 1000);
        }
        let p = h.percentiles();
        assert_eq!(p.count, 1000);
        // 3 significant digits: within 0.1 %.
        assert!((p.p50_ns as f64 - 500_000.0).abs() < 1_000.0, "{p:?}");
        assert!((p.p99_ns as f64 - 990_000.0).abs() < 1_000.0, "{p:?}");
        assert!((p.max_ns as f64 - 1_000_000.0).abs() < 1_000.0, "{p:?}");
    }

    #[test]
    fn heartbeat_window_max_resets_but_run_max_stays() {
        let mut stats = ProcessStats::new(pns_msgs::process::HEADING, 42);
        let h = |origin: u64, publish: u64| Header {
            origin_ns: origin,
            publish_ns: publish,
            ..Header::default()
        };
        stats.published(&h(1_000, 51_000));
        let first = stats.heartbeat(pns_msgs::run_state::RUNNING);
        assert_eq!(first.samples_out, 1);
        assert!(first.latency_window_max_ns >= 50_000);
        stats.published(&h(1_000, 11_000));
        let second = stats.heartbeat(pns_msgs::run_state::RUNNING);
        assert!(second.latency_window_max_ns < 20_000);
        assert!(second.latency_max_ns >= 50_000 - 50);
        assert_eq!(second.pid, 42);
    }

    #[test]
    fn heartbeats_carry_the_last_calibration_report() {
        let mut stats = ProcessStats::new(pns_msgs::process::HEADING, 42);
        assert_eq!(
            stats.heartbeat(pns_msgs::run_state::STARTING).calibration,
            pns_msgs::CalibrationReport::default()
        );
        stats.calibration = pns_msgs::CalibrationReport {
            state: pns_msgs::calibration_state::CALIBRATED,
            source: pns_msgs::calibration_source::TURN,
            samples: 5,
            ..pns_msgs::CalibrationReport::default()
        };
        let hb = stats.heartbeat(pns_msgs::run_state::FINISHED);
        assert_eq!(hb.calibration, stats.calibration);
    }

    #[test]
    fn the_hop_is_timed_for_the_sample_that_woke_the_stage_only() {
        let mut stats = ProcessStats::new(pns_msgs::process::HEADING, 1);
        let published = |ns: u64| Header {
            origin_ns: ns,
            publish_ns: ns,
            ..Header::default()
        };
        let now = crate::clock::monotonic_ns;
        // Published, then the stage woke: its wait ends at the wake-up.
        let first = published(now());
        std::thread::sleep(std::time::Duration::from_millis(2));
        stats.woke();
        std::thread::sleep(std::time::Duration::from_millis(1));
        stats.arrived(&first);
        // Queued behind it: not timed.
        stats.arrived(&published(first.publish_ns + 1));
        stats.published(&published(now()));
        let b = stats.breakdown();
        assert!((2_000_000..20_000_000).contains(&b.wait_p50_ns), "{b:?}");
        assert!((1_000_000..10_000_000).contains(&b.receive_p50_ns), "{b:?}");
        assert!(b.compute_p50_ns < 1_000_000, "{b:?}");
        assert_eq!(stats.hop.wait.percentiles().count, 1);
        // A stage blocking in its receive woke before the sample existed:
        // its wait ends when the receive returns.
        stats.woke();
        std::thread::sleep(std::time::Duration::from_millis(1));
        let blocked = published(now());
        std::thread::sleep(std::time::Duration::from_millis(3));
        stats.arrived(&blocked);
        assert_eq!(stats.hop.wait.percentiles().count, 2);
        assert!(stats.hop.wait.percentiles().max_ns >= 3_000_000);
        assert!(stats.hop.receive.percentiles().p50_ns < 1_000_000);
    }

    #[test]
    fn samples_without_origin_are_not_timed() {
        let mut stats = ProcessStats::new(0, 1);
        stats.published(&Header::default());
        assert_eq!(stats.samples_out, 1);
        assert_eq!(stats.latency().count, 0);
    }
}
