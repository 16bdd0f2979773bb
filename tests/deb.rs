//! The Debian package on a clean system. `tools/deb.sh` builds
//! `target/deb/pns_<version>-1_<arch>.deb` for this machine and
//! `tools/deb-chroot.sh` a clean Debian bookworm (debootstrap: minbase and
//! systemd) at `target/deb/root`; each case installs the package into a
//! fresh copy of that system with `dpkg -i`, in a chroot:
//!
//! - what the package puts there: the binary, `/etc/pns` as conffiles (the
//!   shipped `pns.toml` the packaged binary's `pns config`), the
//!   unit enabled, the user and groups of its sysusers.d file, the
//!   directories of its tmpfiles.d file, the udev rule, completions and the
//!   manual, and `systemd-analyze verify` of the installed unit;
//! - `pns.service` starts. systemd cannot be PID 1 here, so the test does
//!   what systemd does with the installed unit: its `ExecStart` as its
//!   `User`, `Group` and `SupplementaryGroups`, with its limits, in its
//!   `WorkingDirectory` with its `UMask` and `Environment`, its state and
//!   runtime directories made, and a notification socket. A drop-in, as
//!   `systemctl edit pns` writes one, puts the simulator in place of the
//!   live sensors a chroot does not have. READY=1, a running STATUS,
//!   STOPPING=1 and a clean exit on SIGTERM, and the run's folder under
//!   `/var/lib/pns/runs`, the unit's user's alone;
//! - an upgrade keeps an edited configuration file, silently when the
//!   package's own copy did not change, and with the new one beside it as
//!   `.dpkg-dist` when it did.
//!
//! It skips, saying why, when not run as root (chroot, mounts) or when the
//! package or the system has not been built (as in `.ci/run`: building
//! them takes cargo-deb, a release build and Debian's mirror).
//! `PNS_DEB` and `PNS_DEB_ROOT` name another package or system.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use common::notify::NotifySocket;
use common::watch::signal;
use common::*;
use nix::sys::signal::Signal;
use std::os::unix::fs::{MetadataExt as _, PermissionsExt as _};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

/// The package and the clean system, or why the test is skipped.
fn package_and_system() -> Result<(PathBuf, PathBuf), String> {
    if !nix::unistd::geteuid().is_root() {
        return Err("not root (dpkg in a chroot, and its mounts, need it)".to_owned());
    }
    let system = std::env::var_os("PNS_DEB_ROOT")
        .map_or_else(|| target_dir().join("deb/root"), PathBuf::from);
    if !system.join("var/lib/dpkg/status").is_file() {
        return Err(format!(
            "no clean Debian system at {} (make it with tools/deb-chroot.sh, or set PNS_DEB_ROOT)",
            system.display()
        ));
    }
    let package = match std::env::var_os("PNS_DEB") {
        Some(path) => PathBuf::from(path),
        None => {
            let arch = output_text(Command::new("dpkg").arg("--print-architecture"));
            let suffix = format!("_{}.deb", arch.trim());
            std::fs::read_dir(target_dir().join("deb"))
                .into_iter()
                .flatten()
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.to_string_lossy().ends_with(&suffix))
                .max_by_key(|p| p.metadata().and_then(|m| m.modified()).ok())
                .ok_or_else(|| {
                    format!(
                        "no pns_*{suffix} in {}/deb (build it with cargo build --release && tools/deb.sh, or set PNS_DEB)",
                        target_dir().display()
                    )
                })?
        }
    };
    if !package.is_file() {
        return Err(format!("no package at {}", package.display()));
    }
    Ok((package, system))
}

