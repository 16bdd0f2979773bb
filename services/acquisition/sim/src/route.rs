//! The route as geometry (heading, position and height as smooth
//! functions of the distance walked) and as a timeline (the step schedule,
//! distance and turns on the spot as smooth functions of time).

use crate::SimError;
use crate::gait::{Episode, StepClass, Strike, nominal_step_m, pendulum_excursion_m};
use crate::rng::Rng;
use crate::scenario::{Action, Leg, LegKind, Plan};
use crate::settings::{GaitSettings, SimSettings};
use crate::smooth::{Jet, Node, curve, plateau};

/// Spacing of the precomputed position nodes, m.
const GRID_M: f64 = 0.1;

/// Gauss–Legendre, 4 points on [-1, 1]: (abscissa, weight).
const GL4: [(f64, f64); 4] = [
    (-0.861_136_311_594_052_6, 0.347_854_845_137_453_8),
    (-0.339_981_043_584_856_3, 0.652_145_154_862_546_1),
    (0.339_981_043_584_856_3, 0.652_145_154_862_546_1),
    (0.861_136_311_594_052_6, 0.347_854_845_137_453_8),
];

/// One leg laid on the ground.
#[derive(Debug, Clone)]
pub(crate) struct Element {
    /// Route distance at the start, m.
    pub s0: f64,
    /// Horizontal length, m.
    pub len: f64,
    /// Heading at the start (turns on the spot before it included), rad.
    heading0: f64,
    /// Sum of the turns on the spot before this element, rad.
    spot_before: f64,
    /// Heading change over the element, rad (clockwise positive).
    turn: f64,
    turn_ramp: f64,
    /// Height at the start, m.
    up0: f64,
    rise: f64,
    rise_ramp: f64,
    pub kind: LegKind,
    grid0: usize,
    grid_n: usize,
    grid_h: f64,
}

impl Element {
    /// Heading (with the spot turns before), curvature, curvature rate at
    /// local distance `x`.
    fn heading(&self, x: f64) -> Jet {
        self.ramped(x, self.heading0, self.turn, self.turn_ramp)
    }

    fn up(&self, x: f64) -> Jet {
        self.ramped(x, self.up0, self.rise, self.rise_ramp)
    }

    /// A quantity that starts at `start` and changes by `change` over the
    /// element, its rate ramping up and down over `ramp`; with its first
    /// two derivatives at local distance `x`.
    fn ramped(&self, x: f64, start: f64, change: f64, ramp: f64) -> Jet {
        if change == 0.0 {
            return [start, 0.0, 0.0];
        }
        let k = change / (self.len - ramp);
        let [int, p, dp] = plateau(x, self.len, ramp);
        [start + k * int, k * p, k * dp]
    }

    /// ∫ (sin ψ, cos ψ) dx over [a, b] (east, north).
    fn integrate(&self, a: f64, b: f64) -> [f64; 2] {
        let half = 0.5 * (b - a);
        let mid = 0.5 * (a + b);
        GL4.iter().fold([0.0, 0.0], |[e, n], &(x, w)| {
            let psi = self.heading(mid + half * x)[0];
            [e + w * half * psi.sin(), n + w * half * psi.cos()]
        })
    }

    pub(crate) fn is_stairs(&self) -> bool {
        matches!(self.kind, LegKind::StairsUp | LegKind::StairsDown)
    }
}

/// The path: heading, horizontal position (ENU) and height as functions of
/// the horizontal distance s walked from the start.
#[derive(Debug, Clone)]
pub(crate) struct Geometry {
    elements: Vec<Element>,
    grid: Vec<[f64; 2]>,
    start_heading: f64,
    /// Total horizontal length, m.
    pub length_m: f64,
}

/// The path at one distance.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PathPoint {
    /// East, north, m.
    pub en: [f64; 2],
    /// Height and its first two derivatives in s.
    pub up: Jet,
    /// Heading without the turns on the spot (rad), curvature (rad/m) and
    /// its derivative in s.
    pub heading: Jet,
    /// Direction of travel along the path (turns on the spot before it
    /// included), rad.
    pub course: f64,
}

