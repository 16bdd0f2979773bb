//! The four code-defined walks and what each place is like (GNSS sky,
//! magnetic dipoles).

use crate::SimError;
use crate::settings::SimSettings;
use crate::smooth::plateau;
use std::f64::consts::PI;
use std::fmt;
use std::str::FromStr;

/// A code-defined walk.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "lowercase")
)]
pub enum Scenario {
    /// Laps of a 400 m athletics track (lane 1), open sky, magnetically clean.
    Stadium,
    /// ~1.3 km out and back through streets: 90° corners, a U-turn, parked
    /// cars and street furniture, GNSS noisier than open sky with an urban
    /// canyon (~60 s) and an arcade (~150 s) without fixes.
    Urban,
    /// Corridors, one floor up a staircase and back, strongly disturbed
    /// field, no GNSS at all.
    Indoor,
    /// The urban walk as a commuter does it: switched on and walked, no
    /// calibration turn whatever `route.calibration_turn` says, and a
    /// receiver that reports positions only (no speed, no course). The same
    /// streets and parked cars as `urban`.
    Commute,
}

impl Scenario {
    /// Every scenario, in a stable order.
    pub const ALL: [Scenario; 4] = [
        Scenario::Stadium,
        Scenario::Urban,
        Scenario::Indoor,
        Scenario::Commute,
    ];

    /// The lower-case name used on command lines and in metadata.
    pub fn name(self) -> &'static str {
        match self {
            Scenario::Stadium => "stadium",
            Scenario::Urban => "urban",
            Scenario::Indoor => "indoor",
            Scenario::Commute => "commute",
        }
    }

    /// The calibration turn when the scenario decides it; `None` when
    /// `route.calibration_turn` does.
    pub fn calibration_turn(self) -> Option<bool> {
        match self {
            Scenario::Commute => Some(false),
            Scenario::Stadium | Scenario::Urban | Scenario::Indoor => None,
        }
    }

    /// `settings` with what the scenario fixes in place (the commute's
    /// missing calibration turn and positions-only GNSS).
    pub fn settings(self, settings: &SimSettings) -> SimSettings {
        let mut s = settings.clone();
        if let Some(turn) = self.calibration_turn() {
            s.route.calibration_turn = turn;
        }
        if self == Scenario::Commute {
            s.gnss.velocity = false;
        }
        s
    }

    /// The place walked (whose magnetic objects the run meets).
    pub(crate) fn place(self) -> Scenario {
        match self {
            Scenario::Commute => Scenario::Urban,
            other => other,
        }
    }
}

impl fmt::Display for Scenario {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Scenario {
    type Err = SimError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let wanted = text.trim();
        Scenario::ALL
            .into_iter()
            .find(|s| s.name().eq_ignore_ascii_case(wanted))
            .ok_or_else(|| SimError::UnknownScenario {
                name: text.to_string(),
                valid: Scenario::ALL.map(Scenario::name).join(", "),
            })
    }
}

/// What a piece of path is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LegKind {
    /// Straight street or corridor.
    Straight,
    /// Walking corner (smooth curvature bump).
    Corner,
    /// Walking U-turn (smooth curvature bump).
    UTurn,
    /// Long constant-radius bend with smooth ends (the track).
    Bend,
    /// Flight of stairs up.
    StairsUp,
    /// Flight of stairs down.
    StairsDown,
}

/// One piece of path walked without stopping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Leg {
    pub kind: LegKind,
    /// Horizontal length, m.
    pub length_m: f64,
    /// Heading change, degrees, clockwise (right) positive.
    pub turn_deg: f64,
    /// Length of each curvature ramp inside the leg, m (<= length / 2).
    pub turn_ramp_m: f64,
    /// Height change, m.
    pub rise_m: f64,
    /// Length of each slope ramp inside the leg, m (<= length / 2).
    pub rise_ramp_m: f64,
    /// Number of steps (stairs only).
    pub steps: u32,
}

