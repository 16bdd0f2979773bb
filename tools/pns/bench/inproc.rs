//! The in-process transport: the three stages as threads of the benchmark
//! over bounded crossbeam channels (blocking sends: lossless), acquisition
//! and heading feeding one navigation channel, as `pns run --in-process`.

use super::Placement;
use super::report::StageReport;
use super::rt;
use super::stages::{self, StageError, Wire, WireIn, WireOut};
use crossbeam_channel::{Receiver, Sender, bounded};
use pns_acquisition::{AcquisitionStage, SourceSpec, Speed};
use pns_config::PnsConfig;
use pns_heading::HeadingStage;
use pns_navigation::NavigationStage;

/// Channel capacity between stages, in messages (as the in-process pipeline).
const CHANNEL: usize = 1024;

struct ChannelOut(Sender<Wire>, &'static str);

impl WireOut for ChannelOut {
    fn send(&mut self, message: &Wire) -> Result<(), StageError> {
        self.0.send(*message).map_err(|_| StageError::Transport {
            stage: self.1,
            reason: "the next stage stopped".to_owned(),
        })
    }
}

struct ChannelIn(Receiver<Wire>, &'static str);

impl WireIn for ChannelIn {
    fn recv(&mut self) -> Result<Wire, StageError> {
        self.0.recv().map_err(|_| StageError::Transport {
            stage: self.1,
            reason: "input ended without end of stream".to_owned(),
        })
    }
}

fn placed<T>(
    placement: Placement,
    body: impl FnOnce() -> Result<T, StageError>,
) -> Result<(T, Vec<String>), StageError> {
    let refused = rt::apply(placement.cpu, placement.fifo);
    body().map(|t| (t, refused))
}

/// Runs the pipeline on `source` at `speed`; one report per stage, in
/// pipeline order.
pub fn run(
    config: &PnsConfig,
    source: &SourceSpec,
    speed: Speed,
    duration_s: f64,
    placement: Placement,
) -> Result<Vec<StageReport>, String> {
    let acquisition =
        AcquisitionStage::open(source, config, Some(duration_s)).map_err(|e| e.to_string())?;
    let heading = HeadingStage::new(config.heading).map_err(|e| e.to_string())?;
    let navigation = NavigationStage::new(config.navigation).map_err(|e| e.to_string())?;
    let (to_heading, heading_in) = bounded(CHANNEL);
    let (to_nav, nav_in) = bounded(CHANNEL);
    let to_nav_from_acquisition = to_nav.clone();
    let (acq, head, nav) = std::thread::scope(|scope| {
        let nav = scope.spawn(move || {
            placed(placement, || {
                stages::navigation(navigation, ChannelIn(nav_in, "navigation")).map(|(r, _)| r)
            })
        });
        let head = scope.spawn(move || {
            placed(placement, || {
                stages::heading(
                    heading,
                    ChannelIn(heading_in, "heading"),
                    ChannelOut(to_nav, "heading"),
                )
            })
        });
        let acq = scope.spawn(move || {
            placed(placement, || {
                stages::acquisition(
                    acquisition,
                    speed,
                    ChannelOut(to_heading, "acquisition"),
                    ChannelOut(to_nav_from_acquisition, "acquisition"),
                )
            })
        });
        (acq.join(), head.join(), nav.join())
    });
    let mut reports = Vec::new();
    for joined in [acq, head, nav] {
        let (mut report, refused) = joined
            .map_err(|_| "a stage thread panicked".to_owned())?
            .map_err(|e| e.to_string())?;
        report.refused = refused;
        reports.push(report);
    }
    Ok(reports)
}