impl Geometry {
    fn new(plan: &Plan) -> Self {
        let start_heading = plan.start_heading_deg.to_radians();
        let mut heading = start_heading;
        let mut spot = 0.0;
        let mut s = 0.0;
        let mut up = 0.0;
        let mut elements = Vec::new();
        let mut grid = Vec::new();
        let mut pos = [0.0, 0.0];
        for action in &plan.actions {
            match action {
                Action::Stand(_) => {}
                Action::TurnInPlace { angle_deg, .. } => {
                    heading += angle_deg.to_radians();
                    spot += angle_deg.to_radians();
                }
                Action::Walk(legs) => {
                    for leg in legs {
                        let grid_n = ((leg.length_m / GRID_M).ceil() as usize).max(1);
                        let e = Element {
                            s0: s,
                            len: leg.length_m,
                            heading0: heading,
                            spot_before: spot,
                            turn: leg.turn_deg.to_radians(),
                            turn_ramp: leg.turn_ramp_m,
                            up0: up,
                            rise: leg.rise_m,
                            rise_ramp: leg.rise_ramp_m,
                            kind: leg.kind,
                            grid0: grid.len(),
                            grid_n,
                            grid_h: leg.length_m / grid_n as f64,
                        };
                        grid.push(pos);
                        for j in 0..grid_n {
                            let a = j as f64 * e.grid_h;
                            let [de, dn] = e.integrate(a, a + e.grid_h);
                            pos = [pos[0] + de, pos[1] + dn];
                            grid.push(pos);
                        }
                        heading += e.turn;
                        up += e.rise;
                        s += e.len;
                        elements.push(e);
                    }
                }
            }
        }
        Self {
            elements,
            grid,
            start_heading,
            length_m: s,
        }
    }

    /// The element containing s, and the local distance.
    fn locate(&self, s: f64) -> Option<(&Element, f64)> {
        let i = self
            .elements
            .partition_point(|e| e.s0 <= s)
            .saturating_sub(1);
        let e = self.elements.get(i)?;
        Some((e, (s - e.s0).clamp(0.0, e.len)))
    }

    /// Elements in order.
    pub(crate) fn elements(&self) -> &[Element] {
        &self.elements
    }

    /// Position, height and heading at route distance s.
    pub(crate) fn at(&self, s: f64) -> PathPoint {
        let Some((e, x)) = self.locate(s) else {
            return PathPoint {
                en: [0.0, 0.0],
                up: [0.0, 0.0, 0.0],
                heading: [self.start_heading, 0.0, 0.0],
                course: self.start_heading,
            };
        };
        let j = ((x / e.grid_h).floor() as usize).min(e.grid_n.saturating_sub(1));
        let node = self.grid.get(e.grid0 + j).copied().unwrap_or([0.0, 0.0]);
        let [de, dn] = e.integrate(j as f64 * e.grid_h, x);
        let [psi, k, dk] = e.heading(x);
        PathPoint {
            en: [node[0] + de, node[1] + dn],
            up: e.up(x),
            heading: [psi - e.spot_before, k, dk],
            course: psi,
        }
    }

    /// What kind of leg is under route distance s.
    pub(crate) fn kind(&self, s: f64) -> Option<LegKind> {
        self.locate(s).map(|(e, _)| e.kind)
    }
}

/// A walking bout: the distance walked as a C2 function of time through
/// the heel strikes.
#[derive(Debug, Clone)]
struct Bout {
    t0: f64,
    t1: f64,
    s1: f64,
    nodes: Vec<Node>,
}

/// A turn on the spot: heading change with a smooth rate profile.
#[derive(Debug, Clone)]
struct SpotTurn {
    t0: f64,
    dur: f64,
    ramp: f64,
    angle: f64,
}

impl SpotTurn {
    fn angle_at(&self, t: f64) -> Jet {
        let k = self.angle / (self.dur - self.ramp);
        let [int, p, dp] = plateau(t - self.t0, self.dur, self.ramp);
        [k * int, k * p, k * dp]
    }
}

