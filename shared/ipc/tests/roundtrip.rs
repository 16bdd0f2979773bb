//! Every topic's layout makes a round trip through iceoryx2, on both the
//! inter-process and the in-process service variants.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use pns_ipc::{Delivery, Domain, Service, ipc, load_iceoryx2_config, local};
use pns_msgs::*;
use std::time::Duration;

/// Tests share one iceoryx2 domain, apart from any running system, and
/// keep out of each other's way with a service prefix of their own.
fn domain(test: &str, delivery: Delivery) -> Domain {
    let config = load_iceoryx2_config(None, Some("pnstest_")).unwrap();
    let prefix = format!("test{}/{test}/", std::process::id());
    Domain::new(config, &prefix, delivery, Duration::from_millis(200)).unwrap()
}

fn filled<M: Message>(mut m: M, seq_marker: u64) -> M {
    m.header_mut().sensor_time_ns = 1_000 + seq_marker;
    m.header_mut().origin_ns = 7;
    m
}

fn round_trip<S: Service, M: Message>(domain: &Domain, node: &pns_ipc::Node<S>, sample: M) {
    let service = domain.open::<S, M>(node).unwrap();
    assert_eq!(service.registered_type_name(), M::TYPE_NAME);
    let subscriber = service.subscriber().unwrap();
    let mut publisher = service.publisher().unwrap();
    for i in 0..3 {
        publisher.publish(filled(sample, i)).unwrap();
    }
    for i in 0..3 {
        let got = subscriber.receive().expect("sample");
        assert_eq!(got.header().seq, i);
        assert_eq!(got.header().sensor_time_ns, 1_000 + i);
        assert!(got.header().publish_ns > 0);
        let mut expected = filled(sample, i);
        *expected.header_mut() = *got.header();
        assert_eq!(got, expected, "{}", M::TOPIC);
    }
    assert!(subscriber.receive().is_none());
    assert_eq!(subscriber.lost(), 0);
}

fn every_topic<S: Service>(domain: &Domain) {
    let node = domain.node::<S>("roundtrip").unwrap();
    round_trip(
        domain,
        &node,
        Session {
            declination_deg: 2.5,
            reference_lat_deg: 46.5,
            reference_lon_deg: 6.5,
            reference_alt_m: 400.0,
            imu_rate_hz: 100.0,
            expected_field_ut: 47.8,
            expected_inclination_deg: 63.3,
            source: source_kind::SIMULATOR,
            ..Session::default()
        },
    );
    round_trip(
        domain,
        &node,
        Imu {
            acc_mps2: [0.1, -0.2, -9.81],
            gyro_radps: [0.01, 0.02, -0.03],
            mag_ut: [20.0, -3.0, 42.0],
            temperature_c: 24.5,
            status: imu_status::TIME_GAP,
            ..Imu::default()
        },
    );
    round_trip(
        domain,
        &node,
        Baro {
            pressure_pa: 96_000.5,
            temperature_c: 20.0,
            ..Baro::default()
        },
    );
    round_trip(
        domain,
        &node,
        Gnss {
            lat_deg: 46.5,
            lon_deg: 6.56,
            alt_m: 400.0,
            hacc_m: 3.0,
            vacc_m: 4.0,
            speed_mps: 1.4,
            course_deg: 90.0,
            fix_type: fix_type::FIX_3D,
            satellites: 9,
            ..Gnss::default()
        },
    );
    round_trip(
        domain,
        &node,
        Heading {
            azimuth_rad: 1.0,
            sigma_azimuth_rad: 0.05,
            mode: heading_mode::GYRO_BRIDGE,
            flags: heading_flags::DISTURBED,
            redundancy_pct: 25.0,
            calibration_state: calibration_state::CALIBRATED,
            calibration_source: calibration_source::TURN,
            calibration_samples: 640,
            calibration_residual_ut: 0.3,
            calibration_sigma_rad: 0.02,
            ..Heading::default()
        },
    );
    round_trip(
        domain,
        &node,
        Step {
            index: 12,
            duration_s: 0.55,
            azimuth_rad: 3.0,
            ..Step::default()
        },
    );
    round_trip(
        domain,
        &node,
        Nav {
            steps: 12,
            east_m: 3.0,
            north_m: -4.0,
            health_flags: health_flags::HEADING_DEGRADED,
            ..Nav::default()
        },
    );
    round_trip(
        domain,
        &node,
        Heartbeat {
            process: process::NAVIGATION,
            pid: 1234,
            state: run_state::RUNNING,
            samples_in: 99,
            calibration: CalibrationReport {
                state: calibration_state::CALIBRATING,
                reason: calibration_reason::DIVERGED,
                samples: 12,
                residual_ut: 1.5,
                ..CalibrationReport::default()
            },
            ..Heartbeat::default()
        },
    );
    round_trip(
        domain,
        &node,
        Health {
            states: [
                health_state::OK,
                health_state::DEAD,
                health_state::OK,
                health_state::OK,
                health_state::ABSENT,
            ],
            restarts: [0, 1, 0, 0, 0],
            ..Health::default()
        },
    );
}