fn output_text(command: &mut Command) -> String {
    let out = command.output().unwrap();
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A fresh copy of the clean system with `/proc` and `/dev/shm` mounted
/// (iceoryx2's shared memory), unmounted and removed when dropped.
struct Chroot {
    root: PathBuf,
    mounts: Vec<PathBuf>,
}

impl Chroot {
    fn copy_of(system: &Path, sb: &Sandbox) -> Self {
        let root = sb.path("root");
        let copied = Command::new("cp")
            .arg("-a")
            .arg(system)
            .arg(&root)
            .status()
            .unwrap();
        assert!(copied.success(), "cp -a {}", system.display());
        let mut chroot = Self {
            root,
            mounts: Vec::new(),
        };
        chroot.mount(&["-t", "proc", "proc"], "proc");
        chroot.mount(&["-t", "tmpfs", "tmpfs"], "dev/shm");
        chroot
    }

    fn mount(&mut self, how: &[&str], at: &str) {
        let point = self.path(at);
        std::fs::create_dir_all(&point).unwrap();
        let out = Command::new("mount")
            .args(how)
            .arg(&point)
            .output()
            .unwrap();
        assert!(out.status.success(), "mount {at}: {}", stderr(&out));
        self.mounts.push(point);
    }

    /// A path of the system (`/etc/pns` is `etc/pns`).
    fn path(&self, inside: &str) -> PathBuf {
        self.root.join(inside.trim_start_matches('/'))
    }

    fn read(&self, inside: &str) -> String {
        std::fs::read_to_string(self.path(inside))
            .unwrap_or_else(|e| panic!("{inside} in the system: {e}"))
    }

    /// `chroot ROOT ARGS`.
    fn command(&self, args: &[&str]) -> Command {
        let mut c = Command::new("chroot");
        c.arg(&self.root).args(args);
        c.env_clear()
            .env("PATH", "/usr/sbin:/usr/bin:/sbin:/bin")
            .env("DEBIAN_FRONTEND", "noninteractive");
        c.stdin(Stdio::null());
        c
    }

    /// Runs `ARGS` in the system to its end; panics, with its output,
    /// unless it succeeds.
    fn run(&self, args: &[&str]) -> String {
        let out = self.command(args).output().unwrap();
        assert!(
            out.status.success(),
            "{args:?} in the system: {}\n{}",
            out.status,
            combined(&out)
        );
        combined(&out)
    }

    /// `dpkg -i` of `package` (copied into the system's /tmp).
    fn install(&self, package: &Path, options: &[&str]) -> String {
        let inside = format!("/tmp/{}", package.file_name().unwrap().to_string_lossy());
        std::fs::copy(package, self.path(&inside)).unwrap();
        let mut args = vec!["dpkg"];
        args.extend(options);
        args.extend(["-i", &inside]);
        self.run(&args)
    }

    /// `dpkg -i` of `package`, then what the first boot adds: the
    /// package's tmpfiles.d directories (its postinst makes them only where
    /// systemd runs; `systemd-tmpfiles-setup.service` does at boot).
    fn install_and_boot(&self, package: &Path) -> String {
        let log = self.install(package, &[]);
        self.run(&["systemd-tmpfiles", "--create", "pns.conf"]);
        log
    }

    /// The uid and gid of `user` in the system.
    fn ids(&self, user: &str) -> (u32, u32) {
        let line = self.run(&["getent", "passwd", user]);
        let fields: Vec<&str> = line.trim().split(':').collect();
        (fields[2].parse().unwrap(), fields[3].parse().unwrap())
    }
}

impl Drop for Chroot {
    fn drop(&mut self) {
        let mut unmounted = true;
        for point in self.mounts.iter().rev() {
            let ok = Command::new("umount")
                .arg(point)
                .status()
                .is_ok_and(|s| s.success());
            unmounted &= ok;
        }
        // Never remove a tree with something still mounted in it.
        if unmounted {
            let _ = std::fs::remove_dir_all(&self.root);
        }
    }
}

/// The package, a sandbox named after the test and a fresh copy of the
/// clean system in it; None, the reason said, when the test is skipped.
fn fresh_system(test: &str) -> Option<(PathBuf, Sandbox, Chroot)> {
    let (package, system) = package_and_system()
        .map_err(|why| eprintln!("skipped: {why}"))
        .ok()?;
    let sb = Sandbox::new(test);
    let root = Chroot::copy_of(&system, &sb);
    Some((package, sb, root))
}

fn combined(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// The `[Service]` settings of a unit and its drop-ins, in the order
/// systemd reads them.
fn service_settings(files: &[String]) -> Vec<(String, String)> {
    let mut settings = Vec::new();
    for text in files {
        let mut in_service = false;
        for line in text.lines().map(str::trim) {
            if line.starts_with('[') {
                in_service = line == "[Service]";
            } else if in_service
                && !line.starts_with('#')
                && let Some((key, value)) = line.split_once('=')
            {
                settings.push((key.trim().to_owned(), value.trim().to_owned()));
            }
        }
    }
    settings
}

/// The value of `key` systemd uses: the last one.
fn setting<'a>(settings: &'a [(String, String)], key: &str) -> Option<&'a str> {
    settings
        .iter()
        .rev()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v.as_str())
}

