//! The navigation stage as [`pns_ipc::driver::drive`] runs it, over any
//! transport: heading, steps, gnss, baro (and the session, the health) in;
//! `nav` and the track files out.

use crate::stage::NavigationStage;
use pns_formats::TrackWriter;
use pns_ipc::Wake;
use pns_ipc::driver::{Flow, Fresh, HealthNews, Inbox, Link, Outbox, Stage, end_of_stream};
use pns_ipc::telemetry::ProcessStats;
use pns_msgs::{Baro, Gnss, Header, Heading, Nav, Session, Step};
use std::path::PathBuf;

/// Why the process stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// IPC set-up failed.
    #[error(transparent)]
    Ipc(#[from] pns_ipc::IpcError),
    /// The navigation settings are invalid.
    #[error(transparent)]
    Settings(#[from] pns_navigation_core::SettingsError),
    /// The track cannot be written.
    #[error("track: {0}")]
    Track(#[from] std::io::Error),
    /// The inputs did not appear.
    #[error("navigation: no publisher on heading/steps/gnss/baro/session within {0}")]
    StartTimeout(#[from] pns_ipc::driver::StartTimedOut),
}

/// The `nav` outbox and the track files, fed by the stage.
pub struct Output<O> {
    publisher: O,
    dir: Option<PathBuf>,
    track: Option<TrackWriter>,
    /// Continue the track of a predecessor instead of starting one.
    resume_track: bool,
    extras: Option<crate::ExtrasWriter>,
    error: Option<std::io::Error>,
}

impl<O: Outbox<Nav>> Output<O> {
    /// Solutions to `publisher`; with `dir`, the track (and with `extras`
    /// `heading.csv`, `gnss.csv`) written there; `resume_track` continues
    /// a predecessor's track.
    pub fn new(
        publisher: O,
        dir: Option<PathBuf>,
        resume_track: bool,
        extras: bool,
    ) -> Result<Self, std::io::Error> {
        let extras = match (&dir, extras) {
            (Some(dir), true) => Some(crate::ExtrasWriter::create(dir)?),
            _ => None,
        };
        Ok(Self {
            publisher,
            dir,
            track: None,
            resume_track,
            extras,
            error: None,
        })
    }

    /// The `nav` outbox.
    pub fn publisher(&self) -> &O {
        &self.publisher
    }

    fn open_track(&mut self, geodetic: bool) {
        if self.track.is_some() {
            return;
        }
        if let Some(dir) = &self.dir {
            let opened = if self.resume_track {
                TrackWriter::resume(dir, geodetic)
            } else {
                TrackWriter::create(dir, geodetic)
            };
            match opened {
                Ok(w) => self.track = Some(w),
                Err(e) => self.error = Some(e),
            }
        }
    }

    fn emit(&mut self, nav: Nav, stats: &mut ProcessStats) {
        self.open_track(false);
        if let Some(track) = self.track.as_mut()
            && let Err(e) = track.write(&nav)
        {
            self.error.get_or_insert(e);
        }
        if let Some(x) = self.extras.as_mut() {
            x.on_nav(&nav);
        }
        pns_ipc::driver::send_counted(&mut self.publisher, stats, nav);
    }

    fn finish(&mut self) -> Result<(), std::io::Error> {
        self.open_track(false);
        if let Some(track) = self.track.take() {
            track.finish()?;
        }
        if let Some(x) = self.extras.take() {
            x.finish()?;
        }
        match self.error.take() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

/// The navigation stage's inputs (boxed: whatever the transport, one
/// call through a pointer per sample).
pub struct NavigationInputs<'a> {
    /// `session`.
    pub session: Box<dyn Inbox<Session> + 'a>,
    /// `heading`: the watermark.
    pub heading: Box<dyn Inbox<Heading> + 'a>,
    /// `steps`: the input the stage sleeps on.
    pub steps: Box<dyn Inbox<Step> + 'a>,
    /// `gnss`.
    pub gnss: Box<dyn Inbox<Gnss> + 'a>,
    /// `baro`.
    pub baro: Box<dyn Inbox<Baro> + 'a>,
}

/// [`NavigationStage`] with its inputs and output.
pub struct NavigationDriver<'a, O> {
    stage: NavigationStage,
    inputs: NavigationInputs<'a>,
    output: Output<O>,
    watermark: u64,
    /// Fixes and pressures re-sent by a restarted acquisition, taken once.
    fresh_gnss: Fresh,
    fresh_baro: Fresh,
}

impl<'a, O: Outbox<Nav>> NavigationDriver<'a, O> {
    /// `stage` reading `inputs`, writing `output`.
    pub fn new(stage: NavigationStage, inputs: NavigationInputs<'a>, output: Output<O>) -> Self {
        Self {
            stage,
            inputs,
            output,
            watermark: 0,
            fresh_gnss: Fresh::default(),
            fresh_baro: Fresh::default(),
        }
    }

    /// The output.
    pub fn output(&self) -> &Output<O> {
        &self.output
    }

    /// The source's description and the supervisor's view, as they come.
    fn take_news<L: Link>(&mut self, link: &mut L) -> Result<(), RunError> {
        if let Some(session) = self.inputs.session.newest() {
            self.stage.on_session(&session);
            self.output
                .open_track(crate::convert::reference(&session).is_some());
            // The sensor period is known now: watch heading's wake-ups.
            link.watch_rate(session.imu_rate_hz)?;
        }
        match link.health() {
            HealthNews::Fresh(health) => self.stage.on_health(&health),
            HealthNews::Silent => self.stage.on_supervisor_silent(),
            HealthNews::Nothing => {}
        }
        let i = &self.inputs;
        self.stage
            .on_inputs_lost(i.heading.lost() + i.steps.lost() + i.gnss.lost() + i.baro.lost());
        Ok(())
    }

    /// Every step up to the heading sample's watermark, and every fix up to
    /// its time, was published before it: draining them after it gets them all.
    fn take_events(&mut self, stats: &mut ProcessStats) {
        let output = &mut self.output;
        while let Some(step) = self.inputs.steps.receive() {
            // The step, not the heading stream, is what a solution answers.
            stats.arrived(&step.header);
            if !step.header.is_end_of_stream() {
                self.stage
                    .on_step(&step, &mut |nav: Nav| output.emit(nav, stats));
            }
        }
        while let Some(gnss) = self.inputs.gnss.receive() {
            if !gnss.header.is_end_of_stream() && self.fresh_gnss.admit(gnss.header.sensor_time_ns)
            {
                self.stage.on_gnss(&gnss);
                if let Some(x) = output.extras.as_mut() {
                    x.on_gnss(&gnss, self.stage.navigator().reference());
                }
            }
        }
        while let Some(baro) = self.inputs.baro.receive() {
            if !baro.header.is_end_of_stream() && self.fresh_baro.admit(baro.header.sensor_time_ns)
            {
                self.stage.on_baro(&baro);
            }
        }
    }

    /// One heading sample; true at the end of stream.
    fn on_heading(&mut self, heading: &Heading, stats: &mut ProcessStats) -> bool {
        stats.samples_in += 1;
        stats.last_input_seq = heading.header.seq;
        let end = heading.header.is_end_of_stream();
        if !end {
            // Not the heading's own time: steps come out after their heel
            // strike, so the watermark is where they are complete.
            self.watermark = self.watermark.max(heading.steps_complete_ns);
            stats.last_sensor_time_ns = self.watermark;
            if let Some(x) = self.output.extras.as_mut() {
                x.on_heading(heading);
            }
        }
        self.take_events(stats);
        let output = &mut self.output;
        let mut emit = |nav: Nav| output.emit(nav, stats);
        self.stage.advance(self.watermark, &mut emit);
        if end {
            self.stage.finish(&mut emit);
        }
        end
    }
}

impl<L: Link, O: Outbox<Nav>> Stage<L> for NavigationDriver<'_, O> {
    type Error = RunError;

    fn poll(&mut self, wake: Wake, link: &mut L, st: &mut ProcessStats) -> Result<Flow, RunError> {
        let stats = st;
        // Heading notifies both events together; a tick leaves nothing to
        // drain (and each drain is a system call, most often for nothing).
        if wake.input_notified {
            self.inputs.heading.drain_wakeups();
            self.inputs.steps.drain_wakeups();
        }
        self.take_news(link)?;
        let mut flow = Flow::Continue;
        let mut headings = 0_u32;
        while let Some(heading) = self.inputs.heading.receive() {
            headings += 1;
            self.take_news(link)?;
            if self.on_heading(&heading, stats) {
                flow = Flow::EndOfStream;
                break;
            }
        }
        if headings == 0 {
            // A tick, or heading is late: the aiding still leaves the
            // subscribers' small buffers for the stage's queues, where it
            // waits for heading's watermark.
            self.take_events(stats);
        }
        if flow == Flow::Continue && self.inputs.heading.closed() {
            flow = Flow::Stop;
        }
        let i = &self.inputs;
        stats.samples_dropped =
            i.heading.lost() + i.steps.lost() + self.output.publisher.undelivered();
        Ok(flow)
    }

    fn end_of_stream(&mut self, _link: &mut L, stats: &mut ProcessStats) -> Result<(), RunError> {
        let header = Header {
            sensor_time_ns: self.watermark,
            ..Header::default()
        };
        // Not counted as a solution.
        let _ = self.output.publisher.send(end_of_stream::<Nav>(header));
        self.output.finish()?;
        tracing::info!(steps = stats.samples_out, "navigation: end of stream");
        Ok(())
    }

    fn stop(&mut self, _stats: &mut ProcessStats) -> Result<(), RunError> {
        self.output.finish()?;
        Ok(())
    }
}
