//! Which plan the EE follows: the sampling planner's modes, after Venkatesh et al. (RA-L
//! 2025) and Push Anything (ICRA 2026), with the hand-written logic kept to what the design
//! allows — the first approach from above, a stall detector and the retreat once the
//! *estimate* says the task holds. Where and when the sphere touches the dough is decided by
//! the candidates' predicted gains, nothing else.
//!
//! - **C3** (act): follow C3+'s plan from where the EE is. Leave for a sample when its
//!   score (predicted gain minus the travel cost) beats the current plan's by the
//!   hysteresis: `score > (1 + h)·max(gain₀, 0) + ε`, ε = 0.1 % of doing nothing's cost; or
//!   when acting has not cut the estimated task error by `stall_progress` over
//!   `stall_window` (then samples within 1 cm of the EE are not eligible).
//! - **Reposition**: a collision-free move to the chosen candidate — up to `clearance`
//!   above the highest vertex under the move (plus the radius), across, down — at
//!   `reposition_speed`; C3 on arrival (the EE within 3 mm of the end, the move's time
//!   run). A new sample replaces the target only by the same hysteresis against the
//!   target's own score.
//! - **Retreat**: once the estimate has said the task holds for `hold_time`, the same kind
//!   of move to the EE's start; **Done** there. Done goes back to work (reason
//!   `TASK_LOST`) should the estimate say, for `hold_time`, that the task no longer holds.
//!
//! The first cycle retreats at once when the task already holds on the first estimate
//! (`TASK_HOLDS`: the dough is never touched); otherwise it repositions to the best sample
//! (`FIRST_APPROACH`); without samples, to
//! just above the top of the dough's centre.

use knead_blocks::plan::{plan_mode, plan_reason};

use crate::candidates::{Candidate, CandidateKind};

/// A move through waypoints at constant speed, starting at `start` (scene time).
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    waypoints: Vec<[f64; 3]>,
    start: f64,
    speed: f64,
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

impl Path {
    /// From `from` up to `safe_z` (when below it), across, down to `to`.
    pub fn over(from: [f64; 3], to: [f64; 3], safe_z: f64, speed: f64, start: f64) -> Path {
        let mut waypoints = vec![from];
        let z = safe_z.max(to[2]);
        if from[2] < z {
            waypoints.push([from[0], from[1], z]);
        }
        if (from[0] - to[0]).abs() > 1e-9 || (from[1] - to[1]).abs() > 1e-9 {
            waypoints.push([to[0], to[1], z.max(from[2])]);
        }
        waypoints.push(to);
        waypoints.dedup_by(|a, b| dist(*a, *b) < 1e-12);
        Path {
            waypoints,
            start,
            speed,
        }
    }

    /// The path's length (m).
    pub fn length(&self) -> f64 {
        self.waypoints.windows(2).map(|w| dist(w[0], w[1])).sum()
    }

    /// Where it ends.
    pub fn end(&self) -> [f64; 3] {
        *self.waypoints.last().expect("a path has a point")
    }

    /// Scene time at which it ends.
    pub fn end_time(&self) -> f64 {
        self.start + self.length() / self.speed
    }

    /// Position and velocity at scene time `t` (clamped to the ends).
    pub fn at(&self, t: f64) -> ([f64; 3], [f64; 3]) {
        let mut s = (t - self.start).max(0.0) * self.speed;
        for w in self.waypoints.windows(2) {
            let l = dist(w[0], w[1]);
            if s <= l && l > 0.0 {
                let f = s / l;
                let p = std::array::from_fn(|k| w[0][k] + f * (w[1][k] - w[0][k]));
                let v = std::array::from_fn(|k| (w[1][k] - w[0][k]) / l * self.speed);
                return (p, v);
            }
            s -= l;
        }
        (self.end(), [0.0; 3])
    }
}