impl Leg {
    fn straight(length_m: f64) -> Self {
        Self::bump(LegKind::Straight, length_m, 0.0)
    }

    fn bump(kind: LegKind, length_m: f64, turn_deg: f64) -> Self {
        Self {
            kind,
            length_m,
            turn_deg,
            turn_ramp_m: 0.5 * length_m,
            rise_m: 0.0,
            rise_ramp_m: 0.5 * length_m,
            steps: 0,
        }
    }

    fn stairs(steps: u32, going_m: f64, rise_m: f64, up: bool) -> Self {
        let n = f64::from(steps);
        let (kind, rise_m) = if up {
            (LegKind::StairsUp, n * rise_m)
        } else {
            (LegKind::StairsDown, -n * rise_m)
        };
        Self {
            rise_m,
            rise_ramp_m: going_m.min(0.5 * n * going_m),
            steps,
            ..Self::bump(kind, n * going_m, 0.0)
        }
    }

    /// The same leg walked the other way.
    fn reversed(self) -> Self {
        let kind = match self.kind {
            LegKind::StairsUp => LegKind::StairsDown,
            LegKind::StairsDown => LegKind::StairsUp,
            other => other,
        };
        Self {
            kind,
            turn_deg: -self.turn_deg,
            rise_m: -self.rise_m,
            ..self
        }
    }
}

/// One thing the walker does.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Action {
    /// Stand still, s.
    Stand(f64),
    /// Turn on the spot with small steps in place.
    TurnInPlace {
        angle_deg: f64,
        rate_dps: f64,
        ramp_s: f64,
        step_rate_hz: f64,
    },
    /// Walk these legs without stopping.
    Walk(Vec<Leg>),
}

/// GNSS sky view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Sky {
    /// Open sky.
    Open,
    /// Streets: multipath, larger errors.
    Urban,
    /// No fix (canyon, arcade, indoors).
    Outage,
}

/// Sky view over a stretch of path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SkyZone {
    pub s0_m: f64,
    pub s1_m: f64,
    pub sky: Sky,
}

/// How to scatter magnetic dipoles along a stretch of path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct DipoleRule {
    /// Stretch of path (route distance), m.
    pub s0_m: f64,
    pub s1_m: f64,
    /// Distance between consecutive dipoles along the path, m (uniform).
    pub spacing_m: (f64, f64),
    /// Offset to the right of the path, m (uniform; negative = left).
    pub lateral_m: (f64, f64),
    /// Mirror the offset to a random side.
    pub both_sides: bool,
    /// Height relative to the unit, m (uniform).
    pub dz_m: (f64, f64),
    /// Moment, A·m² (log-uniform).
    pub moment_am2: (f64, f64),
    /// Weight of the Earth-field direction against a random direction
    /// (induced magnetisation of steel).
    pub alignment: f64,
}

/// A scenario laid out with the settings' sizes.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Plan {
    pub start_heading_deg: f64,
    pub actions: Vec<Action>,
    pub sky_default: Sky,
    pub sky_zones: Vec<SkyZone>,
    pub dipoles: Vec<DipoleRule>,
}

/// Lateral and forward displacement of a smooth 180° U-turn of this length
/// (curvature bump), m: (to the side of the turn, forward).
fn uturn_offset(length_m: f64) -> (f64, f64) {
    let n = 2000;
    let dx = length_m / f64::from(n);
    let norm = PI / (length_m - 0.5 * length_m);
    let mut side = 0.0;
    let mut forward = 0.0;
    for i in 0..n {
        let x = (f64::from(i) + 0.5) * dx;
        let psi = norm * plateau(x, length_m, 0.5 * length_m)[0];
        side += psi.sin() * dx;
        forward += psi.cos() * dx;
    }
    (side, forward)
}

