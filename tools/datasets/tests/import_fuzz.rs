//! The importers under spoiled input (issue 18): one bad line of an IPIN
//! logfile or of a mapped CSV, whatever is wrong with it, costs at most
//! that line's samples, skipped and counted, and a row or two; any bytes
//! at all give an import or an error, never a panic. Fixed seeds.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use pns_datasets::import::ipin::{IpinOptions, import};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

const HEAD: &str = "% LogFile created by the 'GetSensorData' App for Android.\n\
% Date of creation: Wed Jun 14 10:00:58 GMT+02:00 2023\n\
% Model:                   \tSM-A520F\n";

/// 4 s of a phone at 50 Hz, each epoch a gyro, a magnetometer and an
/// accelerometer line, with a barometer, two GNSS fixes and a landmark.
fn logfile() -> Vec<String> {
    let mut lines: Vec<String> = HEAD.lines().map(String::from).collect();
    for k in 0..200u32 {
        let t = 0.02 * f64::from(k);
        let (a, s) = (t + 0.004 + 0.001 * f64::from(k % 3), 1000.0 + t);
        lines.push(format!("GYRO;{a:.4};{:.4};0.1;0.2;0.3;3", s - 0.002));
        lines.push(format!("MAGN;{a:.4};{:.4};-2.1;-34.1;-45.4;0", s - 0.001));
        lines.push(format!("ACCE;{a:.4};{s:.4};-1.0;8.26;6.2;3"));
        if k == 20 {
            lines.push("PRES;0.4;1000.4;976.2273;3".to_owned());
            lines.push("POSI;0.5;1;49.461316433032;11.110964442580;0;100".to_owned());
        }
        if k == 100 {
            lines.push(
                "GNSS;2.1;1686729678.0;49.461269;11.111049;346.0;79.5;9.0;0.1;22;19".to_owned(),
            );
        }
    }
    lines
}

fn bytes(lines: &[String], spoiled: Option<(usize, &[u8])>) -> Vec<u8> {
    let mut out = Vec::new();
    for (k, line) in lines.iter().enumerate() {
        match spoiled {
            Some((i, with)) if i == k => out.extend(with),
            _ => out.extend(line.as_bytes()),
        }
        out.push(b'\n');
    }
    out
}

fn spoil(line: &str) -> BoxedStrategy<Vec<u8>> {
    let fields: Vec<String> = line.split(';').map(String::from).collect();
    let n = fields.len();
    let value = prop_oneof![
        Just(b"NaN".to_vec()),
        Just(b"inf".to_vec()),
        Just(b"1e309".to_vec()),
        Just(b"-1e300".to_vec()),
        Just(Vec::new()),
        Just(b"1.2.3".to_vec()),
        proptest::collection::vec(any::<u8>(), 1..8),
    ];
    let line = line.as_bytes().to_vec();
    prop_oneof![
        (0..n, value).prop_map(move |(i, v)| {
            let mut f: Vec<Vec<u8>> = fields.iter().map(|f| f.as_bytes().to_vec()).collect();
            f[i] = v;
            f.join(&b";"[..])
        }),
        (0..line.len()).prop_map({
            let line = line.clone();
            move |cut| line[..cut].to_vec()
        }),
        proptest::collection::vec(any::<u8>(), 0..40),
    ]
    .boxed()
}

/// A runner of `cases` cases with the harness's fixed seed.
fn runner(cases: u32) -> TestRunner {
    TestRunner::new_with_rng(
        Config {
            cases,
            failure_persistence: None,
            ..Config::default()
        },
        TestRng::from_seed(RngAlgorithm::ChaCha, &[18; 32]),
    )
}

#[test]
fn one_spoiled_logfile_line_costs_at_most_that_line() {
    let lines = logfile();
    let options = IpinOptions::default();
    let base = import(&bytes(&lines, None)[..], "walk.txt", &options).unwrap();
    let base_rows = base.imported.rows.len();
    assert!(base_rows > 150, "{base_rows}");
    let mut runner = runner(256);
    let first = HEAD.lines().count();
    let spoiled = (first..lines.len()).prop_flat_map(|i| (Just(i), spoil(&lines[i])));
    runner
        .run(&spoiled, |(i, with)| {
            let text = bytes(&lines, Some((i, &with)));
            let why = format!(
                "line {} ({:?}) as {:?}",
                i + 1,
                lines[i],
                String::from_utf8_lossy(&with)
            );
            let out = import(&text[..], "walk.txt", &options);
            prop_assert!(out.is_ok(), "{why}: {:?}", out.err());
            let out = out.unwrap();
            let report = &out.imported.report;
            prop_assert!(report.bad.count <= 1, "{why}: {:?}", report.bad);
            let rows = out.imported.rows.len();
            prop_assert!(
                rows + 1 >= base_rows && rows <= base_rows + 1,
                "{why}: {rows} rows, not {base_rows}"
            );
            Ok(())
        })
        .unwrap_or_else(|e| panic!("{e}"));
}