/// The values of a list setting, an empty assignment clearing it.
fn list<'a>(settings: &'a [(String, String)], key: &str) -> Vec<&'a str> {
    let mut values = Vec::new();
    for (k, v) in settings {
        if k == key {
            if v.is_empty() {
                values.clear();
            } else {
                values.extend(v.split_whitespace());
            }
        }
    }
    values
}

#[test]
fn the_package_installs_everything_a_wearable_needs() {
    let Some((package, _sb, root)) = fresh_system("debinstall") else {
        return;
    };
    let log = root.install_and_boot(&package);
    eprintln!("dpkg -i {}:\n{log}", package.display());
    assert!(!log.contains("warning"), "dpkg warned:\n{log}");

    let version = root.run(&["pns", "--version"]);
    assert!(version.starts_with("pns "), "{version}");
    let conffiles = root.run(&["dpkg-query", "-W", "-f=${Conffiles}", "pns"]);
    for file in [
        "/etc/pns/pns.toml",
        "/etc/pns/wearable.toml",
        "/etc/pns/iceoryx2.toml",
        "/etc/iceoryx2/iceoryx2.toml",
    ] {
        assert!(
            conffiles.contains(file),
            "{file} is no conffile:\n{conffiles}"
        );
        assert!(root.path(file).is_file(), "{file} missing");
    }
    // The installed configuration is the one the installed binary writes
    // (its defaults, every key documented).
    assert!(
        root.read("/etc/pns/pns.toml") == root.run(&["pns", "config"]),
        "/etc/pns/pns.toml is not the packaged binary's `pns config`"
    );
    let unit = root.read("/usr/lib/systemd/system/pns.service");
    assert!(unit.contains("\nExecStart=/usr/bin/pns run "), "{unit}");
    let wants = root.path("/etc/systemd/system/multi-user.target.wants/pns.service");
    assert!(
        wants.symlink_metadata().is_ok(),
        "pns.service is not enabled"
    );
    for file in [
        "/usr/lib/udev/rules.d/90-pns-iio.rules",
        "/usr/share/bash-completion/completions/pns",
        "/usr/share/man/man1/pns.1.gz",
        "/usr/share/doc/pns/docs/deployment.md",
    ] {
        assert!(root.path(file).is_file(), "{file} missing");
    }

    // sysusers.d: the user, and the groups the unit names; tmpfiles.d: its
    // directories, its own.
    let (uid, gid) = root.ids("pns");
    for group in list(
        &service_settings(std::slice::from_ref(&unit)),
        "SupplementaryGroups",
    ) {
        root.run(&["getent", "group", group]);
    }
    for (dir, mode) in [
        ("/var/lib/pns", 0o750),
        ("/var/lib/pns/runs", 0o750),
        ("/run/pns", 0o700),
    ] {
        let meta = root.path(dir).metadata().unwrap();
        assert_eq!((meta.uid(), meta.gid()), (uid, gid), "{dir}'s owner");
        assert_eq!(meta.permissions().mode() & 0o7777, mode, "{dir}'s mode");
    }

    // The unit as installed, checked in the system it runs in (its
    // ExecStart exists there).
    let verify = root
        .command(&["systemd-analyze", "verify", "--man=no", "pns.service"])
        .output()
        .unwrap();
    let about_ours: Vec<String> = combined(&verify)
        .lines()
        .filter(|l| l.contains("pns.service"))
        .map(str::to_owned)
        .collect();
    assert!(
        verify.status.success() && about_ours.is_empty(),
        "systemd-analyze verify: {}\n{}",
        verify.status,
        combined(&verify)
    );
}