/// One heel strike of the schedule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PlannedStep {
    /// Time, s.
    pub t: f64,
    /// Route distance of the waist, m.
    pub s: f64,
    /// Distance since the previous heel strike (0 in place), m.
    pub length: f64,
    pub in_place: bool,
}

/// What the walker is doing, as the timeline knows it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Doing {
    Standing,
    TurningOnSpot,
    Walking,
}

/// Everything that happens in time.
#[derive(Debug, Clone)]
pub(crate) struct Timeline {
    bouts: Vec<Bout>,
    spots: Vec<SpotTurn>,
    /// Stepping episodes sorted by start.
    pub episodes: Vec<Episode>,
    /// Every heel strike, in time order.
    pub steps: Vec<PlannedStep>,
    /// End of the last action, s.
    pub end_t: f64,
}

impl Timeline {
    /// Distance walked and its time derivatives.
    pub(crate) fn s_at(&self, t: f64) -> Jet {
        let i = self.bouts.partition_point(|b| b.t0 <= t);
        match i.checked_sub(1).and_then(|i| self.bouts.get(i)) {
            None => [0.0, 0.0, 0.0],
            Some(b) if t >= b.t1 => [b.s1, 0.0, 0.0],
            Some(b) => curve(&b.nodes, t),
        }
    }

    /// Heading turned on the spot so far, rad, with time derivatives.
    pub(crate) fn spot_at(&self, t: f64) -> Jet {
        self.spots.iter().fold([0.0, 0.0, 0.0], |acc, sp| {
            let [a, b, c] = sp.angle_at(t);
            [acc[0] + a, acc[1] + b, acc[2] + c]
        })
    }

    /// What the walker is doing at t.
    pub(crate) fn doing(&self, t: f64) -> Doing {
        if self
            .spots
            .iter()
            .any(|sp| t >= sp.t0 && t <= sp.t0 + sp.dur)
        {
            return Doing::TurningOnSpot;
        }
        if self.bouts.iter().any(|b| t > b.t0 && t < b.t1) {
            return Doing::Walking;
        }
        Doing::Standing
    }
}

/// Leg speeds (straights and bends drawn, turns slower than the leg before).
fn leg_speeds(elements: &[Element], gait: &GaitSettings, rng: &mut Rng) -> Vec<f64> {
    let mut last = rng.uniform(gait.speed_min_mps, gait.speed_max_mps);
    elements
        .iter()
        .map(|e| match e.kind {
            LegKind::Straight | LegKind::Bend => {
                last = rng.uniform(gait.speed_min_mps, gait.speed_max_mps);
                last
            }
            LegKind::Corner => last * gait.corner_speed_factor,
            LegKind::UTurn => last * gait.uturn_speed_factor,
            LegKind::StairsUp | LegKind::StairsDown => last,
        })
        .collect()
}

/// One drawn step: duration, length, class.
type Draft = (f64, f64, StepClass);

/// Least vertical amplitude of a level step, relative to the usual step's.
const MIN_VERTICAL_SHARE: f64 = 0.45;

/// Steps of a level run between rest or stairs: speeds from the legs, a
/// ramp up at the start and a taper at the end, lengths scaled to cover the
/// run exactly.
fn walking_run(
    elements: &[(&Element, f64)],
    s0: f64,
    s1: f64,
    from_rest: bool,
    to_rest: bool,
    gait: &GaitSettings,
    rng: &mut Rng,
) -> Vec<Draft> {
    let dist = s1 - s0;
    let ramp: &[f64] = if from_rest {
        &[0.45, 0.75, 0.92]
    } else {
        &[0.6, 0.85]
    };
    let taper: [f64; 3] = if to_rest {
        [0.28, 0.55, 0.8]
    } else {
        [0.7, 0.85, 0.95]
    };
    let mut drafts = draft_level_steps(elements, s0, dist, ramp, gait, rng);
    drafts.truncate(best_count(&drafts, dist, &taper));
    let n = drafts.len();
    let total: f64 = drafts
        .iter()
        .take(n)
        .enumerate()
        .map(|(k, d)| {
            let from_end = n - 1 - k;
            d.1 * taper.get(from_end).copied().unwrap_or(1.0)
        })
        .sum();
    let scale = if total > 0.0 { dist / total } else { 1.0 };
    for (k, d) in drafts.iter_mut().enumerate() {
        let from_end = n - 1 - k;
        d.1 *= taper.get(from_end).copied().unwrap_or(1.0) * scale;
        // Starting from rest and stopping take a little longer.
        if k == 0 && from_rest {
            d.0 *= 1.3;
        }
        if from_end == 0 && to_rest {
            d.0 *= 1.4;
        }
    }
    drafts
}

