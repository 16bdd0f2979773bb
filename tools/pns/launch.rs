//! `pns run` as the supervisor of a multi-process system.

use crate::cli::RunArgs;
use crate::{CliError, System};
use pns_acquisition::{SourceSpec, Speed};
use pns_ipc::{Delivery, ipc};
use pns_msgs::process;
use pns_supervisor::{ChildSpec, Outcome, RunOptions};
use std::path::{Path, PathBuf};

/// Starts the three pipeline processes and supervises them to the end
/// (storing how far the source has got into `progress` at every tick).
pub fn supervise(
    system: &System,
    args: &RunArgs,
    source: &SourceSpec,
    delivery: Delivery,
    out: &Path,
    progress: Option<pns_ipc::Progress>,
) -> Result<Outcome, CliError> {
    let settings = &system.loaded.config.supervisor;
    let program = if settings.program.is_empty() {
        std::env::current_exe().map_err(|e| CliError(format!("cannot find the pns binary: {e}")))?
    } else {
        PathBuf::from(&settings.program)
    };
    let mut common = vec![
        "--supervised".to_owned(),
        "--delivery".to_owned(),
        delivery.name().to_owned(),
        "--out".to_owned(),
        out.display().to_string(),
    ];
    common.extend(system_args(system));
    // Through a launcher, the launcher is the program and `pns` its first
    // argument.
    let (executable, before) = match settings.launcher.split_first() {
        Some((launcher, launcher_args)) => {
            let mut before = launcher_args.to_vec();
            before.push(program.display().to_string());
            (PathBuf::from(launcher), before)
        }
        None => (program, Vec::new()),
    };
    let child = |process: u32, name: &str, extra: &[String]| {
        let mut a = before.clone();
        a.extend(["service".to_owned(), name.to_owned()]);
        a.extend(common.iter().cloned());
        a.extend(extra.iter().cloned());
        ChildSpec {
            process,
            program: executable.clone(),
            args: a,
        }
    };
    let mut acquisition = vec![
        "--source".to_owned(),
        args.source.clone(),
        "--seed".to_owned(),
        args.seed.to_string(),
        "--speed".to_owned(),
        args.speed.clone(),
    ];
    if let Some(d) = args.duration {
        acquisition.extend(["--duration".to_owned(), d.to_string()]);
    }
    let paced = Speed::parse(&args.speed).is_ok_and(|s| s != Speed::Max);
    let stage_flags: Vec<String> = if paced {
        vec!["--paced".to_owned()]
    } else {
        Vec::new()
    };
    let mut navigation = stage_flags.clone();
    if args.plot {
        navigation.push("--extras".to_owned());
    }
    let mut children = vec![
        child(process::NAVIGATION, "navigation", &navigation),
        child(process::HEADING, "heading", &stage_flags),
        child(process::ACQUISITION, "acquisition", &acquisition),
    ];
    if args.bridge || system.loaded.config.bridge.enabled {
        children.push(bridge(system, args, &executable, &before));
    }
    let options = RunOptions {
        children,
        out_dir: Some(out.to_path_buf()),
        source: source.describe(),
        paced,
        progress,
    };
    pns_supervisor::run::<ipc::Service>(&system.domain, &system.loaded.config, &options)
        .map_err(CliError::from)
}

/// `pns bridge --supervised` for this system, with the run's unit id and
/// endpoints (the rest comes from the configuration file it is given).
fn bridge(system: &System, args: &RunArgs, executable: &Path, before: &[String]) -> ChildSpec {
    let mut a = before.to_vec();
    a.extend(["bridge".to_owned(), "--supervised".to_owned()]);
    a.extend(system_args(system));
    if let Some(id) = &args.unit_id {
        a.extend(["--unit-id".to_owned(), id.clone()]);
    }
    for endpoint in &args.endpoints.listen {
        a.extend(["--listen".to_owned(), endpoint.clone()]);
    }
    for endpoint in &args.endpoints.connect {
        a.extend(["--connect".to_owned(), endpoint.clone()]);
    }
    ChildSpec {
        process: process::BRIDGE,
        program: executable.to_path_buf(),
        args: a,
    }
}

/// The system a child belongs to: `--prefix`, `--domain`, and the
/// configuration and profile files the run was given.
fn system_args(system: &System) -> Vec<String> {
    let mut a = vec![
        "--prefix".to_owned(),
        system.domain.prefix().to_owned(),
        "--domain".to_owned(),
        system.loaded.config.ipc.domain.clone(),
    ];
    if let Some(path) = &system.loaded.path {
        a.extend(["--config".to_owned(), path.display().to_string()]);
    }
    if let Some(path) = &system.loaded.profile {
        a.extend(["--profile".to_owned(), path.display().to_string()]);
    }
    a
}
