//! The live IIO source against fake device trees built here: several scan
//! layouts decoded to SI values in the body frame, sysfs configuration,
//! several devices merged by timestamp, bad data flagged and counted,
//! clear errors naming the path, and a fake buffer streamed through the
//! whole multi-process pipeline (`pns run --source live`).

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use approx::assert_relative_eq;
use common::fake_iio::*;
use common::*;
use pns_acquisition::live::{LivePull, LiveSample, LiveSource};
use pns_config::PnsConfig;
use std::time::Duration;

fn settings(toml: &str) -> PnsConfig {
    PnsConfig::parse(toml, "test config").unwrap()
}

fn samples(source: &mut LiveSource) -> Vec<LiveSample> {
    let mut out = Vec::new();
    loop {
        match source.pull(Duration::from_millis(100)).unwrap() {
            LivePull::Sample(s) => out.push(s),
            LivePull::End => return out,
            LivePull::Idle => panic!("a file never idles"),
        }
    }
}

fn open_err(toml: &str) -> String {
    match LiveSource::open(&settings(toml).live) {
        Ok(_) => panic!("opened"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn iio_reads_16bit_little_endian_signed_scans_with_a_timestamp() {
    let sb = Sandbox::new("iiole");
    let tree = FakeIio::new(&sb.dir);
    tree.add(&imu_device());
    let mut w = ScanWriter::default();
    imu_scan(
        &mut w,
        [100, -200, 4096],
        [10, 20, -30],
        [2000, -1000, 4000],
        BOOT_NS,
    );
    imu_scan(
        &mut w,
        [-32768, 0, 32767],
        [0, 0, 0],
        [0, 0, 0],
        BOOT_NS + 10_000_000,
    );
    assert_eq!(
        w.bytes().len(),
        2 * 32,
        "18 bytes of channels, aligned to 24, + 8"
    );
    tree.buffer_file("iio:device0", w.bytes());
    let config = settings(&(tree.config() + IMU_ENTRY));

    let mut source = LiveSource::open(&config.live).unwrap();
    // Configured, but the buffer stays off until streaming starts.
    let d = "iio:device0";
    assert_eq!(tree.read(d, "buffer/enable"), "0");
    assert_eq!(tree.read(d, "buffer/length"), "64");
    assert_eq!(tree.read(d, "sampling_frequency"), "100");
    assert_eq!(tree.read(d, "current_timestamp_clock"), "monotonic");
    for stem in ["in_accel_x", "in_anglvel_z", "in_magn_y", "in_timestamp"] {
        assert_eq!(
            tree.read(d, &format!("scan_elements/{stem}_en")),
            "1",
            "{stem}"
        );
    }
    assert_eq!(tree.read(d, "scan_elements/in_voltage0_en"), "0");
    assert_eq!(source.nominal_rate_hz(), 100.0);

    let got = samples(&mut source);
    assert_eq!(tree.read(d, "buffer/enable"), "1");
    assert_eq!(got.len(), 2);
    let s = &got[0].raw;
    assert_eq!(s.t_ns, 0);
    // accel_axes = [x, -y, -z]
    assert_relative_eq!(s.acc_mps2[0], 100.0 * ACC_SCALE, epsilon = 1e-12);
    assert_relative_eq!(s.acc_mps2[1], 200.0 * ACC_SCALE, epsilon = 1e-12);
    assert_relative_eq!(s.acc_mps2[2], -4096.0 * ACC_SCALE, epsilon = 1e-12);
    assert_relative_eq!(s.gyro_radps[1], -20.0 * GYRO_SCALE, epsilon = 1e-12);
    assert_relative_eq!(s.gyro_radps[2], 30.0 * GYRO_SCALE, epsilon = 1e-12);
    // magn_axes = [y, x, -z], gauss → µT.
    assert_relative_eq!(s.mag_ut[0], -1000.0 * MAG_SCALE * 100.0, epsilon = 1e-9);
    assert_relative_eq!(s.mag_ut[1], 2000.0 * MAG_SCALE * 100.0, epsilon = 1e-9);
    assert_relative_eq!(s.mag_ut[2], -4000.0 * MAG_SCALE * 100.0, epsilon = 1e-9);
    assert!(s.temperature_c.is_nan() && s.pressure_pa.is_none() && s.gnss.is_none());
    assert!(!got[0].saturated);
    // Time is relative to the first scan; full-scale raw values are saturated.
    assert_eq!(got[1].raw.t_ns, 10_000_000);
    assert!(got[1].saturated);
    assert_eq!(source.rejected(), 0);
    drop(source);
    assert_eq!(
        tree.read(d, "buffer/enable"),
        "0",
        "buffer switched off again"
    );
}

#[test]
fn iio_reads_big_endian_unsigned_shifted_scans_with_offset_and_no_timestamp() {
    let sb = Sandbox::new("iiobe");
    let tree = FakeIio::new(&sb.dir);
    let be = "be:u12/16>>4";
    let mut device = Device::new(1, "fake-acc").attr("in_accel_scale", "0.0098");
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        let mut c = chan(&format!("in_accel_{axis}"), k as u32, be);
        c.offset = Some("-2048".to_owned());
        device = device.with(c);
    }
    device.sampling_frequency = Some("50.000000".to_owned());
    tree.add(&device);
    let mut w = ScanWriter::default();
    for k in 0..3 {
        w.put(be, 2048 + 100 * k)
            .put(be, 2048 - 1000)
            .put(be, 4095)
            .end();
    }
    assert_eq!(w.bytes().len(), 3 * 6);
    tree.buffer_file("iio:device1", w.bytes());
    let config = settings(&(tree.config() + "[[live.iio.devices]]\nname = \"iio:device1\"\n"));
    let mut source = LiveSource::open(&config.live).unwrap();
    let got = samples(&mut source);
    assert_eq!(got.len(), 3);
    for (k, s) in got.iter().enumerate() {
        // No timestamp channel: the scan count at 50 Hz.
        assert_eq!(s.raw.t_ns, k as u64 * 20_000_000);
        assert_relative_eq!(
            s.raw.acc_mps2[0],
            100.0 * k as f64 * 0.0098,
            epsilon = 1e-12
        );
        assert_relative_eq!(s.raw.acc_mps2[1], -1000.0 * 0.0098, epsilon = 1e-12);
        assert_relative_eq!(s.raw.acc_mps2[2], 2047.0 * 0.0098, epsilon = 1e-12);
        // An unsigned 12-bit value at 4095 is at its limit.
        assert!(s.saturated);
        // No gyroscope anywhere: NaN, which the pipeline flags invalid.
        assert!(s.raw.gyro_radps[0].is_nan());
    }
}

#[test]
fn iio_merges_a_barometer_and_a_magnetometer_device_by_timestamp() {
    let sb = Sandbox::new("iiomerge");
    let tree = FakeIio::new(&sb.dir);
    let imu = with_accel_gyro(Device::new(0, "acc-gyro"))
        .with(chan("in_timestamp", 6, TS))
        .attr("in_accel_scale", &ACC_SCALE.to_string())
        .attr("in_anglvel_scale", &GYRO_SCALE.to_string());
    let mut pressure = chan("in_pressure", 0, "le:u32/32>>0");
    pressure.scale = Some("0.00000390625".to_owned()); // kPa per LSB: 1/256 Pa
    let mut baro = Device::new(1, "baro")
        .with(pressure)
        .with(chan("in_temp", 1, S16))
        .with(chan("in_timestamp", 2, TS))
        .attr("in_temp_scale", "10");
    baro.sampling_frequency = Some("25".to_owned());
    let m12 = "be:s12/16>>4";
    let mag = Device::new(2, "mag")
        .with(chan("in_magn_x", 0, m12))
        .with(chan("in_magn_y", 1, m12))
        .with(chan("in_magn_z", 2, m12))
        .with(chan("in_timestamp", 3, TS))
        .attr("in_magn_scale", "0.0015");
    for d in [&imu, &baro, &mag] {
        tree.add(d);
    }
    let mut w = ScanWriter::default();
    for k in 0..10i64 {
        for v in [0, 0, -4096, 0, 0, 0] {
            w.put(S16, v);
        }
        w.put(TS, BOOT_NS + k * 10_000_000).end();
    }
    tree.buffer_file("iio:device0", w.bytes());
    let mut w = ScanWriter::default();
    for k in 0..3i64 {
        w.put("le:u32/32>>0", (96_000 + 10 * k) * 256)
            .put(S16, 2000 + k)
            .put(TS, BOOT_NS + k * 40_000_000)
            .end();
    }
    tree.buffer_file("iio:device1", w.bytes());
    let mut w = ScanWriter::default();
    for k in 0..5i64 {
        w.put(m12, 100 + k)
            .put(m12, -200)
            .put(m12, 300)
            .put(TS, BOOT_NS + k * 20_000_000)
            .end();
    }
    tree.buffer_file("iio:device2", w.bytes());
    // The barometer is listed first: the first device with an accelerometer clocks.
    let config = settings(
        &(tree.config()
            + "[[live.iio.devices]]\nname = \"baro\"\n[[live.iio.devices]]\nname = \"acc-gyro\"\n[[live.iio.devices]]\nname = \"mag\"\n"),
    );
    let mut source = LiveSource::open(&config.live).unwrap();
    let got = samples(&mut source);
    assert_eq!(got.len(), 10);
    for (k, s) in got.iter().enumerate() {
        let t_ms = 10 * k as i64;
        assert_eq!(s.raw.t_ns, t_ms as u64 * 1_000_000);
        // The newest magnetometer scan at or before this sample.
        let m = (t_ms / 20).min(4);
        assert_relative_eq!(
            s.raw.mag_ut[0],
            (100 + m) as f64 * 0.0015 * 100.0,
            epsilon = 1e-9
        );
        assert_relative_eq!(s.raw.mag_ut[1], -200.0 * 0.0015 * 100.0, epsilon = 1e-9);
        // Pressure travels once, on the first sample at or after it was measured.
        if t_ms % 40 == 0 {
            let p = s
                .raw
                .pressure_pa
                .unwrap_or_else(|| panic!("no pressure at {t_ms} ms"));
            assert_relative_eq!(p, (96_000 + 10 * (t_ms / 40)) as f64, epsilon = 1e-6);
        } else {
            assert_eq!(s.raw.pressure_pa, None, "at {t_ms} ms");
        }
        assert_relative_eq!(
            s.raw.temperature_c,
            (2000 + (t_ms / 40)) as f64 * 0.01,
            epsilon = 1e-9
        );
    }
}

#[test]
fn iio_a_truncated_scan_is_a_flagged_counted_sample() {
    let sb = Sandbox::new("iioshort");
    let tree = FakeIio::new(&sb.dir);
    tree.add(&imu_device());
    let mut w = ScanWriter::default();
    for k in 0..2 {
        imu_scan(
            &mut w,
            [0, 0, -4096],
            [0; 3],
            [100; 3],
            BOOT_NS + k * 10_000_000,
        );
    }
    let mut bytes = w.bytes().to_vec();
    bytes.extend_from_slice(&[1, 2, 3, 4, 5, 6, 7, 8, 9, 10]);
    let char_dev = tree.buffer_file("iio:device0", &bytes);
    let mut source = LiveSource::open(&settings(&(tree.config() + IMU_ENTRY)).live).unwrap();
    let got = samples(&mut source);
    assert_eq!(got.len(), 3, "the truncated scan keeps its slot");
    assert!(got[2].raw.acc_mps2.iter().all(|a| a.is_nan()));
    assert_eq!(
        got[2].raw.t_ns, 20_000_000,
        "one period after the last good scan"
    );
    assert_eq!(source.rejected(), 1);
    let message = &source.rejected_messages()[0];
    assert!(
        message.contains(&char_dev.display().to_string()),
        "{message}"
    );
    assert!(
        message.contains("truncated scan: 10 of 32 bytes"),
        "{message}"
    );
}

#[test]
fn iio_a_timestamp_that_goes_back_is_a_flagged_counted_sample() {
    let sb = Sandbox::new("iioback");
    let tree = FakeIio::new(&sb.dir);
    tree.add(&imu_device());
    let mut w = ScanWriter::default();
    for t_ms in [0, 10, 5, 30] {
        imu_scan(
            &mut w,
            [0, 0, -4096],
            [0; 3],
            [100; 3],
            BOOT_NS + t_ms * 1_000_000,
        );
    }
    tree.buffer_file("iio:device0", w.bytes());
    let mut source = LiveSource::open(&settings(&(tree.config() + IMU_ENTRY)).live).unwrap();
    let got = samples(&mut source);
    let times: Vec<u64> = got.iter().map(|s| s.raw.t_ns / 1_000_000).collect();
    assert_eq!(times, vec![0, 10, 20, 30]);
    assert!(got[2].raw.gyro_radps[0].is_nan() && got[3].raw.gyro_radps[0] == 0.0);
    assert_eq!(source.rejected(), 1);
    assert!(source.rejected_messages()[0].contains("does not advance"));
}

#[test]
fn iio_a_missing_device_names_the_root_and_what_is_there() {
    let sb = Sandbox::new("iionodev");
    let tree = FakeIio::new(&sb.dir);
    tree.add(&imu_device());
    let message = open_err(&(tree.config() + "[[live.iio.devices]]\nname = \"bmi160\"\n"));
    assert!(message.contains("\"bmi160\""), "{message}");
    assert!(
        message.contains(&tree.sys.display().to_string()),
        "{message}"
    );
    assert!(message.contains("iio:device0 (fake-imu)"), "{message}");

    // No character device for it.
    let message = open_err(&(tree.config() + IMU_ENTRY));
    let char_dev = tree.dev.join("iio:device0").display().to_string();
    assert!(
        message.starts_with(&format!("{char_dev}: cannot open:")),
        "{message}"
    );

    // No sysfs root at all.
    let gone = sb.path("no-sysfs");
    let message = open_err(&format!(
        "[live.iio]\nsysfs_root = {:?}\n{IMU_ENTRY}",
        gone.display().to_string()
    ));
    assert!(
        message.starts_with(&format!(
            "{}: cannot list the IIO devices in",
            gone.display()
        )),
        "{message}"
    );
    // And no device configured.
    assert!(open_err("").contains("live.iio.devices"));
}

#[test]
fn iio_a_malformed_sysfs_value_names_its_path() {
    let sb = Sandbox::new("iiobadsysfs");
    let tree = FakeIio::new(&sb.dir);
    tree.add(&imu_device());
    tree.buffer_file("iio:device0", &[]);
    let dir = tree.dir("iio:device0");
    for (file, content, expected) in [
        ("in_accel_scale", "abc", "is not a number"),
        (
            "scan_elements/in_accel_y_type",
            "le:s16",
            "is not a scan type",
        ),
        (
            "scan_elements/in_magn_z_index",
            "first",
            "is not a scan index",
        ),
        // With sampling_frequency_hz = 0 the device's own rate is read.
        ("sampling_frequency", "fast", "is not a number"),
    ] {
        let path = dir.join(file);
        let good = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, content).unwrap();
        let message = open_err(&(tree.config() + "[[live.iio.devices]]\nname = \"fake-imu\"\n"));
        assert!(
            message.starts_with(&format!("{}: {content:?} {expected}", path.display())),
            "{file}: {message}"
        );
        std::fs::write(&path, good).unwrap();
    }
    // Two channels on one scan index.
    std::fs::write(dir.join("scan_elements/in_accel_y_index"), "0").unwrap();
    let message = open_err(&(tree.config() + IMU_ENTRY));
    assert!(
        message.contains("scan_elements: two channels have scan index 0"),
        "{message}"
    );
}

#[test]
fn iio_a_permission_error_names_the_path() {
    use std::os::unix::fs::PermissionsExt as _;
    let sb = Sandbox::new("iioperm");
    let tree = FakeIio::new(&sb.dir);
    tree.add(&imu_device());
    tree.buffer_file("iio:device0", &[]);
    let enable = tree.dir("iio:device0").join("buffer/enable");
    std::fs::set_permissions(&enable, std::fs::Permissions::from_mode(0o000)).unwrap();
    if std::fs::OpenOptions::new()
        .write(true)
        .open(&enable)
        .is_ok()
    {
        // Root (CAP_DAC_OVERRIDE) ignores file modes: there is no denial to observe.
        eprintln!(
            "SKIPPED iio_a_permission_error_names_the_path: running with CAP_DAC_OVERRIDE (root), a mode-000 file is still writable"
        );
        return;
    }
    let message = open_err(&(tree.config() + IMU_ENTRY));
    assert!(
        message.starts_with(&format!(
            "{}: cannot write: Permission denied",
            enable.display()
        )),
        "{message}"
    );
}

#[test]
fn iio_live_run_without_its_device_fails_naming_the_path() {
    let sb = Sandbox::new("iiorunerr");
    let tree = FakeIio::new(&sb.dir);
    let config = sb.path("live.toml");
    std::fs::write(&config, tree.config() + IMU_ENTRY).unwrap();
    let out = sb.run_out(
        &["run", "--config", arg(&config), "--source", "live"],
        &sb.path("run"),
        Duration::from_secs(60),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains(&format!(
            "no IIO device \"fake-imu\" under {}",
            tree.sys.display()
        )),
        "{stderr}"
    );
    sb.assert_clean();
}

/// The stadium walk of the simulator as IIO scans: a 16-bit IMU whose
/// axes are x forward, y left, z up, and a barometer device of its own.
fn stadium_as_iio(tree: &FakeIio, duration_s: f64) -> usize {
    use pns_sim::{Scenario, SimSettings, Simulator};
    // No GNSS: the live run has none either.
    let mut settings = SimSettings::default();
    settings.gnss.enabled = false;
    let sim = Simulator::new(Scenario::Stadium, &settings, 1).unwrap();
    let limit = (duration_s * 1e9) as u64;
    let mut imu = ScanWriter::default();
    let mut baro = ScanWriter::default();
    let mut scans = 0;
    let q = |v: f64, scale: f64| (v / scale).round().clamp(-32768.0, 32767.0) as i64;
    for o in sim {
        let s = o.sample;
        if s.t_ns > limit {
            break;
        }
        // FRD → device: the inverses of the axis maps of IMU_ENTRY,
        // [x, -y, -z] for accel and gyro, [y, x, -z] for the magnetometer.
        let dev = |v: [f64; 3]| [v[0], -v[1], -v[2]];
        let (a, g) = (dev(s.acc_mps2), dev(s.gyro_radps));
        let m = [s.mag_ut[1], s.mag_ut[0], -s.mag_ut[2]];
        imu_scan(
            &mut imu,
            a.map(|x| q(x, ACC_SCALE)),
            g.map(|x| q(x, GYRO_SCALE)),
            m.map(|x| q(x / 100.0, MAG_SCALE)),
            BOOT_NS + s.t_ns as i64,
        );
        if let Some(p) = s.pressure_pa {
            baro.put("le:u32/32>>0", (p * 256.0).round() as i64)
                .put(TS, BOOT_NS + s.t_ns as i64)
                .end();
        }
        scans += 1;
    }
    tree.buffer_file("iio:device0", imu.bytes());
    tree.buffer_file("iio:device1", baro.bytes());
    scans
}

#[test]
fn iio_live_run_streams_a_fake_buffer_through_the_whole_pipeline() {
    let sb = Sandbox::new("iiopipeline");
    let tree = FakeIio::new(&sb.dir);
    let mut p = chan("in_pressure", 0, "le:u32/32>>0");
    p.scale = Some("0.00000390625".to_owned());
    let baro = Device::new(1, "fake-baro")
        .with(p)
        .with(chan("in_timestamp", 1, TS));
    tree.add(&imu_device());
    tree.add(&baro);
    let duration = 120.0;
    let scans = stadium_as_iio(&tree, duration);
    let sim = SimSettingsRef::default();
    let config = sb.path("live.toml");
    std::fs::write(
        &config,
        format!(
            "[live]\nreference_lat_deg = {}\nreference_lon_deg = {}\nreference_alt_m = {}\ndeclination_deg = {}\n{}{IMU_ENTRY}[[live.iio.devices]]\nname = \"fake-baro\"\n",
            sim.lat, sim.lon, sim.alt, sim.declination,
            tree.config()
        ),
    )
    .unwrap();
    let live_out = sb.path("live");
    let result = sb.run_out(
        &[
            "run",
            "--config",
            arg(&config),
            "--source",
            "live",
            "--speed",
            "max",
        ],
        &live_out,
        Duration::from_secs(120),
    );
    assert_success(&result);
    let live = summary(&live_out);
    assert_eq!(live["source"], "live");
    assert_eq!(live["samples_in"].as_u64().unwrap(), scans as u64);
    assert_eq!(live["rows_rejected"], 0);
    assert_eq!(live["samples_dropped"], 0);
    assert_eq!(live["processes"]["acquisition"]["final_state"], "finished");

    // The same walk from the simulator: only 16-bit quantisation differs.
    let sim_out = sb.path("sim");
    let sim_config = sb.path("sim.toml");
    std::fs::write(&sim_config, "[sim.gnss]\nenabled = false\n").unwrap();
    let duration = duration.to_string();
    let head = [
        "run",
        "--config",
        arg(&sim_config),
        "--source",
        "sim:stadium",
    ];
    let result = sb.run_out(
        &[&head[..], &["--duration", &duration, "--speed", "max"]].concat(),
        &sim_out,
        Duration::from_secs(120),
    );
    assert_success(&result);
    let reference = summary(&sim_out);
    let steps = |s: &serde_json::Value| s["steps"].as_i64().unwrap();
    let f = |s: &serde_json::Value, k: &str| s[k].as_f64().unwrap();
    assert!(steps(&reference) > 40, "{reference}");
    assert_eq!(steps(&live), steps(&reference));
    let distance = f(&reference, "distance_m");
    eprintln!(
        "live vs sim: steps {} / {}, distance {:.3} / {:.3} m, end E {:.3} / {:.3}, N {:.3} / {:.3} m",
        steps(&live),
        steps(&reference),
        f(&live, "distance_m"),
        distance,
        f(&live, "end_east_m"),
        f(&reference, "end_east_m"),
        f(&live, "end_north_m"),
        f(&reference, "end_north_m")
    );
    assert!(
        (f(&live, "distance_m") - distance).abs() < 0.005 * distance,
        "live {live}\nsim {reference}"
    );
    let end_gap = (f(&live, "end_east_m") - f(&reference, "end_east_m"))
        .hypot(f(&live, "end_north_m") - f(&reference, "end_north_m"));
    assert!(
        end_gap < 0.5,
        "end points {end_gap:.2} m apart over {distance:.1} m"
    );
    let (header, rows) = read_csv(&live_out.join("track.csv"));
    assert_eq!(header[0], "t_s");
    assert_eq!(rows.len() as i64, steps(&live));
    // The reference point gives the track lat/lon near it.
    let lat: f64 = rows.last().unwrap()[4].parse().unwrap();
    assert!((lat - sim.lat).abs() < 0.01, "lat {lat}");
    sb.assert_clean();
}

/// The simulator's default reference point and declination.
struct SimSettingsRef {
    lat: f64,
    lon: f64,
    alt: f64,
    declination: f64,
}

impl Default for SimSettingsRef {
    fn default() -> Self {
        let s = pns_sim::SimSettings::default();
        Self {
            lat: s.reference_lat_deg,
            lon: s.reference_lon_deg,
            alt: s.reference_alt_m,
            declination: s.mag.declination_deg,
        }
    }
}

#[test]
fn iio_with_a_serial_nmea_receiver_fixes_join_the_next_samples() {
    use std::io::Write as _;
    let sb = Sandbox::new("iionmea");
    let tree = FakeIio::new(&sb.dir);
    tree.add(&imu_device());
    let imu_fifo = tree.buffer_fifo("iio:device0");
    let tty = sb.path("ttyGNSS");
    nix::unistd::mkfifo(&tty, nix::sys::stat::Mode::from_bits_truncate(0o600)).unwrap();
    // Held open for writing, so neither reader sees an end of stream.
    let rw = |p: &std::path::Path| {
        std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(p)
            .unwrap()
    };
    let (mut imu, mut receiver) = (rw(&imu_fifo), rw(&tty));
    let config = settings(&format!(
        "{}{IMU_ENTRY}[live.gnss]\nsource = \"nmea\"\nnmea_device = {:?}\nuere_m = 5.0\n",
        tree.config(),
        tty.display().to_string()
    ));
    let mut source = LiveSource::open(&config.live).unwrap();
    // The first two epochs of the gpsd test's log, as a receiver sends them.
    let log = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/walk.nmea"),
    )
    .unwrap();
    let sentences: Vec<&str> = log.lines().filter(|l| l.starts_with('$')).take(8).collect();
    receiver
        .write_all((sentences.join("\r\n") + "\r\n").as_bytes())
        .unwrap();
    let mut fixes = Vec::new();
    for k in 0..500 {
        let w = still_imu_scan(k);
        imu.write_all(w.bytes()).unwrap();
        if let LivePull::Sample(s) = source.pull(Duration::from_millis(100)).unwrap()
            && let Some(fix) = s.raw.gnss
        {
            fixes.push((fix, s.satellites, s.raw.t_ns));
        }
        if fixes.len() == 2 {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(fixes.len(), 2, "fixes from the NMEA receiver: {fixes:?}");
    let (first, sats, _) = fixes[0];
    assert_relative_eq!(first.lat_deg, 46.5191, epsilon = 3e-7);
    assert_relative_eq!(first.lon_deg, 6.5668, epsilon = 3e-7);
    assert_relative_eq!(first.alt_m, 452.3, epsilon = 1e-3);
    assert_eq!(sats, 9);
    // The first epoch's GST follows its GGA: HDOP × UERE; the second uses it.
    assert_relative_eq!(first.hacc_m, 0.9 * 5.0, epsilon = 1e-5);
    let (second, _, _) = fixes[1];
    assert_relative_eq!(second.hacc_m, 3.0, epsilon = 1e-5);
    assert!(second.lat_deg > first.lat_deg, "walking north");
    assert_eq!(
        source
            .gnss_stats()
            .unwrap()
            .fixes
            .load(std::sync::atomic::Ordering::Relaxed),
        2
    );
}