/// Draws steps at the legs' speeds, the first ones shortened by `ramp`,
/// until they reach a little past `dist`.
fn draft_level_steps(
    elements: &[(&Element, f64)],
    s0: f64,
    dist: f64,
    ramp: &[f64],
    gait: &GaitSettings,
    rng: &mut Rng,
) -> Vec<Draft> {
    let v_mid = 0.5 * (gait.speed_min_mps + gait.speed_max_mps);
    let sd_t = gait.step_duration_std_pct / 100.0;
    let sd_l = gait.step_length_std_pct / 100.0;
    let speed_at = |s: f64| -> f64 {
        let i = elements
            .partition_point(|(e, _)| e.s0 <= s)
            .saturating_sub(1);
        elements.get(i).map_or(v_mid, |(_, v)| *v)
    };
    let mut drafts: Vec<Draft> = Vec::new();
    let mut x = 0.0;
    let mut i = 0;
    let reach = dist + 2.0 * v_mid / gait.cadence_hz;
    // Speed changes spread over a few steps, and slowing down for a turn
    // starts before it.
    let mut v = speed_at(s0).min(speed_at(s0 + 2.0));
    while x < reach {
        let target = speed_at(s0 + x + 0.35).min(speed_at(s0 + x + 2.0));
        v += 0.4 * (target - v);
        let f = gait.cadence_hz * (v / v_mid).powf(gait.cadence_speed_exponent);
        let r = ramp.get(i).copied().unwrap_or(1.0);
        // One foot's steps are longer and slower than the other's (which
        // foot leads each run from rest is not tracked: either may).
        let side = if i.is_multiple_of(2) { 0.5 } else { -0.5 };
        let lr = 1.0 + side * gait.step_asymmetry_pct / 100.0;
        let len = (lr * r * v / f * (1.0 + sd_l * rng.gauss())).max(0.05);
        let dur = lr * (1.0 + sd_t * rng.gauss()).clamp(0.7, 1.3) / f;
        drafts.push((dur, len, StepClass::Walk));
        x += len;
        i += 1;
    }
    drafts
}

/// The number of steps whose tapered sum best covers `dist` (at least 1).
fn best_count(drafts: &[Draft], dist: f64, taper: &[f64; 3]) -> usize {
    let mut best = (1, f64::INFINITY);
    let mut prefix = 0.0;
    let (mut prev1, mut prev2) = (0.0, 0.0);
    for (k, d) in drafts.iter().enumerate() {
        // With n = k + 1 steps, step k is the last, k - 1 and k - 2 the
        // ones before.
        let sum = prefix - prev1 - prev2 + prev1 * taper[1] + prev2 * taper[2] + d.1 * taper[0];
        let miss = (sum - dist).abs();
        if miss < best.1 {
            best = (k + 1, miss);
        }
        prefix += d.1;
        (prev1, prev2) = (d.1, prev1);
    }
    best.0
}

/// Steps of a flight of stairs: one tread per step.
fn stairs_run(e: &Element, gait: &GaitSettings, rng: &mut Rng, steps: u32) -> Vec<Draft> {
    let (class, cadence) = if e.kind == LegKind::StairsUp {
        (StepClass::StairsUp, gait.stairs_up_cadence_hz)
    } else {
        (StepClass::StairsDown, gait.stairs_down_cadence_hz)
    };
    let n = steps.max(1);
    let sd_t = gait.step_duration_std_pct / 100.0;
    let going = e.len / f64::from(n);
    (0..n)
        .map(|_| {
            let dur = (1.0 + sd_t * rng.gauss()).clamp(0.7, 1.3) / cadence;
            (dur, going, class)
        })
        .collect()
}