/// The mode.
#[derive(Debug, Clone, PartialEq)]
pub enum Mode {
    /// Follow C3+ from the current state.
    C3,
    /// Move to a candidate.
    Reposition {
        /// The move.
        path: Path,
    },
    /// Move to the start.
    Retreat {
        /// The move.
        path: Path,
    },
    /// Hold at the start.
    Done,
}

impl Mode {
    /// The plan block's code.
    pub fn code(&self) -> u64 {
        match self {
            Mode::C3 => plan_mode::C3,
            Mode::Reposition { .. } => plan_mode::REPOSITION,
            Mode::Retreat { .. } => plan_mode::RETREAT,
            Mode::Done => plan_mode::DONE,
        }
    }
}

/// The mode machine's parameters (from the scene's `[planner]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeSettings {
    /// Relative hysteresis h.
    pub hysteresis: f64,
    /// Travel cost per metre.
    pub travel_cost: f64,
    /// Stall window (s).
    pub stall_window: f64,
    /// Fraction the task error must fall by over the window.
    pub stall_progress: f64,
    /// How long the task must hold on the estimate (s).
    pub hold_time: f64,
    /// Repositioning speed (m/s).
    pub speed: f64,
    /// Clearance above the dough for moves (m).
    pub clearance: f64,
    /// Sphere radius (m).
    pub radius: f64,
    /// Where the EE started (the retreat point).
    pub home: [f64; 3],
}

impl ModeSettings {
    /// The settings of `scene`'s `[planner]`, its EE radius and start.
    pub fn of_scene(scene: &knead_model::Scene) -> Self {
        let p = &scene.spec.planner;
        ModeSettings {
            hysteresis: p.hysteresis,
            travel_cost: p.travel_cost,
            stall_window: p.stall_window,
            stall_progress: p.stall_progress,
            hold_time: p.hold_time,
            speed: p.reposition_speed,
            clearance: p.clearance,
            radius: scene.world.ee_radius,
            home: scene.ee_start,
        }
    }
}

/// What the planner sees this cycle.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    /// Scene time of the estimate (s).
    pub time: f64,
    /// Scene time of the plan's first knot (s): moves start there.
    pub first_knot: f64,
    /// EE position.
    pub ee: [f64; 3],
    /// The estimated vertex positions (3 per vertex): moves clear the dough under them.
    pub vertices: &'a [f64],
    /// Estimated task error.
    pub task_error: f64,
    /// The task holds on the estimate.
    pub task_holds: bool,
    /// The candidates.
    pub candidates: &'a [Candidate],
    /// Their predicted gains (None: the candidate's plan failed).
    pub gains: &'a [Option<f64>],
    /// Doing nothing's cost (ε of the hysteresis is 0.1 % of it).
    pub idle_cost: f64,
}

/// A mode change, for the log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeEvent {
    /// Scene time (s).
    pub time: f64,
    /// plan_mode code.
    pub mode: u64,
    /// plan_reason code.
    pub reason: u64,
    /// The candidate chosen.
    pub chosen: usize,
    /// Its EE position.
    pub target: [f64; 3],
}

/// The decision of one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// plan_mode code.
    pub mode: u64,
    /// plan_reason code (KEPT when unchanged).
    pub reason: u64,
    /// The candidate acted from (0) or moved to.
    pub chosen: usize,
    /// Each candidate's compared score (gain − travel; NaN for a failed one).
    pub score_of_chosen: f64,
}

/// The machine.
#[derive(Debug, Clone)]
pub struct ModeMachine {
    settings: ModeSettings,
    mode: Option<Mode>,
    history: Vec<(f64, f64)>,
    holds_since: Option<f64>,
    lost_since: Option<f64>,
    events: Vec<ModeEvent>,
    scores: Vec<f64>,
}

impl ModeMachine {
    /// A machine that has not started.
    pub fn new(settings: ModeSettings) -> Self {
        ModeMachine {
            settings,
            mode: None,
            history: Vec::new(),
            holds_since: None,
            lost_since: None,
            events: Vec::new(),
            scores: Vec::new(),
        }
    }