/// Which sides of the path a kind of magnetic object stands on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Sides {
    /// Only at the offset drawn.
    One,
    /// At the offset drawn or mirrored to the other side, at random.
    Both,
}

/// One kind of magnetic object, as a row of a scenario's table: spacing
/// along the path (m), offset to the right (m), sides, height against the
/// unit (m), moment (A·m²), alignment with the Earth field; see
/// [`DipoleRule`] for each.
type Objects = ((f64, f64), (f64, f64), Sides, (f64, f64), (f64, f64), f64);

/// Builds a walk plan: the start of every scenario (standstill and optional
/// calibration turns), then what the scenario adds (walks, stops, sky
/// zones, magnetic objects), then the final standstill.
struct Builder {
    plan: Plan,
    /// Route distance walked so far, m.
    s_m: f64,
}

impl Builder {
    fn new(settings: &SimSettings, start_heading_deg: f64, sky_default: Sky) -> Self {
        let route = &settings.route;
        let mut actions = vec![Action::Stand(route.start_standstill_s)];
        if route.calibration_turn {
            for _ in 0..2 {
                actions.push(Action::TurnInPlace {
                    angle_deg: 360.0,
                    rate_dps: route.calibration_turn_rate_dps,
                    ramp_s: 1.5,
                    step_rate_hz: settings.gait.turn_step_rate_hz,
                });
                actions.push(Action::Stand(route.calibration_pause_s));
            }
        }
        let plan = Plan {
            start_heading_deg,
            actions,
            sky_default,
            sky_zones: Vec::new(),
            dipoles: Vec::new(),
        };
        Self { plan, s_m: 0.0 }
    }

    /// Walks the legs without stopping; returns where each leg starts
    /// along the route, m.
    fn walk(&mut self, legs: Vec<Leg>) -> Vec<f64> {
        let starts = legs
            .iter()
            .map(|l| {
                let here = self.s_m;
                self.s_m += l.length_m;
                here
            })
            .collect();
        self.plan.actions.push(Action::Walk(legs));
        starts
    }

    fn act(&mut self, action: Action) {
        self.plan.actions.push(action);
    }

    /// No GNSS fix over [s0, s1] of the route.
    fn outage(&mut self, s0_m: f64, s1_m: f64) {
        self.plan.sky_zones.push(SkyZone {
            s0_m,
            s1_m,
            sky: Sky::Outage,
        });
    }

    /// Scatters each kind of object over [s0, s1] of the route.
    fn objects(&mut self, s0_m: f64, s1_m: f64, table: &[Objects]) {
        let rules = table.iter().map(
            |&(spacing_m, lateral_m, sides, dz_m, moment_am2, alignment)| DipoleRule {
                s0_m,
                s1_m,
                spacing_m,
                lateral_m,
                both_sides: sides == Sides::Both,
                dz_m,
                moment_am2,
                alignment,
            },
        );
        self.plan.dipoles.extend(rules);
    }

    fn finish(mut self, settings: &SimSettings) -> Plan {
        self.act(Action::Stand(settings.route.end_standstill_s));
        self.plan
    }
}

impl Scenario {
    /// Lays the scenario out with the settings' sizes.
    pub(crate) fn plan(self, settings: &SimSettings) -> Plan {
        match self {
            Scenario::Stadium => stadium(settings),
            Scenario::Urban | Scenario::Commute => urban(settings),
            Scenario::Indoor => indoor(settings),
        }
    }
}

