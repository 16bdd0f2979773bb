//! The acquisition stage as [`pns_ipc::driver::drive`] runs it, over any
//! transport: source rows in, `session`, `imu`, `baro` and `gnss` out,
//! paced to the chosen speed (live sensors pace themselves).

use crate::stage::{AcquisitionStage, Pull, SourceRow};
use pns_ipc::Wake;
use pns_ipc::clock::monotonic_ns;
use pns_ipc::driver::{Flow, Link, Outbox, Stage, end_of_stream, send_counted};
use pns_ipc::telemetry::ProcessStats;
use pns_msgs::{Baro, Gnss, Header, Imu, Session, run_state};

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

/// Why the process stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// IPC set-up failed.
    #[error(transparent)]
    Ipc(#[from] pns_ipc::IpcError),
    /// The source failed.
    #[error(transparent)]
    Source(#[from] crate::stage::AcquisitionError),
    /// No start signal came (a source never waits for one with a timeout).
    #[error("acquisition: no start signal within {0}")]
    StartTimeout(#[from] pns_ipc::driver::StartTimedOut),
}

/// The acquisition stage's outboxes.
pub struct AcquisitionPorts<Se, Im, Ba, Gn> {
    /// `session`.
    pub session: Se,
    /// `imu`.
    pub imu: Im,
    /// `baro`.
    pub baro: Ba,
    /// `gnss`.
    pub gnss: Gn,
}

impl<Se, Im, Ba, Gn> AcquisitionPorts<Se, Im, Ba, Gn>
where
    Se: Outbox<Session>,
    Im: Outbox<Imu>,
    Ba: Outbox<Baro>,
    Gn: Outbox<Gnss>,
{
    /// One row, all stamped with the same origin time: baro, then gnss,
    /// then imu (a reader that holds the imu sample holds its row's aiding).
    fn publish_row(&mut self, row: &SourceRow, stats: &mut ProcessStats) {
        let origin = monotonic_ns();
        let stamp = |h: Header| Header {
            origin_ns: origin,
            ..h
        };
        if let Some(mut baro) = row.baro {
            baro.header = stamp(baro.header);
            send_counted(&mut self.baro, stats, baro);
        }
        if let Some(mut gnss) = row.gnss {
            gnss.header = stamp(gnss.header);
            send_counted(&mut self.gnss, stats, gnss);
        }
        let mut imu = row.imu;
        imu.header = stamp(imu.header);
        send_counted(&mut self.imu, stats, imu);
        stats.samples_in += 1;
        stats.last_sensor_time_ns = row.t_ns;
    }

    fn undelivered(&self) -> u64 {
        self.imu.undelivered() + self.baro.undelivered() + self.gnss.undelivered()
    }
}

/// [`AcquisitionStage`] with its outboxes and pacing.
pub struct AcquisitionDriver<Se, Im, Ba, Gn> {
    stage: AcquisitionStage,
    ports: AcquisitionPorts<Se, Im, Ba, Gn>,
    speed: Speed,
    resume_after_ns: Option<u64>,
    out_dir: Option<std::path::PathBuf>,
}

impl<Se, Im, Ba, Gn> AcquisitionDriver<Se, Im, Ba, Gn>
where
    Se: Outbox<Session>,
    Im: Outbox<Imu>,
    Ba: Outbox<Baro>,
    Gn: Outbox<Gnss>,
{
    /// `stage` streamed to `ports` at `speed`; rejected rows are listed
    /// in `out_dir`.
    pub fn new(
        stage: AcquisitionStage,
        ports: AcquisitionPorts<Se, Im, Ba, Gn>,
        speed: Speed,
        out_dir: Option<std::path::PathBuf>,
    ) -> Self {
        Self {
            stage,
            ports,
            speed,
            resume_after_ns: None,
            out_dir,
        }
    }

    /// A restart: the predecessor published everything up to `t_ns`;
    /// carry on after it.
    pub fn resuming_after(mut self, t_ns: Option<u64>) -> Self {
        self.resume_after_ns = t_ns;
        self
    }

    /// The first row to stream: after a predecessor's last one on a restart.
    fn first_row(&mut self) -> Result<Option<SourceRow>, RunError> {
        Ok(match self.resume_after_ns.take() {
            Some(t) => {
                tracing::info!(after_s = t as f64 * 1e-9, "acquisition: resuming");
                self.stage.skip_through(t)?
            }
            None => None,
        })
    }

    /// The stage, given back.
    pub fn into_stage(self) -> AcquisitionStage {
        self.stage
    }

    /// Beats if due; then also hands the session to readers that connected
    /// since (a restarted stage, a tool attached mid-run).
    fn beat_if_due<L: Link>(&mut self, link: &mut L, stats: &mut ProcessStats) {
        link.beat_if_due(stats, run_state::RUNNING);
        self.ports.session.update_connections();
    }

    /// The session, at the first row's time.
    fn publish_session(&mut self, t_ns: u64) {
        let mut session = self.stage.session();
        session.header.sensor_time_ns = t_ns;
        session.header.origin_ns = monotonic_ns();
        let _ = self.ports.session.send(session);
    }

    /// Streams every row; false when stopped by a termination request.
    fn stream<L: Link>(
        &mut self,
        link: &mut L,
        stats: &mut ProcessStats,
    ) -> Result<bool, RunError> {
        let mut first = self.first_row()?;
        let start_ns = monotonic_ns();
        let mut first_t: Option<u64> = None;
        let mut rows: u64 = 0;
        // Live sensors come at the hardware's pace; waiting on them is the pacing.
        let pacing = if self.stage.is_live() {
            Speed::Max
        } else {
            self.speed
        };
        let wait = link.period();
        loop {
            let pulled = match first.take() {
                Some(row) => Pull::Row(row),
                None => self.stage.pull(wait)?,
            };
            let row = match pulled {
                Pull::Row(row) => row,
                Pull::End => return Ok(true),
                Pull::Idle => {
                    if link.stop_requested() {
                        return Ok(false);
                    }
                    stats.rows_rejected = self.stage.rows_rejected();
                    stats.fields_ignored = self.stage.fields_ignored();
                    self.beat_if_due(link, stats);
                    continue;
                }
            };
            let t0 = match first_t {
                Some(t0) => t0,
                None => {
                    self.publish_session(row.t_ns);
                    *first_t.insert(row.t_ns)
                }
            };
            if let Speed::Factor(factor) = pacing {
                let due =
                    start_ns.saturating_add((row.t_ns.saturating_sub(t0) as f64 / factor) as u64);
                if !link.sleep_until(due, stats) {
                    return Ok(false);
                }
                self.ports.session.update_connections();
            } else if rows.is_multiple_of(64) && link.stop_requested() {
                return Ok(false);
            }
            self.ports.publish_row(&row, stats);
            rows += 1;
            if rows.is_multiple_of(16) {
                stats.rows_rejected = self.stage.rows_rejected();
                stats.fields_ignored = self.stage.fields_ignored();
                stats.samples_dropped = self.ports.undelivered();
                self.beat_if_due(link, stats);
            }
        }
    }
}

impl<L, Se, Im, Ba, Gn> Stage<L> for AcquisitionDriver<Se, Im, Ba, Gn>
where
    L: Link,
    Se: Outbox<Session>,
    Im: Outbox<Imu>,
    Ba: Outbox<Baro>,
    Gn: Outbox<Gnss>,
{
    type Error = RunError;
    // A source has no inputs: it runs as soon as its outputs exist (and
    // streams once the pipeline is ready).
    const START_STATE: u32 = run_state::RUNNING;

    fn poll(&mut self, _: Wake, link: &mut L, stats: &mut ProcessStats) -> Result<Flow, RunError> {
        let ended = self.stream(link, stats)?;
        if let Some(dir) = &self.out_dir {
            self.stage.write_rejected_rows(dir);
        }
        stats.rows_rejected = self.stage.rows_rejected();
        stats.fields_ignored = self.stage.fields_ignored();
        stats.samples_dropped = self.ports.undelivered();
        Ok(if ended { Flow::EndOfStream } else { Flow::Stop })
    }

    fn end_of_stream(&mut self, _link: &mut L, stats: &mut ProcessStats) -> Result<(), RunError> {
        let header = Header {
            sensor_time_ns: self.stage.first_t_ns().unwrap_or(0) + self.stage.span_ns(),
            origin_ns: monotonic_ns(),
            ..Header::default()
        };
        send_counted(&mut self.ports.baro, stats, end_of_stream::<Baro>(header));
        send_counted(&mut self.ports.gnss, stats, end_of_stream::<Gnss>(header));
        send_counted(&mut self.ports.imu, stats, end_of_stream::<Imu>(header));
        stats.samples_dropped = self.ports.undelivered();
        tracing::info!(
            samples = self.stage.samples_read(),
            rejected = self.stage.rows_rejected(),
            "acquisition: end of stream"
        );
        Ok(())
    }
}