/// Splits a walk into level runs and flights of stairs and drafts the
/// steps of each; returns the drafts and, for each run, the number of
/// drafts up to its end and its end along the route.
fn draft_walk(
    els: &[Element],
    legs: &[Leg],
    speeds: &[f64],
    gait: &GaitSettings,
    rng: &mut Rng,
) -> (Vec<Draft>, Vec<(usize, f64)>) {
    let mut drafts: Vec<Draft> = Vec::new();
    let mut run_ends: Vec<(usize, f64)> = Vec::new();
    let mut i = 0;
    while let Some(e) = els.get(i) {
        let stairs_before = i > 0 && els.get(i - 1).is_some_and(Element::is_stairs);
        if e.is_stairs() {
            let n = legs.get(i).map_or(1, |l| l.steps);
            drafts.extend(stairs_run(e, gait, rng, n));
            run_ends.push((drafts.len(), e.s0 + e.len));
            i += 1;
            continue;
        }
        let mut j = i;
        while els.get(j).is_some_and(|e| !e.is_stairs()) {
            j += 1;
        }
        let run: Vec<(&Element, f64)> = els
            .get(i..j)
            .unwrap_or(&[])
            .iter()
            .zip(speeds.get(i..j).unwrap_or(&[]))
            .map(|(e, v)| (e, *v))
            .collect();
        let (a, b) = match (run.first(), run.last()) {
            (Some(f), Some(l)) => (f.0.s0, l.0.s0 + l.0.len),
            _ => break,
        };
        let to_rest = els.get(j).is_none();
        drafts.extend(walking_run(&run, a, b, !stairs_before, to_rest, gait, rng));
        run_ends.push((drafts.len(), b));
        i = j;
    }
    (drafts, run_ends)
}

/// Node speeds and accelerations of a bout from the neighbouring steps
/// (`nodes[k]` is the heel strike that ends `drafts[k - 1]`).
fn set_node_rates(nodes: &mut [Node], drafts: &[Draft]) {
    let mean_speed = |k: usize| drafts.get(k).map(|d| d.1 / d.0);
    let last = nodes.len().saturating_sub(1);
    for k in 1..last {
        let (Some(&(ta, la, _)), Some(&(tb, lb, _))) = (drafts.get(k - 1), drafts.get(k)) else {
            continue;
        };
        let (Some(va), Some(vb)) = (mean_speed(k - 1), mean_speed(k)) else {
            continue;
        };
        // Next to a standstill the step speeds up from (or slows down to)
        // zero: the speed at its other end is at most about twice its mean.
        let mut speed = (la + lb) / (ta + tb);
        if k == 1 {
            speed = speed.min(1.9 * va);
        }
        if k + 1 == last {
            speed = speed.min(1.9 * vb);
        }
        if let Some(node) = nodes.get_mut(k) {
            node.d1 = speed;
            node.d2 = (vb - va) / (0.5 * (ta + tb));
        }
    }
}

/// The timeline as it is laid out, action by action.
struct Schedule<'r> {
    gait: &'r GaitSettings,
    /// Step timing and lengths.
    route_rng: &'r mut Rng,
    /// Step amplitudes.
    amp_rng: &'r mut Rng,
    /// Time at the end of the actions so far, s.
    t: f64,
    /// Route distance at the end of the actions so far, m.
    s: f64,
    bouts: Vec<Bout>,
    spots: Vec<SpotTurn>,
    episodes: Vec<Episode>,
    steps: Vec<PlannedStep>,
}

impl<'r> Schedule<'r> {
    fn new(gait: &'r GaitSettings, route_rng: &'r mut Rng, amp_rng: &'r mut Rng) -> Self {
        Self {
            gait,
            route_rng,
            amp_rng,
            t: 0.0,
            s: 0.0,
            bouts: Vec::new(),
            spots: Vec::new(),
            episodes: Vec::new(),
            steps: Vec::new(),
        }
    }

    /// A drawn step amplitude (relative to the gait's).
    fn amplitude(&mut self) -> f64 {
        let sd_a = self.gait.amplitude_std_pct / 100.0;
        (1.0 + sd_a * self.amp_rng.gauss()).max(0.3)
    }

