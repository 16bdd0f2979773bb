//! No allocation on the per-sample path: each service's per-sample work —
//! acquisition (source row → wire samples → publish), heading (receive →
//! fusion → publish), navigation (receive → hold/merge → solution →
//! publish) — over real iceoryx2 ports, counted by a counting global
//! allocator after a warm-up, must allocate nothing in our code.
//!
//! iceoryx2 0.10 itself allocates in three places, measured apart and
//! pinned here so that a change shows: `Publisher::loan_uninit` (under
//! every send, `send_copy` too) boxes one small `Rc` of shared state per
//! sample, freed when the sample is sent; listing a service's subscribers
//! (which our publishers do every few dozen samples, to know the tool
//! ports) snapshots the list into two fresh `Vec`s; and a WaitSet wake-up
//! with an event collects the triggered file descriptors in a fresh `Vec`.
//! All are freed before the call returns (no growth, no fragmentation over
//! a run); none can be avoided through iceoryx2's safe API.
//!
//! One test function: the allocator counts every thread of this binary,
//! so nothing else may run while it counts.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use pns_acquisition::{AcquisitionStage, SourceSpec};
use pns_config::PnsConfig;
use pns_heading::HeadingStage;
use pns_ipc::clock::monotonic_ns;
use pns_ipc::telemetry::ProcessStats;
use pns_ipc::{Publisher, Subscriber, WaitSetBuilder, idle, ipc};
use pns_msgs::{Baro, Gnss, Header, Heading, Imu, Message, Nav, Step, process};
use pns_navigation::NavigationStage;
use stats_alloc::{INSTRUMENTED_SYSTEM, StatsAlloc};
use std::alloc::System;
use std::time::Duration;

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

/// Allocations (and reallocations) so far, on every thread.
fn allocations() -> usize {
    let s = GLOBAL.stats();
    s.allocations + s.reallocations
}

struct Ports {
    imu: Publisher<ipc::Service, Imu>,
    baro: Publisher<ipc::Service, Baro>,
    gnss: Publisher<ipc::Service, Gnss>,
    heading: Publisher<ipc::Service, Heading>,
    steps: Publisher<ipc::Service, Step>,
    nav: Publisher<ipc::Service, Nav>,
    imu_in: Subscriber<ipc::Service, Imu>,
    gnss_in_heading: Subscriber<ipc::Service, Gnss>,
    heading_in: Subscriber<ipc::Service, Heading>,
    steps_in: Subscriber<ipc::Service, Step>,
    gnss_in_nav: Subscriber<ipc::Service, Gnss>,
    baro_in: Subscriber<ipc::Service, Baro>,
}

/// Allocations inside iceoryx2's publish, and publishes.
#[derive(Debug, Default, Clone, Copy)]
struct Iceoryx2 {
    allocations: usize,
    publishes: usize,
    tool_refreshes: usize,
}

fn publish<M: Message>(
    p: &mut Publisher<ipc::Service, M>,
    stats: &mut ProcessStats,
    iox: &mut Iceoryx2,
    m: M,
    notify: bool,
) {
    let before = allocations();
    let refreshes = p.tool_refreshes();
    let sent = if notify {
        p.publish(m)
    } else {
        p.publish_quiet(m)
    }
    .expect("publish");
    iox.allocations += allocations() - before;
    iox.publishes += 1;
    iox.tool_refreshes += usize::try_from(p.tool_refreshes() - refreshes).unwrap();
    stats.published(sent.header());
}

/// Allocations per stage (outside iceoryx2's publish) over the rows processed.
#[derive(Debug, Default)]
struct Count {
    acquisition: usize,
    heading: usize,
    navigation: usize,
    iceoryx2: Iceoryx2,
    rows: u64,
    steps: u64,
}

struct Pipeline {
    acquisition: AcquisitionStage,
    heading: HeadingStage,
    navigation: NavigationStage,
    ports: Ports,
    stats: [ProcessStats; 3],
    watermark: u64,
}