fn stadium(settings: &SimSettings) -> Plan {
    let route = &settings.route;
    let mut b = Builder::new(settings, 15.0, Sky::Open);
    let bend_len = PI * route.stadium_radius_m;
    let bend = Leg {
        turn_ramp_m: 3.0_f64.min(0.25 * bend_len),
        ..Leg::bump(LegKind::Bend, bend_len, -180.0)
    };
    let straight = Leg::straight(route.stadium_straight_m);
    let lap = [straight, bend, straight, bend];
    let laps = usize::try_from(route.stadium_laps).unwrap_or(0);
    b.walk(lap.repeat(laps));
    // Floodlight masts and a few steel objects well off the lane: weak
    // (< 1 µT) fields at the path. Placed along the first lap only, so every
    // lap passes the same ones.
    #[rustfmt::skip]
    let objects = [
        ((80.0, 120.0), (8.0, 12.0), Sides::Both, (-1.0, 1.0), (500.0, 1500.0), 1.5),
        ((60.0, 140.0), (-9.0, -6.0), Sides::One, (-1.0, -0.5), (30.0, 120.0), 0.8),
    ];
    b.objects(0.0, 2.0 * (route.stadium_straight_m + bend_len), &objects);
    b.finish(settings)
}

fn urban(settings: &SimSettings) -> Plan {
    let route = &settings.route;
    let k = route.urban_scale;
    let c = route.corner_length_m;
    let (d, f) = uturn_offset(route.uturn_length_m);
    // The way back is the way out offset by the U-turn's width d to the
    // right: a corner turning right on the way out is on the outside there
    // (longer by d·π/2), and on the inside on the way back.
    let outer = c + d * 0.5 * PI;
    let [l1, l2, l3, l4] = [200.0 * k, 150.0 * k, 170.0 * k, 133.1 * k];
    let [t1, t2, t3] = [90.0, -90.0, 90.0];
    let corner_out =
        |turn: f64| Leg::bump(LegKind::Corner, if turn > 0.0 { outer } else { c }, turn);
    let corner_back =
        |turn: f64| Leg::bump(LegKind::Corner, if turn > 0.0 { c } else { outer }, -turn);
    // Out along four streets, U-turn, back along the same streets; the
    // walker may wait at the end of each street before a corner.
    let mut bouts = vec![vec![Leg::straight(l1)]];
    for (street, turn) in [l2, l3].into_iter().zip([t1, t2]) {
        bouts.push(vec![corner_out(turn), Leg::straight(street)]);
    }
    bouts.push(vec![
        corner_out(t3),
        Leg::straight(l4),
        Leg::bump(LegKind::UTurn, route.uturn_length_m, 180.0),
        Leg::straight(l4 + f),
    ]);
    for (turn, street) in [t3, t2, t1].into_iter().zip([l3, l2, l1]) {
        bouts.push(vec![corner_back(turn), Leg::straight(street)]);
    }
    for bout in &mut bouts {
        bout.retain(|l| l.length_m > 0.0);
    }
    let lengths: Vec<f64> = bouts.iter().flatten().map(|l| l.length_m).collect();
    let mut b = Builder::new(settings, 35.0, Sky::Urban);
    let s0 = b.s_m;
    let mut starts = Vec::new();
    let mut waits = route.urban_crossing_waits_s.into_iter();
    for bout in bouts {
        if !starts.is_empty() {
            match waits.next() {
                Some(wait) if wait > 0.0 => b.act(Action::Stand(wait)),
                _ => {}
            }
        }
        starts.extend(b.walk(bout));
    }
    let start = |i: usize| starts.get(i).copied().unwrap_or(s0);
    let len = |i: usize| lengths.get(i).copied().unwrap_or(0.0);
    // Urban canyon on the second street (~60 s), arcade on the way back
    // along the third street and into the second (~150 s).
    b.outage(start(2) + 0.25 * len(2), start(2) + 0.75 * len(2));
    b.outage(start(10) + 0.1 * len(10), start(12) + 0.2 * len(12));
    // Parked cars on the outer side of the way out and of the way back;
    // manhole covers, grates, posts between the two passes.
    #[rustfmt::skip]
    let objects = [
        ((12.0, 40.0), (-3.0, -1.5), Sides::One, (-0.5, -0.3), (100.0, 1000.0), 0.6),
        ((15.0, 45.0), (d + 1.5, d + 3.0), Sides::One, (-0.5, -0.3), (100.0, 1000.0), 0.6),
        ((40.0, 90.0), (0.0, d), Sides::One, (-1.1, -0.8), (20.0, 120.0), 0.5),
    ];
    b.objects(s0, start(7), &objects);
    b.finish(settings)
}

