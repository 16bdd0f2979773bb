//! Deployment on the wearable: the systemd unit passes `systemd-analyze
//! verify`, the install script is idempotent and keeps edited
//! configuration, the user and directories come from its sysusers.d and
//! tmpfiles.d files, `config/wearable.toml` loads, and the real-time
//! settings are applied at start with a clear error when refused.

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

/// The value of `key=` in the unit (its last setting).
fn unit_value<'a>(unit: &'a str, key: &str) -> Option<&'a str> {
    unit.lines()
        .filter_map(|l| l.strip_prefix(key)?.strip_prefix('='))
        .next_back()
}

#[test]
fn deploy_the_unit_is_a_notify_service_with_a_watchdog_run_folders_and_pns_docs() {
    let unit = std::fs::read_to_string(repo().join("config/systemd/pns.service")).unwrap();
    assert_eq!(unit_value(&unit, "Type"), Some("notify"));
    // The supervisor pings every WatchdogSec/2 (5 s) from its 10 ms loop.
    assert_eq!(unit_value(&unit, "WatchdogSec"), Some("10s"));
    assert_eq!(unit_value(&unit, "WatchdogSignal"), Some("SIGTERM"));
    let exec = unit_value(&unit, "ExecStart").unwrap();
    assert!(
        exec.ends_with(" --out-root /var/lib/pns/runs") && !exec.contains(" --out "),
        "{exec}"
    );
    let docs = unit_value(&unit, "Documentation").unwrap();
    assert!(docs.starts_with("man:pns(1) "), "{docs}");
    assert!(
        docs.contains("file:/usr/local/share/doc/pns/docs/deployment.md"),
        "{docs}"
    );
    assert!(!unit.contains("man:systemd.service"), "{unit}");
    // The user the unit runs as and its directories are declared.
    let sysusers = std::fs::read_to_string(repo().join("config/systemd/pns.sysusers")).unwrap();
    let tmpfiles = std::fs::read_to_string(repo().join("config/systemd/pns.tmpfiles")).unwrap();
    assert_eq!(unit_value(&unit, "User"), Some("pns"));
    assert!(
        sysusers.lines().any(|l| l.starts_with("u pns ")),
        "{sysusers}"
    );
    for dir in ["/var/lib/pns ", "/var/lib/pns/runs ", "/run/pns "] {
        assert!(
            tmpfiles
                .lines()
                .any(|l| l.starts_with('d') && l.contains(dir) && l.contains(" pns  pns ")),
            "{dir}: {tmpfiles}"
        );
    }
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
        "etc/sysusers.d/pns.conf",
        "etc/tmpfiles.d/pns.conf",
        "opt/pns/share/doc/pns/docs/deployment.md",
        "opt/pns/share/doc/pns/docs/track-stadium.png",
        "opt/pns/share/bash-completion/completions/pns",
        "opt/pns/share/zsh/site-functions/_pns",
        "opt/pns/share/fish/vendor_completions.d/pns.fish",
        "opt/pns/share/man/man1/pns.1",
        "opt/pns/share/man/man1/pns-run.1",
    ] {
        assert!(
            installed.contains(&f.to_owned()),
            "{f} not installed: {installed:?}"
        );
    }
    // The completions and man pages are this binary's.
    let bash = std::fs::read_to_string(stage.join("opt/pns/share/bash-completion/completions/pns"))
        .unwrap();
    assert!(
        bash.contains("replay") && bash.contains("--out-root"),
        "{bash}"
    );
    let man = std::fs::read_to_string(stage.join("opt/pns/share/man/man1/pns-run.1")).unwrap();
    assert!(man.contains("out\\-root"), "{man}");
    let unit = std::fs::read_to_string(stage.join("etc/systemd/system/pns.service")).unwrap();
    assert!(
        unit.contains("ExecStart=/opt/pns/bin/pns run --source live"),
        "{unit}"
    );
    // Documentation= names the installed guide.
    assert!(
        unit.contains("file:/opt/pns/share/doc/pns/docs/deployment.md"),
        "{unit}"
    );
    // Staging creates no user: a package has none, its sysusers.d file does.
    assert!(!stage.join("etc/passwd").exists());
    assert!(
        !text.contains("useradd") && !text.contains("systemd-sysusers"),
        "{text}"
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

/// The `name:x:uid:gid:...` line of `name` in an `/etc/passwd` or
/// `/etc/group` text.
fn entry<'a>(text: &'a str, name: &str) -> Option<Vec<&'a str>> {
    text.lines()
        .map(|l| l.split(':').collect::<Vec<_>>())
        .find(|fields| fields.first() == Some(&name))
}

