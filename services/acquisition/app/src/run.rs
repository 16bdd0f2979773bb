//! The acquisition process: the stage wired to iceoryx2, paced to the
//! chosen speed (live sensors pace themselves), started when the
//! supervisor says the pipeline is ready.

use crate::source::SourceSpec;
use crate::stage::{AcquisitionError, AcquisitionStage, Pull, SourceRow};
use pns_config::PnsConfig;
use pns_ipc::clock::monotonic_ns;
use pns_ipc::telemetry::{Heartbeats, ProcessStats};
use pns_ipc::{Domain, IpcError, Publisher, Service, Subscriber, WaitSet, WaitSetBuilder, idle};
use pns_msgs::{
    Baro, FLAG_END_OF_STREAM, Gnss, Health, Heartbeat, Imu, Message, Session, process, run_state,
    system_flags,
};
use std::time::Duration;

/// How fast a source is replayed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    /// Sensor time runs this many times faster than wall time (1 = real time).
    Factor(f64),
    /// As fast as the pipeline takes it.
    Max,
}

impl Speed {
    /// Parses `realtime`, `Nx` (e.g. `4x`, `0.5x`) or `max`.
    pub fn parse(text: &str) -> Result<Self, String> {
        match text {
            "realtime" => Ok(Speed::Factor(1.0)),
            "max" => Ok(Speed::Max),
            _ => text
                .strip_suffix('x')
                .and_then(|n| n.parse::<f64>().ok())
                .filter(|f| f.is_finite() && *f > 0.0)
                .map(Speed::Factor)
                .ok_or_else(|| format!("--speed {text:?}: expected realtime, Nx (e.g. 4x) or max")),
        }
    }
}

/// What the acquisition process is asked to do.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    /// The source.
    pub source: SourceSpec,
    /// Pacing.
    pub speed: Speed,
    /// Stop after this much sensor time, s.
    pub duration_s: Option<f64>,
    /// Wait for the supervisor's `PIPELINE_READY` before streaming, and
    /// after the end of stream until heading fusion finished.
    pub supervised: bool,
    /// Where to list rejected rows (`rejected-rows.txt`).
    pub out_dir: Option<std::path::PathBuf>,
    /// A restart: the predecessor published everything up to this sensor
    /// time, ns; carry on after it.
    pub resume_after_ns: Option<u64>,
}

/// Why the process stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// IPC set-up failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// The source failed.
    #[error(transparent)]
    Source(#[from] AcquisitionError),
}

struct Ports<S: Service> {
    session: Publisher<S, Session>,
    imu: Publisher<S, Imu>,
    baro: Publisher<S, Baro>,
    gnss: Publisher<S, Gnss>,
    heartbeats: Heartbeats<S>,
    stats: ProcessStats,
}

impl<S: Service> Ports<S> {
    fn publish<M: Message>(publisher: &mut Publisher<S, M>, stats: &mut ProcessStats, sample: M) {
        match publisher.publish(sample) {
            Ok(sent) => stats.published(sent.header()),
            Err(_) => stats.samples_dropped += 1,
        }
    }

    fn publish_row(&mut self, row: &SourceRow) {
        let origin = monotonic_ns();
        let stamp = |mut m: pns_msgs::Header| {
            m.origin_ns = origin;
            m
        };
        if let Some(mut baro) = row.baro {
            baro.header = stamp(baro.header);
            Self::publish(&mut self.baro, &mut self.stats, baro);
        }
        if let Some(mut gnss) = row.gnss {
            gnss.header = stamp(gnss.header);
            Self::publish(&mut self.gnss, &mut self.stats, gnss);
        }
        let mut imu = row.imu;
        imu.header = stamp(imu.header);
        Self::publish(&mut self.imu, &mut self.stats, imu);
        self.stats.samples_in += 1;
        self.stats.last_sensor_time_ns = row.t_ns;
    }

    fn publish_end_of_stream(&mut self, t_ns: u64) {
        let header = pns_msgs::Header {
            sensor_time_ns: t_ns,
            origin_ns: monotonic_ns(),
            flags: FLAG_END_OF_STREAM,
            ..pns_msgs::Header::default()
        };
        Self::publish(
            &mut self.baro,
            &mut self.stats,
            Baro {
                header,
                ..Baro::default()
            },
        );
        Self::publish(
            &mut self.gnss,
            &mut self.stats,
            Gnss {
                header,
                ..Gnss::default()
            },
        );
        Self::publish(
            &mut self.imu,
            &mut self.stats,
            Imu {
                header,
                ..Imu::default()
            },
        );
    }

    /// Beats if due; then also hands the session to readers that connected
    /// since (a restarted stage, a tool attached mid-run).
    fn beat_if_due(&mut self) {
        self.heartbeats
            .beat_if_due(&mut self.stats, run_state::RUNNING);
        self.session.update_connections();
    }

    fn undelivered(&self) -> u64 {
        self.imu.undelivered() + self.baro.undelivered() + self.gnss.undelivered()
    }
}