proptest! {
    #![proptest_config(Config {
        cases: 512,
        failure_persistence: None,
        rng_seed: proptest::test_runner::RngSeed::Fixed(18),
        ..Config::default()
    })]

    #[test]
    fn any_bytes_give_an_import_or_an_error(text in proptest::collection::vec(any::<u8>(), 0..400)) {
        let _ = import(&text[..], "noise.txt", &IpinOptions::default());
    }

    #[test]
    fn any_logfile_like_lines_give_an_import_or_an_error(
        lines in proptest::collection::vec(
            ("(ACCE|GYRO|MAGN|PRES|GNSS|POSI|WIFI)", proptest::collection::vec("-?[0-9]{0,4}(\\.[0-9]{0,3})?(e[0-9]{1,3})?|NaN|inf", 0..8)),
            0..60,
        )
    ) {
        let text: String = lines
            .iter()
            .map(|(tag, values)| format!("{tag};{}\n", values.join(";")))
            .collect();
        let _ = import(text.as_bytes(), "lines.txt", &IpinOptions::default());
    }
}

/// A mapping of one CSV with every stream in its columns.
const MAPPING: &str = r#"
time = "time_ms"
time_unit = "ms"
axes = "x,y,z"
[acc]
columns = ["ax", "ay", "az"]
unit = "m/s^2"
[gyro]
columns = ["gx", "gy", "gz"]
unit = "rad/s"
[mag]
columns = ["mx", "my", "mz"]
unit = "uT"
"#;

fn mapped_csv() -> Vec<String> {
    let mut lines = vec!["time_ms,ax,ay,az,gx,gy,gz,mx,my,mz".to_owned()];
    for k in 0..300u32 {
        lines.push(format!(
            "{},0.1,0.2,-9.8,0.01,0.02,0.03,20.5,-3.1,40.2",
            10 * k
        ));
    }
    lines
}

fn import_mapped(text: String) -> Result<pns_datasets::import::Imported, String> {
    use pns_datasets::import::mapped_csv::{InMemory, Mapping, import};
    let mapping = Mapping::parse(MAPPING, "map.toml").map_err(|e| e.to_string())?;
    let files = InMemory {
        main: ("walk.csv".to_owned(), text),
        ..InMemory::default()
    };
    import(
        &files,
        &mapping,
        "map.toml",
        None,
        pns_datasets::import::BadRows::Skip,
    )
    .map_err(|e| e.to_string())
}

#[test]
fn one_spoiled_mapped_csv_line_costs_at_most_that_line() {
    let lines = mapped_csv();
    let base = import_mapped(lines.join("\n")).unwrap().rows.len();
    assert!(base > 250, "{base}");
    let mut runner = runner(256);
    let value = prop_oneof![
        Just("NaN".to_owned()),
        Just("inf".to_owned()),
        Just("1e309".to_owned()),
        Just(String::new()),
        Just("1.2.3".to_owned()),
        "[ -~]{1,8}",
    ];
    let spoiled = (1..lines.len(), 0usize..10, value);
    runner
        .run(&spoiled, |(i, column, v)| {
            let mut all = lines.clone();
            let mut fields: Vec<String> = all[i].split(',').map(String::from).collect();
            fields[column] = v.clone();
            all[i] = fields.join(",");
            let why = format!("line {} as {:?}", i + 1, all[i]);
            let out = import_mapped(all.join("\n"));
            prop_assert!(out.is_ok(), "{why}: {:?}", out.err());
            let out = out.unwrap();
            // The line carries three streams: each rejects its sample.
            let bad = &out.report.bad;
            prop_assert!(bad.count <= 3, "{why}: {bad:?}");
            prop_assert!(
                bad.kept.iter().all(|b| b.line == i as u64 + 1),
                "{why}: {bad:?}"
            );
            let rows = out.rows.len();
            prop_assert!(
                rows + 2 >= base && rows <= base + 1,
                "{why}: {rows} rows, not {base}"
            );
            Ok(())
        })
        .unwrap_or_else(|e| panic!("{e}"));
}