    /// A step's vertical amplitude relative to its class's template: a
    /// level step rises and falls by the pendulum's excursion for its
    /// length (the template is the usual step's), at least
    /// [`MIN_VERTICAL_SHARE`] of it so that the short steps that start and
    /// end a walk still strike the ground.
    fn vertical_share(&self, class: StepClass, length_m: f64) -> f64 {
        let usual = pendulum_excursion_m(nominal_step_m(self.gait), self.gait);
        if class != StepClass::Walk || usual <= 0.0 {
            return 1.0;
        }
        (pendulum_excursion_m(length_m, self.gait) / usual).max(MIN_VERTICAL_SHARE)
    }

    /// Turns on the spot with small steps in place.
    fn turn_in_place(&mut self, angle_deg: f64, rate_dps: f64, ramp_s: f64, step_rate_hz: f64) {
        let t = self.t;
        let dur = angle_deg.abs() / rate_dps + ramp_s;
        let ramp = ramp_s.min(0.5 * dur);
        self.spots.push(SpotTurn {
            t0: t,
            dur,
            ramp,
            angle: angle_deg.to_radians(),
        });
        let n = ((dur * step_rate_hz).round() as usize).max(1);
        let every = dur / n as f64;
        let sd_t = self.gait.step_duration_std_pct / 100.0;
        let strikes: Vec<Strike> = (1..=n)
            .map(|k| {
                let jitter = if k < n {
                    (sd_t * self.route_rng.gauss()).clamp(-0.3, 0.3)
                } else {
                    0.0
                };
                let amp = self.amplitude();
                (
                    t + every * (k as f64 + jitter),
                    StepClass::InPlace,
                    amp,
                    amp,
                )
            })
            .collect();
        for &(ts, ..) in &strikes {
            self.steps.push(PlannedStep {
                t: ts,
                s: self.s,
                length: 0.0,
                in_place: true,
            });
        }
        self.episodes.push(Episode::new(t, &strikes));
        self.t += dur;
    }

    /// Walks the legs laid as these elements without stopping: one bout.
    fn walk(&mut self, els: &[Element], legs: &[Leg]) {
        let speeds = leg_speeds(els, self.gait, self.route_rng);
        let (drafts, run_ends) = draft_walk(els, legs, &speeds, self.gait, self.route_rng);
        let t0 = self.t;
        let node = |t: f64, value: f64| Node {
            t,
            value,
            d1: 0.0,
            d2: 0.0,
        };
        let mut nodes = vec![node(t0, self.s)];
        let mut strikes = Vec::with_capacity(drafts.len());
        let mut ends = run_ends.iter().peekable();
        for (k, &(dur, len, class)) in drafts.iter().enumerate() {
            self.t += dur;
            self.s += len;
            if let Some(&&(end_k, end_s)) = ends.peek()
                && end_k == k + 1
            {
                self.s = end_s;
                ends.next();
            }
            nodes.push(node(self.t, self.s));
            let amp = self.amplitude();
            let amp_up = amp * self.vertical_share(class, len);
            strikes.push((self.t, class, amp, amp_up));
            self.steps.push(PlannedStep {
                t: self.t,
                s: self.s,
                length: len,
                in_place: false,
            });
        }
        set_node_rates(&mut nodes, &drafts);
        self.bouts.push(Bout {
            t0,
            t1: self.t,
            s1: self.s,
            nodes,
        });
        self.episodes.push(Episode::new(t0, &strikes));
    }

    fn finish(self) -> Result<Timeline, SimError> {
        let t = self.t;
        if !(t.is_finite() && t > 0.0 && t < 86_400.0) {
            return Err(SimError::InvalidRoute {
                reason: format!("the walk lasts {t} s; it must be between 0 and 24 h"),
            });
        }
        let end_t = self.episodes.iter().map(|e| e.t_end).fold(t, f64::max);
        Ok(Timeline {
            bouts: self.bouts,
            spots: self.spots,
            episodes: self.episodes,
            steps: self.steps,
            end_t,
        })
    }
}