fn indoor(settings: &SimSettings) -> Plan {
    let route = &settings.route;
    let k = route.indoor_scale;
    let c = route.corner_length_m;
    let corner = |turn: f64| Leg::bump(LegKind::Corner, c, turn);
    let stairs = Leg::stairs(
        route.indoor_stair_steps,
        route.stair_going_m,
        route.stair_rise_m,
        true,
    );
    let out = vec![
        Leg::straight(30.0 * k),
        corner(90.0),
        Leg::straight(45.0 * k),
        corner(-90.0),
        Leg::straight(20.0 * k),
        corner(-90.0),
        Leg::straight(25.0 * k),
        stairs,
        Leg::straight(2.0),
        corner(90.0),
        Leg::straight(40.0 * k),
        corner(-90.0),
        Leg::straight(30.0 * k),
    ];
    let stair_index = 7;
    let back: Vec<Leg> = out.iter().rev().map(|l| l.reversed()).collect();
    let mut b = Builder::new(settings, 80.0, Sky::Outage);
    let s0 = b.s_m;
    let starts = b.walk(out);
    let stairs_s0 = starts.get(stair_index).copied().unwrap_or(s0);
    let s_turn = b.s_m;
    b.act(Action::Stand(3.0));
    b.act(Action::TurnInPlace {
        angle_deg: 180.0,
        rate_dps: 90.0,
        ramp_s: 0.8,
        step_rate_hz: 0.8 * settings.gait.cadence_hz,
    });
    b.act(Action::Stand(2.0));
    b.walk(back);
    // Along the corridors: steel-reinforced pillars on both sides,
    // radiators on one wall, rebar in the floor slab under the walker.
    #[rustfmt::skip]
    let corridors = [
        ((5.0, 8.0), (1.0, 2.0), Sides::Both, (-0.2, 0.4), (250.0, 900.0), 2.0),
        ((8.0, 15.0), (0.8, 1.2), Sides::One, (-0.6, -0.3), (50.0, 200.0), 1.0),
        ((2.0, 4.0), (-0.6, 0.6), Sides::One, (-1.2, -1.0), (30.0, 120.0), 1.0),
    ];
    b.objects(s0, s_turn, &corridors);
    // Stair stringers, and the lift shaft beside the foot of the staircase.
    #[rustfmt::skip]
    let (stringers, lift) = (
        ((1.0, 2.0), (0.7, 0.9), Sides::Both, (-0.8, 0.0), (50.0, 150.0), 1.0),
        ((1.0, 1.0), (-3.5, -3.0), Sides::One, (0.0, 1.0), (3000.0, 5000.0), 2.0),
    );
    b.objects(stairs_s0, stairs_s0 + stairs.length_m, &[stringers]);
    b.objects(stairs_s0, stairs_s0 + 0.1, &[lift]);
    b.finish(settings)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uturn_is_about_as_wide_as_a_semicircle_of_the_same_length() {
        let (side, forward) = uturn_offset(3.4);
        // A semicircle of length 3.4 m is 2.16 m wide; the smooth turn is
        // tighter in the middle, so a little narrower. It is symmetric, so
        // it ends where it started along the street.
        assert!(side > 1.0 && side < 2.2, "{side}");
        assert!(forward.abs() < 1e-9, "{forward}");
    }

    #[test]
    fn reversed_stairs_go_down() {
        let up = Leg::stairs(18, 0.28, 0.17, true);
        let down = up.reversed();
        assert_eq!(down.kind, LegKind::StairsDown);
        assert!((down.rise_m + 3.06).abs() < 1e-9);
    }
}