#[test]
fn every_topic_round_trips_between_processes_variant() {
    every_topic::<ipc::Service>(&domain("ipc", Delivery::Lossless));
}

#[test]
fn every_topic_round_trips_in_process_variant() {
    every_topic::<local::Service>(&domain("local", Delivery::Live));
}

#[test]
fn live_reader_that_falls_behind_counts_the_gap() {
    let domain = domain("gap", Delivery::Live);
    let node = domain.node::<ipc::Service>("gap").unwrap();
    let service = domain.open::<ipc::Service, Step>(&node).unwrap();
    let subscriber = service.subscriber_with_buffer(4).unwrap();
    subscriber.expect_from_start();
    let mut publisher = service.publisher().unwrap();
    for _ in 0..10 {
        publisher.publish(Step::default()).unwrap();
    }
    let mut seen = 0;
    while subscriber.receive().is_some() {
        seen += 1;
    }
    assert_eq!(seen, 4, "safe overflow keeps the newest 4");
    assert_eq!(subscriber.lost(), 6);
    assert_eq!(publisher.undelivered(), 0);
}

#[test]
fn lossless_publisher_skips_a_stuck_reader_after_the_budget_and_counts_it() {
    let domain = domain("stuck", Delivery::Lossless);
    let node = domain.node::<ipc::Service>("stuck").unwrap();
    let service = domain.open::<ipc::Service, Step>(&node).unwrap();
    let subscriber = service.subscriber_with_buffer(2).unwrap();
    let mut publisher = service.publisher().unwrap();
    // A lossless publisher waits only for a reader that has connected to it.
    subscriber.connect().unwrap();
    let start = std::time::Instant::now();
    for _ in 0..3 {
        publisher.publish(Step::default()).unwrap();
    }
    // The third sample waited for the 200 ms budget, then was skipped.
    assert!(start.elapsed() >= Duration::from_millis(200));
    assert_eq!(publisher.undelivered(), 1);
    assert!(subscriber.receive().is_some());
    assert!(subscriber.receive().is_some());
    assert!(subscriber.receive().is_none());
}

#[test]
fn an_end_of_stream_waits_for_a_full_reader_longer_than_a_tiny_budget() {
    // A budget of 0 skips a full reader at once; were the end-of-stream
    // marker skipped too, its reader would wait for it for ever.
    let config = load_iceoryx2_config(None, Some("pnstest_")).unwrap();
    let prefix = format!("test{}/eos/", std::process::id());
    let domain = Domain::new(config, &prefix, Delivery::Lossless, Duration::ZERO).unwrap();
    let node = domain.node::<ipc::Service>("eos").unwrap();
    let service = domain.open::<ipc::Service, Step>(&node).unwrap();
    let subscriber = service.subscriber_with_buffer(2).unwrap();
    let mut publisher = service.publisher().unwrap();
    subscriber.connect().unwrap();
    for _ in 0..3 {
        publisher.publish(Step::default()).unwrap();
    }
    assert_eq!(
        publisher.undelivered(),
        1,
        "a data sample is skipped at once"
    );
    let start = std::time::Instant::now();
    let mut end = Step::default();
    end.header.flags |= FLAG_END_OF_STREAM;
    assert!(end.header.is_end_of_stream());
    publisher.publish(end).unwrap();
    let waited = start.elapsed();
    assert!(
        waited >= pns_ipc::END_OF_STREAM_BUDGET,
        "the end of stream waited {waited:?}"
    );
    assert!(waited < pns_ipc::END_OF_STREAM_BUDGET * 3, "{waited:?}");
    assert_eq!(publisher.undelivered(), 2);
}