impl Pipeline {
    /// One source row through the three services' per-sample paths, as
    /// their run loops do it; false at the end of the source.
    fn row(&mut self, count: &mut Count) -> bool {
        let p = &mut self.ports;
        let [acq_stats, heading_stats, nav_stats] = &mut self.stats;
        let mut iox = [Iceoryx2::default(); 3];

        let a0 = allocations();
        let Some(row) = self.acquisition.next_row().unwrap() else {
            return false;
        };
        let origin = monotonic_ns();
        let stamp = |h: Header| Header {
            origin_ns: origin,
            ..h
        };
        if let Some(mut baro) = row.baro {
            baro.header = stamp(baro.header);
            publish(&mut p.baro, acq_stats, &mut iox[0], baro, true);
        }
        if let Some(mut gnss) = row.gnss {
            gnss.header = stamp(gnss.header);
            publish(&mut p.gnss, acq_stats, &mut iox[0], gnss, true);
        }
        let mut imu = row.imu;
        imu.header = stamp(imu.header);
        publish(&mut p.imu, acq_stats, &mut iox[0], imu, true);
        acq_stats.samples_in += 1;

        let a1 = allocations();
        p.imu_in.drain_events();
        while let Some(imu) = p.imu_in.receive() {
            while let Some(gnss) = p.gnss_in_heading.receive() {
                self.heading.on_gnss(&gnss);
            }
            heading_stats.samples_in += 1;
            let out = self.heading.on_imu(&imu);
            if let Some(step) = out.step {
                publish(&mut p.steps, heading_stats, &mut iox[1], step, false);
            }
            publish(
                &mut p.heading,
                heading_stats,
                &mut iox[1],
                out.heading,
                true,
            );
            p.steps.notify();
        }

        let a2 = allocations();
        p.steps_in.drain_events();
        p.heading_in.drain_events();
        while let Some(h) = p.heading_in.receive() {
            nav_stats.samples_in += 1;
            self.watermark = self.watermark.max(h.steps_complete_ns);
        }
        let nav = &mut p.nav;
        let nav_iox = &mut iox[2];
        let mut emitted = 0;
        let mut emit = |n: Nav| {
            publish(nav, nav_stats, nav_iox, n, true);
            emitted += 1;
        };
        while let Some(step) = p.steps_in.receive() {
            self.navigation.on_step(&step, &mut emit);
        }
        while let Some(gnss) = p.gnss_in_nav.receive() {
            self.navigation.on_gnss(&gnss);
        }
        while let Some(baro) = p.baro_in.receive() {
            self.navigation.on_baro(&baro);
        }
        self.navigation.advance(self.watermark, &mut emit);
        let a3 = allocations();

        let [ia, ih, inav] = iox;
        count.acquisition += a1 - a0 - ia.allocations;
        count.heading += a2 - a1 - ih.allocations;
        count.navigation += a3 - a2 - inav.allocations;
        for i in iox {
            count.iceoryx2.allocations += i.allocations;
            count.iceoryx2.publishes += i.publishes;
            count.iceoryx2.tool_refreshes += i.tool_refreshes;
        }
        count.rows += 1;
        count.steps += emitted;
        true
    }
}

