//! Deployment on the wearable: the systemd unit passes `systemd-analyze
//! verify`, the install script is idempotent and keeps edited
//! configuration, `config/wearable.toml` loads, and the real-time settings
//! are applied at start with a clear error when refused.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn deploy_the_systemd_unit_passes_systemd_analyze_verify() {
    if !common::on_path("systemd-analyze") {
        eprintln!(
            "SKIPPED deploy_the_systemd_unit_passes_systemd_analyze_verify: no systemd-analyze on this machine"
        );
        return;
    }
    let sb = Sandbox::new("unitverify");
    let text = std::fs::read_to_string(repo().join("config/systemd/pns.service")).unwrap();
    assert!(text.contains("\nRemoveIPC=no\n") && text.contains("\nUser=pns\n"));
    assert!(text.contains("\nRestart=always\n"));
    // verify checks that ExecStart exists: point it at the binary under test.
    let unit = sb.path("pns.service");
    std::fs::write(
        &unit,
        text.replace("/usr/local/bin/pns", env!("CARGO_BIN_EXE_pns")),
    )
    .unwrap();
    let out = Command::new("systemd-analyze")
        .args(["verify", "--man=no"])
        .arg(&unit)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "systemd-analyze verify failed:\n{stderr}"
    );
    // It reports bad keys and values as warnings with exit 0: there must be none.
    let about_ours: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("pns.service"))
        .collect();
    assert!(
        about_ours.is_empty(),
        "systemd-analyze warnings:\n{}",
        about_ours.join("\n")
    );
}

fn install(destdir: &Path, extra: &[&str]) -> (bool, String) {
    let out = Command::new("bash")
        .arg(repo().join("tools/install.sh"))
        .args([
            "--destdir",
            destdir.to_str().unwrap(),
            "--prefix",
            "/opt/pns",
        ])
        .args(["--binary", env!("CARGO_BIN_EXE_pns")])
        .args(extra)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr),
    )
}

fn files(dir: &Path) -> Vec<String> {
    let mut found = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            if e.path().is_dir() {
                stack.push(e.path());
            } else {
                found.push(e.path().strip_prefix(dir).unwrap().display().to_string());
            }
        }
    }
    found.sort();
    found
}