#[test]
fn a_lossless_reader_that_never_connected_loses_samples_silently() {
    // The pitfall the pipeline's start-up handshake exists for: without
    // `connect()` the publisher neither waits nor can count the loss.
    let domain = domain("unconnected", Delivery::Lossless);
    let node = domain.node::<ipc::Service>("unconnected").unwrap();
    let service = domain.open::<ipc::Service, Step>(&node).unwrap();
    let subscriber = service.subscriber_with_buffer(2).unwrap();
    let mut publisher = service.publisher().unwrap();
    for _ in 0..5 {
        publisher.publish(Step::default()).unwrap();
    }
    let mut received = 0;
    while subscriber.receive().is_some() {
        received += 1;
    }
    assert_eq!(received, 2);
    assert_eq!(publisher.undelivered(), 0);
}

#[test]
fn tools_attach_without_knowing_the_delivery_mode() {
    let domain_lossless = domain("attach", Delivery::Lossless);
    let node = domain_lossless.node::<ipc::Service>("system").unwrap();
    let _service = domain_lossless.open::<ipc::Service, Nav>(&node).unwrap();
    // A tool configured for live delivery still attaches.
    let tool_domain = Domain::new(
        domain_lossless.config().clone(),
        domain_lossless.prefix(),
        Delivery::Live,
        Duration::from_millis(10),
    )
    .unwrap();
    let tool = tool_domain.node::<ipc::Service>("tool").unwrap();
    let attached = tool_domain.attach::<ipc::Service, Nav>(&tool).unwrap();
    assert!(!attached.settings().safe_overflow);
    // Nothing runs under another prefix.
    let nobody = Domain::new(
        domain_lossless.config().clone(),
        "nobody/",
        Delivery::Live,
        Duration::from_millis(10),
    )
    .unwrap();
    let err = nobody.attach::<ipc::Service, Nav>(&tool).unwrap_err();
    assert!(err.to_string().contains("nobody/nav"), "{err}");
}

#[test]
fn a_stuck_tool_never_holds_up_a_lossless_publisher() {
    let domain = domain("tool", Delivery::Lossless);
    let node = domain.node::<ipc::Service>("tool").unwrap();
    let service = domain.open::<ipc::Service, Step>(&node).unwrap();
    let pipeline = service.subscriber().unwrap();
    let tool = service.tool_subscriber().unwrap();
    let mut publisher = service.publisher().unwrap();
    pipeline.connect().unwrap();
    tool.connect().unwrap();
    let buffer = service.settings().subscriber_max_buffer;
    let total = buffer + 6;
    let mut received = 0;
    for _ in 0..total {
        publisher.publish(Step::default()).unwrap();
        // The pipeline reader keeps up; the tool never reads.
        while pipeline.receive().is_some() {
            received += 1;
        }
    }
    assert_eq!(received, total, "the pipeline reader gets every sample");
    // Every sample beyond the tool's buffer was skipped for it at once,
    // and none counts as a pipeline loss.
    assert_eq!(publisher.tool_skips(), 6);
    assert_eq!(publisher.undelivered(), 0);
    let mut seen = 0;
    while tool.receive().is_some() {
        seen += 1;
    }
    assert_eq!(seen, buffer);
}