#[test]
fn the_per_sample_path_of_every_service_allocates_nothing() {
    let sb = common::Sandbox::new("noalloc");
    let (domain, node) = sb.live_node("noalloc", Duration::from_millis(100));
    let imu_s = domain.open::<ipc::Service, Imu>(&node).unwrap();
    let baro_s = domain.open::<ipc::Service, Baro>(&node).unwrap();
    let gnss_s = domain.open::<ipc::Service, Gnss>(&node).unwrap();
    let heading_s = domain.open::<ipc::Service, Heading>(&node).unwrap();
    let steps_s = domain.open::<ipc::Service, Step>(&node).unwrap();
    let nav_s = domain.open::<ipc::Service, Nav>(&node).unwrap();
    let ports = Ports {
        imu_in: imu_s.subscriber().unwrap(),
        gnss_in_heading: gnss_s.subscriber().unwrap(),
        heading_in: heading_s.subscriber().unwrap(),
        steps_in: steps_s.subscriber().unwrap(),
        gnss_in_nav: gnss_s.subscriber().unwrap(),
        baro_in: baro_s.subscriber().unwrap(),
        imu: imu_s.publisher().unwrap(),
        baro: baro_s.publisher().unwrap(),
        gnss: gnss_s.publisher().unwrap(),
        heading: heading_s.publisher().unwrap(),
        steps: steps_s.publisher().unwrap(),
        nav: nav_s.publisher().unwrap(),
    };
    let mut config = PnsConfig::default();
    config.sim.route.start_standstill_s = 1.0;
    config.sim.route.calibration_turn = false;
    let source = SourceSpec::parse("sim:stadium", 1).unwrap();
    let mut pipeline = Pipeline {
        acquisition: AcquisitionStage::open(&source, &config, Some(200.0)).unwrap(),
        heading: HeadingStage::new(config.heading).unwrap(),
        navigation: NavigationStage::new(config.navigation).unwrap(),
        ports,
        stats: [
            ProcessStats::new(process::ACQUISITION, 1),
            ProcessStats::new(process::HEADING, 1),
            ProcessStats::new(process::NAVIGATION, 1),
        ],
        watermark: 0,
    };

    // Warm-up: the first steps, fixes and pressures, every queue used once.
    let mut warm = Count::default();
    for _ in 0..3000 {
        assert!(pipeline.row(&mut warm));
    }
    assert!(
        warm.steps > 10,
        "the walk steps during the warm-up: {warm:?}"
    );

    let mut count = Count::default();
    for _ in 0..6000 {
        assert!(pipeline.row(&mut count));
    }
    eprintln!("after warm-up: {count:?}");
    assert!(count.steps > 50, "solutions were published: {count:?}");
    assert_eq!(
        (count.acquisition, count.heading, count.navigation),
        (0, 0, 0),
        "allocations per stage over {} samples",
        count.rows
    );
    // iceoryx2 0.10: one per publish (its loan) and two per listing of
    // the subscribers, none kept; the listing is rare.
    assert!(
        count.iceoryx2.tool_refreshes * 16 <= count.iceoryx2.publishes,
        "{:?}",
        count.iceoryx2
    );
    assert!(
        count.iceoryx2.allocations <= count.iceoryx2.publishes + 2 * count.iceoryx2.tool_refreshes,
        "{:?}",
        count.iceoryx2
    );

    // The WaitSet wake-up (iceoryx2 0.10 collects the triggered file
    // descriptors in a fresh Vec on every wake-up with an event, and more
    // for the attachment ids it hands to the callback): a few allocations
    // per wake-up, freed before it returns, and none when the wait times out.
    let waitset = WaitSetBuilder::new().create::<ipc::Service>().unwrap();
    let listener = &pipeline.ports.imu_in;
    let _guard = waitset.attach_notification(listener.listener()).unwrap();
    let mut imu_pub = imu_s.publisher().unwrap();
    for _ in 0..10 {
        imu_pub.publish(Imu::default()).unwrap();
        assert!(idle(&waitset, Duration::from_millis(100)));
        listener.drain_events();
        while listener.receive().is_some() {}
    }
    let wakes = 100;
    let (mut in_wait, mut in_drain) = (0, 0);
    for _ in 0..wakes {
        imu_pub.publish(Imu::default()).unwrap();
        let a = allocations();
        assert!(idle(&waitset, Duration::from_millis(100)));
        let b = allocations();
        listener.drain_events();
        while listener.receive().is_some() {}
        in_wait += b - a;
        in_drain += allocations() - b;
    }
    assert_eq!(in_drain, 0, "draining and receiving allocate nothing");
    let per_wake = in_wait as f64 / wakes as f64;
    let before = allocations();
    for _ in 0..10 {
        assert!(idle(&waitset, Duration::from_millis(1)));
    }
    let timeouts = allocations() - before;
    eprintln!("WaitSet: {per_wake} allocations per wake-up, {timeouts} over 10 time-outs");
    assert!(
        per_wake <= 2.0,
        "{per_wake} allocations per WaitSet wake-up"
    );
    assert_eq!(timeouts, 0);

    // The futex wake-up (the stages' default): a post and the wait it
    // ends, and a wait that times out, allocate nothing.
    let name =
        pns_ipc::wakeup::semaphore_name(common::TEST_DOMAIN, &format!("{}noalloc", sb.prefix));
    let reader = pns_ipc::wakeup::Wakeup::reader(&name).unwrap();
    let writer = pns_ipc::wakeup::Wakeup::writer(&name).unwrap();
    let before = allocations();
    for _ in 0..100 {
        writer.post();
        assert_eq!(
            reader.wait(Duration::from_millis(100)),
            pns_ipc::wakeup::Woken::Posted
        );
    }
    assert_eq!(
        reader.wait(Duration::from_millis(1)),
        pns_ipc::wakeup::Woken::TimedOut
    );
    assert_eq!(
        allocations() - before,
        0,
        "a futex wake-up allocates nothing"
    );
    drop((writer, reader));

    drop(_guard);
    drop(waitset);
    drop(imu_pub);
    drop(pipeline);
    drop((imu_s, baro_s, gnss_s, heading_s, steps_s, nav_s));
    drop(node);
    sb.assert_clean();
}