/// Builds the geometry and the timeline of a plan.
pub(crate) fn build(
    plan: &Plan,
    settings: &SimSettings,
    route_rng: &mut Rng,
    amp_rng: &mut Rng,
) -> Result<(Geometry, Timeline), SimError> {
    let geometry = Geometry::new(plan);
    let mut schedule = Schedule::new(&settings.gait, route_rng, amp_rng);
    let mut element = 0usize;
    for action in &plan.actions {
        match action {
            Action::Stand(d) => schedule.t += d,
            Action::TurnInPlace {
                angle_deg,
                rate_dps,
                ramp_s,
                step_rate_hz,
            } => schedule.turn_in_place(*angle_deg, *rate_dps, *ramp_s, *step_rate_hz),
            Action::Walk(legs) => {
                let els = geometry
                    .elements()
                    .get(element..element + legs.len())
                    .ok_or_else(|| SimError::InvalidRoute {
                        reason: "route legs and geometry disagree".into(),
                    })?;
                element += legs.len();
                schedule.walk(els, legs);
            }
        }
    }
    Ok((geometry, schedule.finish()?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Stream, stream};
    use crate::scenario::Scenario;

    fn built(scenario: Scenario, seed: u64) -> (Geometry, Timeline) {
        let settings = SimSettings::default();
        let plan = scenario.plan(&settings);
        let mut a = stream(seed, Stream::Route);
        let mut b = stream(seed, Stream::GaitAmplitude);
        build(&plan, &settings, &mut a, &mut b).unwrap()
    }

    #[test]
    fn distance_never_goes_backwards_and_accelerations_are_human() {
        for scenario in Scenario::ALL {
            for seed in 0..6 {
                let (geometry, timeline) = built(scenario, seed);
                let mut t = 0.0;
                let mut max_acc: f64 = 0.0;
                let mut max_speed: f64 = 0.0;
                let mut at = (0.0, 0.0, 0.0, 0.0);
                while t < timeline.end_t {
                    let [s, v, a] = timeline.s_at(t);
                    assert!(v >= -1e-9, "{scenario} seed {seed}: speed {v} at {t}");
                    assert!(s <= geometry.length_m + 1e-9);
                    if a.abs() > max_acc {
                        at = (t, s, v, a);
                    }
                    max_acc = max_acc.max(a.abs());
                    max_speed = max_speed.max(v);
                    t += 0.005;
                }
                assert!(
                    max_acc < 3.0,
                    "{scenario} seed {seed}: {max_acc} m/s² at {at:?}"
                );
                assert!(max_speed < 2.2, "{scenario} seed {seed}: {max_speed} m/s");
            }
        }
    }

    #[test]
    fn heel_strikes_are_in_time_order_and_cover_the_route() {
        for scenario in Scenario::ALL {
            let (geometry, timeline) = built(scenario, 3);
            let total: f64 = timeline.steps.iter().map(|s| s.length).sum();
            assert!((total - geometry.length_m).abs() < 1e-6 * geometry.length_m);
            for w in timeline.steps.windows(2) {
                let [a, b] = w else { unreachable!() };
                assert!(b.t > a.t + 0.25, "{scenario}: steps {a:?} {b:?}");
            }
        }
    }

    #[test]
    fn position_is_the_integral_of_the_heading() {
        let (geometry, _) = built(Scenario::Urban, 1);
        let h = 1e-4;
        let mut s = 0.05;
        while s < geometry.length_m - 0.1 {
            let p = geometry.at(s);
            let a = geometry.at(s - h);
            let b = geometry.at(s + h);
            let de = (b.en[0] - a.en[0]) / (2.0 * h);
            let dn = (b.en[1] - a.en[1]) / (2.0 * h);
            assert!(
                (de - p.course.sin()).abs() < 1e-6 && (dn - p.course.cos()).abs() < 1e-6,
                "at {s}"
            );
            let dk = (b.heading[0] - a.heading[0]) / (2.0 * h);
            assert!((dk - p.heading[1]).abs() < 1e-5, "curvature at {s}");
            s += 0.37;
        }
    }
}