#[test]
fn pns_service_starts_from_the_package_as_systemd_would_start_it() {
    let Some((package, sb, root)) = fresh_system("debstart") else {
        return;
    };
    root.install_and_boot(&package);
    // What `systemctl edit pns` would write on a bench without sensors.
    let dropin = "/etc/systemd/system/pns.service.d/simulator.conf";
    std::fs::create_dir_all(root.path(dropin).parent().unwrap()).unwrap();
    let unit = root.read("/usr/lib/systemd/system/pns.service");
    let live = "--source live";
    assert!(unit.contains(live), "{unit}");
    let exec = setting(&service_settings(std::slice::from_ref(&unit)), "ExecStart")
        .unwrap()
        .replace(live, "--source sim:stadium --seed 2");
    std::fs::write(
        root.path(dropin),
        format!("[Service]\nExecStart=\nExecStart={exec}\n"),
    )
    .unwrap();
    let settings = service_settings(&[unit, root.read(dropin)]);

    // The unit's directories, as systemd makes them.
    let user = setting(&settings, "User").unwrap();
    let group = setting(&settings, "Group").unwrap();
    for (dir, mode, under) in [
        ("StateDirectory", "StateDirectoryMode", "/var/lib"),
        ("RuntimeDirectory", "RuntimeDirectoryMode", "/run"),
    ] {
        let name = setting(&settings, dir).unwrap();
        let mode = setting(&settings, mode).unwrap_or("0755");
        let owner = ["-o", user, "-g", group, "-m", mode];
        let path = format!("{under}/{name}");
        let mut args = vec!["install", "-d"];
        args.extend(owner);
        args.push(&path);
        root.run(&args);
    }
    let notify = NotifySocket::bind_at(root.path("/run/pns-notify.sock"));
    // The unit's limits, where this machine lets root raise them (a
    // container without CAP_SYS_RESOURCE does not: pns then warns that its
    // real-time settings are refused and runs on, as `[rt] required =
    // false` in wearable.toml says).
    let mut start = Command::new("prlimit");
    for (key, option) in [("LimitRTPRIO", "rtprio"), ("LimitMEMLOCK", "memlock")] {
        if let Some(value) = setting(&settings, key) {
            let limit = format!("--{option}={}", value.replace("infinity", "unlimited"));
            let allowed = Command::new("prlimit")
                .args([limit.as_str(), "true"])
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success());
            if allowed {
                start.arg(limit);
            } else {
                eprintln!("{key}={value} not applied: this machine refuses to raise it");
            }
        }
    }
    start
        .arg("chroot")
        .arg(format!("--userspec={user}:{group}"))
        .arg(format!(
            "--groups={}",
            list(&settings, "SupplementaryGroups").join(",")
        ))
        .arg(&root.root)
        .args([
            "/bin/sh",
            "-c",
            "cd \"$1\" && umask \"$2\" && shift 2 && exec \"$@\"",
        ])
        .arg("sh")
        .arg(setting(&settings, "WorkingDirectory").unwrap())
        .arg(setting(&settings, "UMask").unwrap_or("0022"))
        .args(list(&settings, "ExecStart"));
    start
        .env_clear()
        // systemd's PATH for a unit (prlimit and chroot find theirs in it too).
        .env("PATH", "/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin")
        .env("NOTIFY_SOCKET", "/run/pns-notify.sock");
    for assignment in list(&settings, "Environment") {
        let (key, value) = assignment.split_once('=').unwrap();
        start.env(key, value);
    }
    let log = sb.path("service.log");
    start
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&log).unwrap())
        .stderr(std::fs::File::create(sb.path("service.err")).unwrap());
    let mut service = start.spawn().unwrap();
    // prlimit and chroot exec, and so does sh: the pid is pns's.
    let pid = service.id();

    let service_err = || std::fs::read_to_string(sb.path("service.err")).unwrap_or_default();
    let ready = (0..600).any(|_| {
        std::thread::sleep(Duration::from_millis(100));
        let exited = service.try_wait().unwrap();
        assert!(
            exited.is_none(),
            "pns.service exited ({exited:?}):\n{}",
            service_err()
        );
        notify.seen().iter().any(|(_, l)| l == "READY=1")
    });
    assert!(ready, "no READY=1 within 60 s:\n{}", service_err());
    // Walking: a STATUS that counts a few steps ("running: 4 steps, …").
    let steps = |line: &str| -> Option<u64> {
        line.strip_prefix("STATUS=running: ")?
            .split_once(" steps")?
            .0
            .parse()
            .ok()
    };
    let running = (0..300).find_map(|_| {
        std::thread::sleep(Duration::from_millis(100));
        notify
            .seen()
            .into_iter()
            .find(|(_, l)| steps(l).is_some_and(|n| n >= 3))
    });
    signal(pid, Signal::SIGTERM);
    let status = wait_with_timeout_status(&mut service, Duration::from_secs(15));
    let seen = notify.stop();
    let lines: Vec<&str> = seen.iter().map(|(_, l)| l.as_str()).collect();
    let service_err = service_err();
    assert!(
        running.is_some(),
        "no running STATUS: {lines:?}\n{service_err}"
    );
    assert!(lines.contains(&"STOPPING=1"), "{lines:?}");
    // SuccessExitStatus=1: a stopped run exits 1, a clean stop here.
    let success: Vec<i32> = std::iter::once(0)
        .chain(
            list(&settings, "SuccessExitStatus")
                .iter()
                .filter_map(|s| s.parse().ok()),
        )
        .collect();
    assert!(
        status.code().is_some_and(|c| success.contains(&c)),
        "pns.service ended with {status}: {service_err}"
    );

    // The run's folder, the unit's user's alone.
    let (uid, _) = root.ids(user);
    let run = root.path("/var/lib/pns/runs/last");
    let summary_path = run.join("summary.json");
    let meta = summary_path
        .metadata()
        .unwrap_or_else(|e| panic!("{}: {e}\n{service_err}", summary_path.display()));
    assert_eq!(meta.uid(), uid, "summary.json's owner");
    assert_eq!(
        meta.permissions().mode() & 0o027,
        0,
        "summary.json is {:o}",
        meta.mode()
    );
    let summary = summary(&run);
    assert_eq!(summary["source"], "sim:stadium");
    assert!(summary["samples_in"].as_u64().unwrap() > 100, "{summary}");
}

