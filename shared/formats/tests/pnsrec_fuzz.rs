//! `.pnsrec` under spoiled bytes (issue 18): one changed, dropped or
//! inserted byte anywhere, or a cut, gives either the records as written
//! (a cut at a record boundary: the ones before it) or an error naming the
//! file and the record; never a different record, never a panic. Fixed seed.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use pns_formats::pnsrec::{Reader, Writer};
use proptest::prelude::*;

/// (index, topic, receive time, payload) of every record.
type Records = Vec<(u64, u16, u64, Vec<u8>)>;

fn recording() -> Vec<u8> {
    let mut w = Writer::new(Vec::new()).unwrap();
    w.write(
        5,
        &pns_msgs::Session {
            imu_rate_hz: 100.0,
            ..pns_msgs::Session::default()
        },
    )
    .unwrap();
    for i in 0..40u64 {
        let imu = pns_msgs::Imu {
            header: pns_msgs::Header {
                seq: i,
                sensor_time_ns: i * 10_000_000,
                ..pns_msgs::Header::default()
            },
            acc_mps2: [0.1 * i as f64, 0.0, -9.81],
            mag_ut: [20.0, 0.0, 40.0],
            ..pns_msgs::Imu::default()
        };
        w.write(10 + 3 * i, &imu).unwrap();
    }
    w.finish().unwrap()
}

fn read(bytes: &[u8]) -> Result<Records, String> {
    let mut reader = Reader::new(bytes, "walk.pnsrec").map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    while let Some(r) = reader.next_record().map_err(|e| e.to_string())? {
        out.push((r.index, r.topic_id, r.recv_ns, r.payload.to_vec()));
    }
    Ok(out)
}

#[derive(Debug, Clone)]
enum Spoil {
    Flip(usize, u8),
    Drop(usize),
    Insert(usize, u8),
    Cut(usize),
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 2000,
        failure_persistence: None,
        rng_algorithm: proptest::test_runner::RngAlgorithm::ChaCha,
        rng_seed: proptest::test_runner::RngSeed::Fixed(18),
        ..ProptestConfig::default()
    })]

    #[test]
    fn a_spoiled_byte_is_an_error_naming_the_file_or_changes_nothing(
        spoil in prop_oneof![
            (any::<usize>(), 1u8..=255).prop_map(|(at, x)| Spoil::Flip(at, x)),
            any::<usize>().prop_map(Spoil::Drop),
            (any::<usize>(), any::<u8>()).prop_map(|(at, b)| Spoil::Insert(at, b)),
            any::<usize>().prop_map(Spoil::Cut),
        ]
    ) {
        let clean = recording();
        let whole = read(&clean).unwrap();
        let mut bytes = clean.clone();
        match spoil {
            Spoil::Flip(at, x) => { let at = at % bytes.len(); bytes[at] ^= x; }
            Spoil::Drop(at) => { bytes.remove(at % bytes.len()); }
            Spoil::Insert(at, b) => bytes.insert(at % (bytes.len() + 1), b),
            Spoil::Cut(at) => bytes.truncate(at % bytes.len()),
        }
        match read(&bytes) {
            Err(e) => prop_assert!(e.starts_with("walk.pnsrec"), "{e}"),
            Ok(records) => {
                // Only a cut at a record boundary (or an insert after the
                // last record, read as a cut record... which is refused)
                // reads: the records before it, unchanged.
                prop_assert!(records.len() <= whole.len());
                prop_assert_eq!(&records[..], &whole[..records.len()]);
                prop_assert!(matches!(spoil, Spoil::Cut(_)), "{:?} read as {} records", spoil, records.len());
            }
        }
    }
}