    /// Starts over.
    pub fn reset(&mut self) {
        *self = ModeMachine::new(self.settings);
    }

    /// The current mode (None before the first cycle).
    pub fn mode(&self) -> Option<&Mode> {
        self.mode.as_ref()
    }

    /// The repositioning target, if moving to one.
    pub fn target(&self) -> Option<[f64; 3]> {
        match &self.mode {
            Some(Mode::Reposition { path }) => Some(path.end()),
            _ => None,
        }
    }

    /// Mode changes so far.
    pub fn events(&self) -> &[ModeEvent] {
        &self.events
    }

    /// The last cycle's compared scores, per candidate (NaN: failed).
    pub fn scores(&self) -> &[f64] {
        &self.scores
    }

    /// The height a move from `from` to `to` must keep: `clearance` above the highest vertex
    /// the sphere could pass over (within its radius plus the clearance of the move's line in
    /// x, y), plus the radius.
    fn safe_z(&self, vertices: &[f64], from: [f64; 3], to: [f64; 3]) -> f64 {
        let reach = self.settings.radius + self.settings.clearance;
        let (dx, dy) = (to[0] - from[0], to[1] - from[1]);
        let l2 = dx * dx + dy * dy;
        let highest = vertices
            .chunks_exact(3)
            .filter(|p| {
                let t = if l2 > 0.0 {
                    (((p[0] - from[0]) * dx + (p[1] - from[1]) * dy) / l2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let (cx, cy) = (from[0] + t * dx, from[1] + t * dy);
                ((p[0] - cx).powi(2) + (p[1] - cy).powi(2)).sqrt() <= reach
            })
            .map(|p| p[2])
            .fold(f64::MIN, f64::max);
        highest + self.settings.radius + self.settings.clearance
    }

    fn travel(&self, vertices: &[f64], from: [f64; 3], to: [f64; 3]) -> f64 {
        Path::over(from, to, self.safe_z(vertices, from, to), 1.0, 0.0).length()
            * self.settings.travel_cost
    }

    fn enter(&mut self, o: &Observation<'_>, mode: Mode, reason: u64, chosen: usize) {
        if mode == Mode::C3 {
            self.history.clear();
        }
        let target = match &mode {
            Mode::Reposition { path } | Mode::Retreat { path } => path.end(),
            _ => o.ee,
        };
        self.events.push(ModeEvent {
            time: o.time,
            mode: mode.code(),
            reason,
            chosen,
            target,
        });
        self.mode = Some(mode);
    }

    /// Enters `mode` and says so: the decision of a cycle that changes mode.
    fn switch(
        &mut self,
        o: &Observation<'_>,
        mode: Mode,
        reason: u64,
        chosen: usize,
        score_of_chosen: f64,
    ) -> Decision {
        self.enter(o, mode, reason, chosen);
        Decision {
            mode: 0,
            reason,
            chosen,
            score_of_chosen,
        }
    }

    fn move_to(&self, o: &Observation<'_>, to: [f64; 3]) -> Path {
        Path::over(
            o.ee,
            to,
            self.safe_z(o.vertices, o.ee, to),
            self.settings.speed,
            o.first_knot,
        )
    }

    /// Decides this cycle's mode.
    pub fn decide(&mut self, o: &Observation<'_>) -> Decision {
        let s = self.settings;
        // Each candidate's score: its gain less the travel to it.
        self.scores = o
            .candidates
            .iter()
            .zip(o.gains)
            .map(|(c, g)| match g {
                None => f64::NAN,
                Some(g) => match c.kind {
                    CandidateKind::Current => *g,
                    _ => g - self.travel(o.vertices, o.ee, c.position),
                },
            })
            .collect();
        if o.task_holds {
            self.holds_since.get_or_insert(o.time);
            self.lost_since = None;
        } else {
            self.holds_since = None;
            self.lost_since.get_or_insert(o.time);
        }
        let held = self.holds_since.is_some_and(|t| o.time - t >= s.hold_time);
        let lost = self.lost_since.is_some_and(|t| o.time - t >= s.hold_time);
        let eps = 1e-3 * o.idle_cost.max(0.0);
        let best = |exclude_near: Option<[f64; 3]>, scores: &[f64]| {
            (0..o.candidates.len())
                .filter(|&i| o.candidates[i].kind == CandidateKind::Sample)
                .filter(|&i| scores[i].is_finite())
                .filter(|&i| {
                    exclude_near.is_none_or(|p| {
                        let c = o.candidates[i].position;
                        ((c[0] - p[0]).powi(2) + (c[1] - p[1]).powi(2)).sqrt() > 0.01
                    })
                })
                .max_by(|&a, &b| scores[a].total_cmp(&scores[b]).then(b.cmp(&a)))
        };
        let scores = self.scores.clone();
        let keep = |chosen: usize, score: f64| Decision {
            mode: 0,
            reason: plan_reason::KEPT,
            chosen,
            score_of_chosen: score,
        };
        let mut decision = match self.mode.clone() {
            // The task holds on the first estimate: nothing to do, never touch the dough.
            None if o.task_holds => {
                let path = self.move_to(o, s.home);
                self.switch(
                    o,
                    Mode::Retreat { path },
                    plan_reason::TASK_HOLDS,
                    0,
                    f64::NAN,
                )
            }
            None => {
                let chosen = best(None, &scores);
                let to = match chosen {
                    Some(i) => o.candidates[i].position,
                    None => o.candidates[0].position,
                };
                let path = self.move_to(o, to);
                self.switch(
                    o,
                    Mode::Reposition { path },
                    plan_reason::FIRST_APPROACH,
                    chosen.unwrap_or(0),
                    chosen.map_or(f64::NAN, |i| scores[i]),
                )
            }
            Some(Mode::C3) => {
                let current = scores[0];
                self.history.push((o.time, o.task_error));
                let since = self.history.first().map_or(o.time, |h| h.0);
                let stalled = o.time - since >= s.stall_window && {
                    let then = self
                        .history
                        .iter()
                        .rev()
                        .find(|h| o.time - h.0 >= s.stall_window)
                        .map_or(o.task_error, |h| h.1);
                    o.task_error > (1.0 - s.stall_progress) * then
                };
                if held {
                    let path = self.move_to(o, s.home);
                    self.switch(
                        o,
                        Mode::Retreat { path },
                        plan_reason::TASK_HOLDS,
                        0,
                        current,
                    )
                } else if let Some(i) = best(None, &scores)
                    .filter(|&i| scores[i] > (1.0 + s.hysteresis) * current.max(0.0) + eps)
                {
                    let path = self.move_to(o, o.candidates[i].position);
                    self.switch(
                        o,
                        Mode::Reposition { path },
                        plan_reason::BETTER_SAMPLE,
                        i,
                        scores[i],
                    )
                } else if stalled && let Some(i) = best(Some(o.ee), &scores) {
                    let path = self.move_to(o, o.candidates[i].position);
                    self.switch(
                        o,
                        Mode::Reposition { path },
                        plan_reason::STALL,
                        i,
                        scores[i],
                    )
                } else {
                    keep(0, current)
                }
            }
            Some(Mode::Reposition { path }) => {
                let target_index = o
                    .candidates
                    .iter()
                    .position(|c| c.kind == CandidateKind::Target);
                let target_score = target_index.map_or(f64::NAN, |i| scores[i]);
                if held {
                    let path = self.move_to(o, s.home);
                    self.switch(
                        o,
                        Mode::Retreat { path },
                        plan_reason::TASK_HOLDS,
                        0,
                        scores[0],
                    )
                } else if o.first_knot >= path.end_time() && dist(o.ee, path.end()) <= 0.003 {
                    self.switch(o, Mode::C3, plan_reason::ARRIVED, 0, scores[0])
                } else if let Some(i) = best(None, &scores).filter(|&i| {
                    scores[i] > (1.0 + s.hysteresis) * target_score.max(0.0) + eps
                        || !target_score.is_finite()
                }) && target_index.is_some()
                {
                    let path = self.move_to(o, o.candidates[i].position);
                    self.switch(
                        o,
                        Mode::Reposition { path },
                        plan_reason::BETTER_SAMPLE,
                        i,
                        scores[i],
                    )
                } else {
                    keep(target_index.unwrap_or(0), target_score)
                }
            }
            Some(Mode::Retreat { path }) => {
                if o.first_knot >= path.end_time() && dist(o.ee, path.end()) <= 0.005 {
                    self.switch(o, Mode::Done, plan_reason::RETREATED, 0, scores[0])
                } else {
                    keep(0, scores[0])
                }
            }
            Some(Mode::Done) => {
                if lost && let Some(i) = best(None, &scores) {
                    let path = self.move_to(o, o.candidates[i].position);
                    self.switch(
                        o,
                        Mode::Reposition { path },
                        plan_reason::TASK_LOST,
                        i,
                        scores[i],
                    )
                } else {
                    keep(0, scores[0])
                }
            }
        };
        decision.mode = self.mode.as_ref().expect("set above").code();
        decision
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> ModeSettings {
        ModeSettings {
            hysteresis: 2.0,
            travel_cost: 0.05,
            stall_window: 1.0,
            stall_progress: 0.05,
            hold_time: 0.5,
            speed: 0.25,
            clearance: 0.008,
            radius: 0.02,
            home: [0.0, 0.0, 0.08],
        }
    }

    fn current(at: [f64; 3]) -> Candidate {
        Candidate {
            position: at,
            velocity: [0.0; 3],
            kind: CandidateKind::Current,
        }
    }

    fn sample(at: [f64; 3]) -> Candidate {
        Candidate {
            kind: CandidateKind::Sample,
            ..current(at)
        }
    }

    const DOUGH: [f64; 6] = [0.0, 0.0, 0.037, 0.03, 0.0, 0.037];

    fn observe<'a>(
        t: f64,
        ee: [f64; 3],
        c: &'a [Candidate],
        g: &'a [Option<f64>],
        error: f64,
        holds: bool,
    ) -> Observation<'a> {
        Observation {
            time: t,
            first_knot: t + 0.05,
            ee,
            vertices: &DOUGH,
            task_error: error,
            task_holds: holds,
            candidates: c,
            gains: g,
            idle_cost: 1.0,
        }
    }

    /// Drives the machine to act (C3) at `at`.
    fn acting(at: [f64; 3]) -> ModeMachine {
        let mut m = ModeMachine::new(settings());
        let c = [current([0.0, 0.0, 0.08]), sample(at)];
        m.decide(&observe(
            0.0,
            [0.0, 0.0, 0.08],
            &c,
            &[Some(0.0), Some(0.5)],
            0.01,
            false,
        ));
        let t = match m.mode() {
            Some(Mode::Reposition { path }) => path.end_time(),
            other => panic!("{other:?}"),
        };
        let target = Candidate {
            kind: CandidateKind::Target,
            ..current(at)
        };
        let d = m.decide(&observe(t, at, &[target], &[Some(0.5)], 0.01, false));
        assert_eq!((d.mode, d.reason), (plan_mode::C3, plan_reason::ARRIVED));
        m
    }

    #[test]
    fn a_sample_must_beat_the_current_gain_by_the_hysteresis() {
        let at = [0.0, 0.0, 0.059];
        let mut m = acting(at);
        let there = [0.03, 0.0, 0.059];
        let c = [current(at), sample(there)];
        // 2.5× the current gain: not enough (hysteresis 2: 3×).
        let d = m.decide(&observe(
            10.0,
            at,
            &c,
            &[Some(0.2), Some(0.5)],
            0.009,
            false,
        ));
        assert_eq!((d.mode, d.reason), (plan_mode::C3, plan_reason::KEPT));
        // 4×: move (clear of the dough: up, across, down).
        let d = m.decide(&observe(
            10.05,
            at,
            &c,
            &[Some(0.2), Some(0.85)],
            0.008,
            false,
        ));
        assert_eq!(
            (d.mode, d.reason, d.chosen),
            (plan_mode::REPOSITION, plan_reason::BETTER_SAMPLE, 1)
        );
        assert_eq!(m.target(), Some(there));
    }

    #[test]
    fn no_progress_over_the_stall_window_forces_a_move_elsewhere() {
        let at = [0.0, 0.0, 0.059];
        let mut m = acting(at);
        // A sample at the same place does not count; one elsewhere does, though its gain is
        // below the hysteresis.
        let c = [current(at), sample(at), sample([0.03, 0.0, 0.059])];
        let g = [Some(0.3), Some(0.35), Some(0.31)];
        let mut t = 10.0;
        let mut last = None;
        while t < 11.2 {
            last = Some(m.decide(&observe(t, at, &c, &g, 0.01, false)));
            if last.unwrap().mode != plan_mode::C3 {
                break;
            }
            t += 0.05;
        }
        let d = last.unwrap();
        assert_eq!(
            (d.mode, d.reason, d.chosen),
            (plan_mode::REPOSITION, plan_reason::STALL, 2)
        );
        assert!(t >= 11.0 - 1e-9, "stalled after {:.2} s", t - 10.0);
    }

    #[test]
    fn the_estimate_holding_retreats_then_done_then_lost_resumes() {
        let at = [0.0, 0.0, 0.059];
        let mut m = acting(at);
        let c = [current(at), sample([0.03, 0.0, 0.059])];
        let g = [Some(0.0), Some(0.0)];
        let mut t = 10.0;
        // Holds for less than hold_time: keeps acting.
        let d = m.decide(&observe(t, at, &c, &g, 0.0, true));
        assert_eq!(d.mode, plan_mode::C3);
        t += 0.6;
        let d = m.decide(&observe(t, at, &c, &g, 0.0, true));
        assert_eq!(
            (d.mode, d.reason),
            (plan_mode::RETREAT, plan_reason::TASK_HOLDS)
        );
        let end = match m.mode() {
            Some(Mode::Retreat { path }) => path.end_time(),
            other => panic!("{other:?}"),
        };
        let home = settings().home;
        let d = m.decide(&observe(
            end,
            home,
            &[current(home)],
            &[Some(0.0)],
            0.0,
            true,
        ));
        assert_eq!(
            (d.mode, d.reason),
            (plan_mode::DONE, plan_reason::RETREATED)
        );
        // The estimate stops holding, for hold_time: back to work.
        let c = [current(home), sample([0.03, 0.0, 0.059])];
        let d = m.decide(&observe(
            end + 0.1,
            home,
            &c,
            &[Some(0.0), Some(0.2)],
            0.004,
            false,
        ));
        assert_eq!(d.mode, plan_mode::DONE);
        let d = m.decide(&observe(
            end + 0.7,
            home,
            &c,
            &[Some(0.0), Some(0.2)],
            0.004,
            false,
        ));
        assert_eq!(
            (d.mode, d.reason),
            (plan_mode::REPOSITION, plan_reason::TASK_LOST)
        );
    }

    #[test]
    fn a_move_climbs_over_the_dough_under_it_only() {
        let m = ModeMachine::new(settings());
        // Across two vertices 37 mm high: clear them by the clearance plus the radius.
        let z = m.safe_z(&DOUGH, [-0.01, 0.0, 0.06], [0.04, 0.0, 0.06]);
        assert!((z - (0.037 + 0.02 + 0.008)).abs() < 1e-12);
        // A move far from both needs no climb above the end points' own height.
        let z = m.safe_z(&DOUGH, [0.0, 0.2, 0.06], [0.03, 0.2, 0.06]);
        assert!(z < 0.0);
        let p = Path::over([0.0, 0.2, 0.06], [0.03, 0.2, 0.06], z, 0.25, 0.0);
        assert!((p.length() - 0.03).abs() < 1e-12);
    }
}