/// Waits for `child` at most `timeout`, killing it after.
fn wait_with_timeout_status(
    child: &mut std::process::Child,
    timeout: Duration,
) -> std::process::ExitStatus {
    let start = std::time::Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if start.elapsed() > timeout {
            let _ = child.kill();
            let status = child.wait().unwrap();
            panic!("pns.service did not stop within {timeout:?} of SIGTERM ({status})");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A copy of `package` whose version has `suffix` added and, given
/// `wearable`, with another `/etc/pns/wearable.toml`: a later release, as an
/// upgrade meets it.
fn next_release(sb: &Sandbox, package: &Path, suffix: &str, wearable: Option<&str>) -> PathBuf {
    let tree = sb.path(suffix);
    let _ = std::fs::remove_dir_all(&tree);
    let unpacked = Command::new("dpkg-deb")
        .arg("-R")
        .arg(package)
        .arg(&tree)
        .status()
        .unwrap();
    assert!(unpacked.success());
    let control = tree.join("DEBIAN/control");
    let text = std::fs::read_to_string(&control).unwrap();
    let text: String = text
        .lines()
        .map(|l| match l.strip_prefix("Version: ") {
            Some(v) => format!("Version: {v}{suffix}\n"),
            None => format!("{l}\n"),
        })
        .collect();
    std::fs::write(&control, text).unwrap();
    if let Some(content) = wearable {
        std::fs::write(tree.join("etc/pns/wearable.toml"), content).unwrap();
    }
    let next = sb.path(&format!("pns{suffix}.deb"));
    let built = Command::new("dpkg-deb")
        .args(["--root-owner-group", "-b"])
        .arg(&tree)
        .arg(&next)
        .output()
        .unwrap();
    assert!(built.status.success(), "{}", combined(&built));
    next
}

#[test]
fn an_upgrade_keeps_an_edited_configuration() {
    let Some((package, sb, root)) = fresh_system("debupgrade") else {
        return;
    };
    root.install(&package, &[]);
    let wearable = "/etc/pns/wearable.toml";
    let shipped = root.read(wearable);
    let knob = "buffer_length = 256";
    assert!(shipped.contains(knob), "{shipped}");
    let edited = shipped.replace(knob, "buffer_length = 512 # edited on this unit");
    std::fs::write(root.path(wearable), &edited).unwrap();

    // The next release ships the same file: kept without a question.
    let log = root.install(&next_release(&sb, &package, "+next1", None), &[]);
    assert_eq!(root.read(wearable), edited, "{log}");
    let version = root.run(&["dpkg-query", "-W", "-f=${Version}", "pns"]);
    assert!(version.ends_with("+next1"), "{version}");

    // It ships a changed one: with dpkg's answer for unattended upgrades
    // (keep the local file), the edit stays and the new file lies beside.
    let changed = format!("{shipped}\n# a new release's default\n");
    let next = next_release(&sb, &package, "+next2", Some(&changed));
    let log = root.install(&next, &["--force-confdef", "--force-confold"]);
    assert_eq!(root.read(wearable), edited, "{log}");
    assert_eq!(
        root.read(&format!("{wearable}.dpkg-dist")),
        changed,
        "{log}"
    );
    // The edited file still loads.
    root.run(&["pns", "config", "--config", wearable]);
}