#[test]
fn deploy_the_user_and_its_directories_come_from_sysusers_and_tmpfiles() {
    if !common::on_path("systemd-sysusers") || !common::on_path("systemd-tmpfiles") {
        eprintln!(
            "SKIPPED deploy_the_user_and_its_directories_come_from_sysusers_and_tmpfiles: no systemd-sysusers or systemd-tmpfiles on this machine"
        );
        return;
    }
    let sb = Sandbox::new("sysusers");
    let stage = sb.path("stage");
    let (ok, text) = install(&stage, &[]);
    assert!(ok, "{text}");
    // What a package's install (or the first boot) does, into the staged
    // tree instead of the machine's.
    let apply = |program: &str, args: &[&str], file: &str| {
        let out = Command::new(program)
            .arg(format!("--root={}", stage.display()))
            .args(args)
            .arg(stage.join(file))
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{program}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    apply("systemd-sysusers", &[], "etc/sysusers.d/pns.conf");
    let passwd = std::fs::read_to_string(stage.join("etc/passwd")).unwrap();
    let group = std::fs::read_to_string(stage.join("etc/group")).unwrap();
    let pns = entry(&passwd, "pns").unwrap_or_else(|| panic!("no pns in {passwd}"));
    // A system user (uid below 1000) with a group of its own, no login.
    let uid: u32 = pns[2].parse().unwrap();
    assert!(uid > 0 && uid < 1000, "{pns:?}");
    assert_eq!(pns[5], "/var/lib/pns");
    assert!(pns[6].ends_with("nologin"), "{pns:?}");
    assert_eq!(entry(&group, "pns").unwrap()[2], pns[3]);
    for g in ["iio", "dialout"] {
        let members = entry(&group, g).unwrap_or_else(|| panic!("no {g} in {group}"))[3];
        assert!(members.split(',').any(|m| m == "pns"), "{g}: {members}");
    }
    if !nix::unistd::geteuid().is_root() {
        eprintln!(
            "SKIPPED the tmpfiles.d part of deploy_the_user_and_its_directories_come_from_sysusers_and_tmpfiles: giving the directories to pns needs root"
        );
        return;
    }
    apply("systemd-tmpfiles", &["--create"], "etc/tmpfiles.d/pns.conf");
    use std::os::unix::fs::MetadataExt as _;
    for (dir, mode) in [
        ("var/lib/pns", 0o750),
        ("var/lib/pns/runs", 0o750),
        ("run/pns", 0o700),
    ] {
        let meta = std::fs::metadata(stage.join(dir)).unwrap();
        assert_eq!((meta.uid(), meta.mode() & 0o7777), (uid, mode), "{dir}");
    }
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
    // Enough run folders that a minute of failed starts keeps the walks.
    assert!(c.output.keep_runs >= 20);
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

#[test]
fn deploy_the_supervisor_starts_its_processes_through_the_configured_program_and_launcher() {
    let sb = Sandbox::new("launcher");
    // The program, under another name (as an installed copy would be), and
    // a launcher that notes each start before it execs what it is given
    // (as `qemu-aarch64 -L SYSROOT` does for an ARM build).
    let program = sb.path("pns-installed");
    std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_pns"), &program).unwrap();
    let starts = sb.path("starts.txt");
    let launcher = sb.path("launch.sh");
    std::fs::write(
        &launcher,
        format!("echo \"$@\" >> '{}'\nexec \"$@\"\n", starts.display()),
    )
    .unwrap();
    let config = sb.path("launcher.toml");
    std::fs::write(
        &config,
        format!(
            "[supervisor]\nprogram = \"{}\"\nlauncher = [\"/bin/sh\", \"{}\"]\n",
            program.display(),
            launcher.display()
        ),
    )
    .unwrap();
    let out = sb.path("out");
    let mut args = run_args("sim:stadium", "20", "max");
    args.extend(["--config", arg(&config)]);
    assert_success(&sb.run_out(&args, &out, Duration::from_secs(60)));
    let starts = std::fs::read_to_string(&starts).unwrap();
    let mut started: Vec<&str> = starts
        .lines()
        .map(|l| {
            let words: Vec<&str> = l.split_whitespace().collect();
            assert_eq!(words[0], arg(&program), "{l}");
            assert_eq!(words[1], "service", "{l}");
            words[2]
        })
        .collect();
    started.sort_unstable();
    assert_eq!(
        started,
        ["acquisition", "heading", "navigation"],
        "{starts}"
    );
    assert_eq!(summary(&out)["steps"].as_u64().map(|s| s > 5), Some(true));

    // A launcher word that is empty is refused, naming the setting.
    std::fs::write(
        &config,
        "[supervisor]\nlauncher = [\"qemu-aarch64\", \"\"]\n",
    )
    .unwrap();
    let refused = sb.run_out(&args, &sb.path("refused"), Duration::from_secs(30));
    assert_eq!(refused.status.code(), Some(2), "{}", stderr(&refused));
    assert!(
        stderr(&refused).contains("supervisor.launcher"),
        "{}",
        stderr(&refused)
    );
    sb.assert_clean();
}
