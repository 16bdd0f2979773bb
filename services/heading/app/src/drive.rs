//! The heading stage as [`pns_ipc::driver::drive`] runs it, over any
//! transport: imu and gnss (and the session) in, steps and heading out.

use crate::stage::HeadingStage;
use pns_ipc::Wake;
use pns_ipc::driver::{
    Flow, Fresh, Inbox, Link, Outbox, Stage, end_of_stream, send_counted, send_quiet_counted,
};
use pns_ipc::telemetry::ProcessStats;
use pns_msgs::{Gnss, Header, Heading, Imu, Session, Step, run_state};

/// Why the process stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// IPC set-up failed.
    #[error(transparent)]
    Ipc(#[from] pns_ipc::IpcError),
    /// The heading settings are invalid.
    #[error(transparent)]
    Settings(#[from] pns_heading_core::SettingsError),
    /// The inputs did not appear.
    #[error("heading: no publisher on imu/gnss/session within {0}")]
    StartTimeout(#[from] pns_ipc::driver::StartTimedOut),
}

/// The heading stage's ports.
pub struct HeadingPorts<Se, Im, Gn, He, St> {
    /// `session` in.
    pub session: Se,
    /// `imu` in: the input the stage sleeps on.
    pub imu: Im,
    /// `gnss` in.
    pub gnss: Gn,
    /// `heading` out.
    pub heading: He,
    /// `steps` out.
    pub steps: St,
}

/// [`HeadingStage`] with its ports.
pub struct HeadingDriver<Se, Im, Gn, He, St> {
    stage: HeadingStage,
    ports: HeadingPorts<Se, Im, Gn, He, St>,
    /// Readers are woken after a step and every this many samples.
    wake_every: u32,
    quiet: u32,
    end: Header,
    /// Samples not after the last one taken: a restarted acquisition
    /// carries on after its predecessor's last heartbeat and so sends again
    /// what that one published after it. Taken once, counted once.
    resent: u64,
    /// Fixes re-sent by a restarted acquisition, taken once.
    fresh_gnss: Fresh,
}

impl<Se, Im, Gn, He, St> HeadingDriver<Se, Im, Gn, He, St>
where
    Se: Inbox<Session>,
    Im: Inbox<Imu>,
    Gn: Inbox<Gnss>,
    He: Outbox<Heading>,
    St: Outbox<Step>,
{
    /// `stage` over `ports`, waking its readers every `wake_every` samples
    /// (see `pns_ipc::steps_wake_every`).
    pub fn new(
        stage: HeadingStage,
        ports: HeadingPorts<Se, Im, Gn, He, St>,
        wake_every: u32,
    ) -> Self {
        Self {
            stage,
            ports,
            wake_every,
            quiet: 0,
            end: Header::default(),
            resent: 0,
            fresh_gnss: Fresh::default(),
        }
    }

    fn on_imu(&mut self, imu: &Imu, stats: &mut ProcessStats) {
        stats.samples_in += 1;
        stats.last_sensor_time_ns = imu.header.sensor_time_ns;
        let out = self.stage.on_imu(imu);
        // A step goes out before the heading of the same sample, so that a
        // reader holding that heading also holds the step.
        let stepped = out.step.is_some();
        if let Some(step) = out.step {
            send_quiet_counted(&mut self.ports.steps, stats, step);
        }
        send_quiet_counted(&mut self.ports.heading, stats, out.heading);
        self.quiet += 1;
        if stepped || self.quiet >= self.wake_every {
            // Readers of `heading` alone (tools) are woken at the same
            // cadence: a wake-up per sample is a system call here and a
            // context switch there, for samples they read in batches.
            // Navigation sleeps on `steps`: it is woken first.
            let started = pns_ipc::clock::monotonic_ns();
            self.ports.steps.wake();
            self.ports.heading.wake();
            stats.notified(started);
            self.quiet = 0;
        }
    }

    fn take_aiding<L: Link>(&mut self, link: &mut L) -> Result<(), RunError> {
        if let Some(session) = self.ports.session.newest() {
            self.stage.on_session(&session);
            // The sensor period is known now: watch the imu input.
            link.watch_rate(session.imu_rate_hz)?;
        }
        // Fixes of a row are published before its imu sample: once the imu
        // sample is here, so are they.
        while let Some(gnss) = self.ports.gnss.receive() {
            if !gnss.header.is_end_of_stream() && self.fresh_gnss.admit(gnss.header.sensor_time_ns)
            {
                self.stage.on_gnss(&gnss);
            }
        }
        Ok(())
    }

    fn account(&self, stats: &mut ProcessStats) {
        // A fix pushed out of the stage's queue before an imu sample could
        // apply it is lost as surely as one its subscriber overwrote.
        stats.samples_dropped = self.ports.imu.lost()
            + self.ports.heading.undelivered()
            + self.ports.steps.undelivered()
            + self.stage.gnss_overflow();
        stats.resume = self.stage.resume_wire();
        stats.calibration = self.stage.calibration();
    }
}

impl<L, Se, Im, Gn, He, St> Stage<L> for HeadingDriver<Se, Im, Gn, He, St>
where
    L: Link,
    Se: Inbox<Session>,
    Im: Inbox<Imu>,
    Gn: Inbox<Gnss>,
    He: Outbox<Heading>,
    St: Outbox<Step>,
{
    type Error = RunError;

    fn poll(
        &mut self,
        wake: Wake,
        link: &mut L,
        stats: &mut ProcessStats,
    ) -> Result<Flow, RunError> {
        // A heartbeat's wake-up leaves nothing to drain (each drain is a
        // system call).
        if wake.input_notified {
            self.ports.imu.drain_wakeups();
        }
        let mut flow = Flow::Continue;
        while let Some(imu) = self.ports.imu.receive() {
            self.take_aiding(link)?;
            stats.last_input_seq = imu.header.seq;
            stats.arrived(&imu.header);
            if imu.header.is_end_of_stream() {
                self.end = imu.header;
                flow = Flow::EndOfStream;
                break;
            }
            // A source's times only increase (acquisition refuses the rest).
            if stats.samples_in > 0 && imu.header.sensor_time_ns <= stats.last_sensor_time_ns {
                self.resent += 1;
                continue;
            }
            self.on_imu(&imu, stats);
            link.beat_if_due(stats, run_state::RUNNING);
        }
        if flow == Flow::Continue && self.ports.imu.closed() {
            flow = Flow::Stop;
        }
        self.account(stats);
        Ok(flow)
    }

    fn end_of_stream(&mut self, _link: &mut L, stats: &mut ProcessStats) -> Result<(), RunError> {
        send_quiet_counted(
            &mut self.ports.steps,
            stats,
            end_of_stream::<Step>(self.end),
        );
        send_counted(
            &mut self.ports.heading,
            stats,
            end_of_stream::<Heading>(self.end),
        );
        self.ports.steps.wake();
        tracing::info!(
            samples = stats.samples_in,
            resent = self.resent,
            "heading: end of stream"
        );
        Ok(())
    }
}