#[test]
fn gaps_are_counted_per_publisher_so_interleaved_publishers_lose_nothing() {
    let domain = domain("interleaved", Delivery::Live);
    let node = domain.node::<local::Service>("interleaved").unwrap();
    let service = domain.open::<local::Service, Heartbeat>(&node).unwrap();
    let subscriber = service.subscriber().unwrap();
    let (mut a, mut b) = (service.publisher().unwrap(), service.publisher().unwrap());
    subscriber.connect().unwrap();
    // Three processes beat at their own rates on one topic.
    for k in 0..40 {
        a.publish(Heartbeat::default()).unwrap();
        if k % 4 == 0 {
            b.publish(Heartbeat::default()).unwrap();
        }
        while subscriber.receive().is_some() {}
    }
    assert_eq!(subscriber.received(), 50);
    assert_eq!(subscriber.lost(), 0);
    // One of them overruns the reader's buffer: only its gap counts.
    let buffer = service.settings().subscriber_max_buffer as u64;
    for _ in 0..buffer + 5 {
        a.publish(Heartbeat::default()).unwrap();
    }
    b.publish(Heartbeat::default()).unwrap();
    while subscriber.receive().is_some() {}
    assert_eq!(subscriber.lost(), 5);
}

/// A stage's link over each wake-up: the start-up handshake, a wake-up
/// per published sample, a time-out at the heartbeat when nothing comes,
/// and a deadline miss once the input is silent beyond its deadline.
fn a_stage_link_wakes_per_sample_and_times_out_on_silence(wakeup: pns_ipc::wakeup::WakeupMode) {
    use pns_ipc::driver::{Inbox, Link, Start};
    use pns_ipc::telemetry::ProcessStats;
    use pns_ipc::{DeadlinePlan, Handshake, StageBase};
    let domain = domain(&format!("link-{}", wakeup.name()), Delivery::Live).with_wakeup(wakeup);
    let period = Duration::from_millis(10);
    let base = StageBase::<ipc::Service>::open(&domain, "stage", period).unwrap();
    let imu = base.open_topic::<Imu>(&domain).unwrap();
    let mut publisher = imu.publisher().unwrap();
    let subscriber = imu.subscriber().unwrap();
    let handshake = Handshake::Inputs {
        services: vec![&imu],
        subscribers: vec![&subscriber],
        timeout: Duration::from_secs(5),
    };
    let mut link = base
        .link(Some(subscriber.input()), handshake)
        .unwrap()
        .with_deadline(Some(DeadlinePlan {
            periods: 3.0,
            extra: 0.0,
        }));
    let mut stats = ProcessStats::new(process::HEADING, std::process::id());
    assert_eq!(link.start(&mut stats).unwrap(), Start::Ready);
    // A stage on the futex has nothing attached to its WaitSet: looking
    // for a termination request must not take that for one.
    assert!(!link.stop_requested());
    link.watch_rate(100.0).unwrap();
    let mut inbox = &subscriber;
    for i in 0..5 {
        publisher.publish(Imu::default()).unwrap();
        let wake = link.wait();
        assert!(!wake.stop && !wake.missed_deadline, "{i}: {wake:?}");
        if wake.input_notified {
            inbox.drain_wakeups();
        }
        assert!(inbox.receive().is_some(), "{i}: the sample is there");
        link.beat(&mut stats, run_state::RUNNING);
    }
    // Nothing comes: each wait ends by the heartbeat (10 ms + a quarter),
    // and the 30 ms deadline is missed once the input stays silent.
    let start = std::time::Instant::now();
    let mut missed = false;
    while start.elapsed() < Duration::from_millis(200) && !missed {
        let before = std::time::Instant::now();
        let wake = link.wait();
        assert!(!wake.stop);
        assert!(
            before.elapsed() <= Duration::from_millis(60),
            "a wait with no input lasted {:?}",
            before.elapsed()
        );
        missed |= wake.missed_deadline;
        link.beat_if_due(&mut stats, run_state::RUNNING);
    }
    assert!(missed, "no deadline miss in 200 ms of silence");
    assert!(start.elapsed() >= Duration::from_millis(25));
}

#[test]
fn a_stage_link_on_the_futex_wakes_per_sample_and_times_out_on_silence() {
    a_stage_link_wakes_per_sample_and_times_out_on_silence(pns_ipc::wakeup::WakeupMode::Futex);
}

#[test]
fn a_stage_link_on_the_event_wakes_per_sample_and_times_out_on_silence() {
    a_stage_link_wakes_per_sample_and_times_out_on_silence(pns_ipc::wakeup::WakeupMode::Event);
}