/// Runs the acquisition process until the source ends or a termination
/// request arrives.
pub fn run<S: Service>(
    domain: &Domain,
    config: &PnsConfig,
    options: &RunOptions,
) -> Result<(), RunError>
where
    pns_ipc::Listener<S>: pns_ipc::SynchronousMultiplexing,
{
    let node = domain.node::<S>(&format!("{}acquisition", domain.prefix()))?;
    // Open the source first: a bad file fails before anything waits on it.
    let mut stage = AcquisitionStage::open(&options.source, config, options.duration_s)?;
    let period = Duration::from_millis(config.ipc.heartbeat_period_ms);
    let session_service = domain.open::<S, Session>(&node)?;
    let imu_service = domain.open::<S, Imu>(&node)?;
    let baro_service = domain.open::<S, Baro>(&node)?;
    let gnss_service = domain.open::<S, Gnss>(&node)?;
    let heartbeat_service = domain.open::<S, Heartbeat>(&node)?;
    let health_service = domain.open::<S, Health>(&node)?;
    let mut ports = Ports {
        session: session_service.publisher()?,
        imu: imu_service.publisher()?,
        baro: baro_service.publisher()?,
        gnss: gnss_service.publisher()?,
        heartbeats: Heartbeats::new(&heartbeat_service, period)?,
        stats: ProcessStats::new(process::ACQUISITION, std::process::id()),
    };
    let health = health_service.subscriber()?;
    let waitset = WaitSetBuilder::new()
        .create::<S>()
        .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?;
    let _tick = waitset
        .attach_interval(period)
        .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?;

    // Acquisition has no inputs: it runs as soon as its publishers exist,
    // but streams only once every stage downstream has connected (the
    // supervisor judges how long that may take).
    ports.heartbeats.beat(&mut ports.stats, run_state::RUNNING);
    if options.supervised {
        let _health_guard = waitset
            .attach_notification(health.listener())
            .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?;
        loop {
            if health
                .latest()
                .is_some_and(|h| h.flags & system_flags::PIPELINE_READY != 0)
            {
                break;
            }
            if !idle(&waitset, period) {
                return Ok(());
            }
            ports
                .heartbeats
                .beat_if_due(&mut ports.stats, run_state::RUNNING);
        }
    }

    let first = match options.resume_after_ns {
        Some(t) => {
            tracing::info!(after_s = t as f64 * 1e-9, "acquisition: resuming");
            stage.skip_through(t)?
        }
        None => None,
    };
    let stopped = stream(
        &mut stage,
        first,
        &mut ports,
        &waitset,
        &health,
        options.speed,
    )?;
    if let Some(dir) = &options.out_dir {
        stage.write_rejected_rows(dir);
    }
    ports.stats.rows_rejected = stage.rows_rejected();
    ports.stats.samples_dropped += ports.undelivered();
    if stopped {
        ports.heartbeats.beat(&mut ports.stats, run_state::STOPPING);
        return Ok(());
    }
    let last_t = stage.first_t_ns().unwrap_or(0) + stage.span_ns();
    ports.publish_end_of_stream(last_t);
    ports.stats.samples_dropped = ports.undelivered();
    ports.heartbeats.beat(&mut ports.stats, run_state::FINISHED);
    tracing::info!(
        samples = stage.samples_read(),
        rejected = stage.rows_rejected(),
        "acquisition: end of stream"
    );
    if options.supervised {
        pns_ipc::linger(
            &health,
            process::HEADING,
            &waitset,
            &mut ports.heartbeats,
            &mut ports.stats,
            config.supervisor.linger_limit(),
        );
    }
    Ok(())
}

/// Streams `first` and every row after it; returns true when stopped by a
/// termination request.
fn stream<S: Service>(
    stage: &mut AcquisitionStage,
    first: Option<SourceRow>,
    ports: &mut Ports<S>,
    waitset: &WaitSet<S>,
    health: &Subscriber<S, Health>,
    speed: Speed,
) -> Result<bool, RunError> {
    let start_ns = monotonic_ns();
    let mut first_t: Option<u64> = None;
    let mut rows: u64 = 0;
    // Live sensors come at the hardware's pace; waiting on them is the pacing.
    let pacing = if stage.is_live() { Speed::Max } else { speed };
    let wait = ports.heartbeats.period();
    if !idle(waitset, Duration::ZERO) {
        return Ok(true);
    }
    let mut pending = first;
    loop {
        let pulled = match pending.take() {
            Some(row) => Pull::Row(row),
            None => stage.pull(wait)?,
        };
        let row = match pulled {
            Pull::Row(row) => row,
            Pull::End => break,
            Pull::Idle => {
                if !idle(waitset, Duration::ZERO) {
                    return Ok(true);
                }
                ports.stats.rows_rejected = stage.rows_rejected();
                ports.beat_if_due();
                continue;
            }
        };
        let t0 = *first_t.get_or_insert_with(|| {
            let mut session = stage.session();
            session.header.sensor_time_ns = row.t_ns;
            session.header.origin_ns = monotonic_ns();
            let _ = ports.session.publish(session);
            row.t_ns
        });
        if let Speed::Factor(factor) = pacing {
            let due = start_ns + ((row.t_ns - t0) as f64 / factor) as u64;
            loop {
                let now = monotonic_ns();
                if now >= due {
                    break;
                }
                if !idle(waitset, Duration::from_nanos(due - now)) {
                    return Ok(true);
                }
                // A health wake-up left pending would make every later
                // wait return at once (a spin, which starves the core under
                // SCHED_FIFO).
                health.drain_events();
                ports.beat_if_due();
            }
        } else if rows.is_multiple_of(64) && !idle(waitset, Duration::ZERO) {
            return Ok(true);
        }
        ports.publish_row(&row);
        rows += 1;
        if rows.is_multiple_of(16) {
            ports.stats.rows_rejected = stage.rows_rejected();
            ports.stats.samples_dropped = ports.undelivered();
            ports.beat_if_due();
        }
    }
    Ok(false)
}