#[test]
fn deploy_the_install_script_is_idempotent_and_keeps_edited_configuration() {
    let sb = Sandbox::new("install");
    let stage = sb.path("stage");

    // A dry run changes nothing.
    let (ok, text) = install(&stage, &["--dry-run"]);
    assert!(ok, "{text}");
    assert!(text.contains("would run: install"), "{text}");
    assert!(!stage.exists(), "a dry run created {}", stage.display());

    let (ok, text) = install(&stage, &[]);
    assert!(ok, "{text}");
    let installed = files(&stage);
    for f in [
        "opt/pns/bin/pns",
        "opt/pns/share/doc/pns/README.md",
        "etc/pns/wearable.toml",
        "etc/pns/pns.toml",
        "etc/pns/iceoryx2.toml",
        "etc/iceoryx2/iceoryx2.toml",
        "etc/systemd/system/pns.service",
        "etc/udev/rules.d/90-pns-iio.rules",
    ] {
        assert!(
            installed.contains(&f.to_owned()),
            "{f} not installed: {installed:?}"
        );
    }
    let unit = std::fs::read_to_string(stage.join("etc/systemd/system/pns.service")).unwrap();
    assert!(
        unit.contains("ExecStart=/opt/pns/bin/pns run --source live"),
        "{unit}"
    );
    // The project's iceoryx2 configuration, but the unit's own root
    // directory and domain; the same for PNS and for `iox2`.
    let shipped = std::fs::read_to_string(repo().join("config/iceoryx2.toml")).unwrap();
    let iceoryx2 = std::fs::read_to_string(stage.join("etc/iceoryx2/iceoryx2.toml")).unwrap();
    assert_eq!(
        iceoryx2,
        std::fs::read_to_string(stage.join("etc/pns/iceoryx2.toml")).unwrap()
    );
    let config =
        pns_ipc::load_iceoryx2_config(Some(&stage.join("etc/pns/iceoryx2.toml")), None).unwrap();
    assert_eq!(config.global.root_path().to_string(), "/run/pns/iceoryx2/");
    assert_eq!(config.global.prefix.to_string(), "pns_");
    let changed: Vec<&str> = iceoryx2
        .lines()
        .zip(shipped.lines())
        .filter(|(a, b)| a != b)
        .map(|(a, _)| a)
        .collect();
    assert_eq!(
        changed,
        ["root-path = \"/run/pns/iceoryx2/\"", "prefix = \"pns_\""]
    );
    assert!(unit.contains("RuntimeDirectoryMode=0700"), "{unit}");
    // The installed configuration loads, with its iceoryx2 file beside it.
    let out = Command::new(stage.join("opt/pns/bin/pns"))
        .args(["config", "--config"])
        .arg(stage.join("etc/pns/wearable.toml"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    // Again: nothing to do, nothing changed.
    let (ok, text) = install(&stage, &[]);
    assert!(ok, "{text}");
    assert!(text.contains("nothing to do"), "{text}");
    assert_eq!(files(&stage), installed);

    // An edited configuration is kept; the shipped one goes beside it.
    let wearable = stage.join("etc/pns/wearable.toml");
    std::fs::write(&wearable, "[live.gnss]\nsource = \"nmea\"\n").unwrap();
    let (ok, text) = install(&stage, &[]);
    assert!(ok, "{text}");
    assert!(
        text.contains("keep the edited /etc/pns/wearable.toml"),
        "{text}"
    );
    assert_eq!(
        std::fs::read_to_string(&wearable).unwrap(),
        "[live.gnss]\nsource = \"nmea\"\n"
    );
    assert_eq!(
        std::fs::read(stage.join("etc/pns/wearable.toml.new")).unwrap(),
        std::fs::read(repo().join("config/wearable.toml")).unwrap()
    );
    let (ok, text) = install(&stage, &[]);
    assert!(ok && text.contains("nothing to do"), "{text}");

    // Bad usage is refused with a message.
    let (ok, text) = install(&stage, &["--prefix", "relative/path"]);
    assert!(!ok && text.contains("absolute"), "{text}");
}

#[test]
fn deploy_the_wearable_configuration_loads_and_pins_the_sample_path() {
    let path = repo().join("config/wearable.toml");
    let loaded = pns_config::LoadedConfig::load(Some(&path)).unwrap();
    let c = &loaded.config;
    assert_eq!(c.live.gnss.source, pns_config::GnssSource::Gpsd);
    assert!(!c.live.iio.devices.is_empty());
    assert_eq!(c.live.iio.sysfs_root, "/sys/bus/iio/devices");
    // Two cores: the sample path on one, the rest on the other.
    assert_eq!(c.rt.acquisition.cpus, c.rt.heading.cpus);
    assert_ne!(c.rt.acquisition.cpus, c.rt.navigation.cpus);
    assert!(c.rt.acquisition.fifo_priority > c.rt.heading.fifo_priority);
    // The watchdog outranks what it watches.
    for p in ["acquisition", "heading", "navigation"] {
        assert!(c.rt.supervisor.fifo_priority > c.rt.for_process(p).unwrap().fifo_priority);
    }
    // The unit grants these priorities.
    let unit = std::fs::read_to_string(repo().join("config/systemd/pns.service")).unwrap();
    let limit: u8 = unit
        .lines()
        .find_map(|l| l.strip_prefix("LimitRTPRIO="))
        .unwrap()
        .parse()
        .unwrap();
    for p in ["supervisor", "acquisition", "heading", "navigation"] {
        assert!(c.rt.for_process(p).unwrap().fifo_priority <= limit, "{p}");
    }
    let iceoryx2 = loaded.iceoryx2_config_path().unwrap();
    assert_eq!(iceoryx2, repo().join("config/iceoryx2.toml"));
    pns_ipc::load_iceoryx2_config(Some(&iceoryx2), None).unwrap();
    // Everything else stays at the defaults the simulator runs use.
    assert_eq!(c.heading, pns_config::HeadingSettings::default());
    assert_eq!(c.navigation, pns_config::NavSettings::default());
}

#[test]
fn deploy_a_refused_rt_setting_stops_pns_run_when_required_and_warns_otherwise() {
    let sb = Sandbox::new("rtrefused");
    // No machine has CPU 1023 online: the kernel refuses the affinity.
    let strict = sb.path("strict.toml");
    std::fs::write(
        &strict,
        "[rt]\nrequired = true\n[rt.supervisor]\ncpus = [1023]\n",
    )
    .unwrap();
    let run = |config: &Path, out: &str| {
        let args = [
            &["run", "--config", arg(config)][..],
            &run_args("sim:stadium", "2", "max")[1..],
        ];
        sb.run_out(&args.concat(), &sb.path(out), Duration::from_secs(60))
    };
    let out = run(&strict, "strict");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr
            .contains("rt.supervisor.cpus = [1023]: cannot pin the process to these CPUs: EINVAL"),
        "{stderr}"
    );

    // Not required: a warning from the process concerned, and the run goes on.
    let lenient = sb.path("lenient.toml");
    std::fs::write(&lenient, "[rt.acquisition]\ncpus = [1023]\n").unwrap();
    let out = run(&lenient, "lenient");
    assert_success(&out);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("rt.acquisition.cpus = [1023]"), "{stderr}");
    assert!(stderr.contains("going on without it"), "{stderr}");
    sb.assert_clean();
}
