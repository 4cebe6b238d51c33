//! The verdict over a run: frame by frame measures, whether the task holds on each, and
//! when it was reached (it held on every frame of at least the last [`HOLD_S`] of the log).

use crate::metrics::{FlattenMetrics, HeightMap, PushMetrics, flatten_metrics, push_metrics};

/// How long the task must hold, to the end of the log, to count as reached (s).
pub const HOLD_S: f64 = 1.0;

/// What is judged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JudgeTask {
    /// The top surface down to `target` (m above the table at `table`).
    Flatten {
        /// Target height (m above the table).
        target: f64,
        /// Tolerance (m): holds when p90 ≤ target + tolerance and max ≤ target + 2·tolerance.
        tolerance: f64,
        /// Table height (m, world z).
        table: f64,
    },
    /// The centroid to `target` on the table.
    Push {
        /// Target x, y (m).
        target: [f64; 2],
        /// Tolerance on the centroid's distance (m).
        tolerance: f64,
    },
}

impl JudgeTask {
    /// The task's name in scene files and JSON.
    pub fn name(&self) -> &'static str {
        match self {
            JudgeTask::Flatten { .. } => "flatten",
            JudgeTask::Push { .. } => "push",
        }
    }
}

/// One judged frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Frame {
    /// Scene time (s).
    pub time: f64,
    /// Flatten measures (flatten tasks).
    pub flatten: Option<FlattenMetrics>,
    /// Push measures (push tasks).
    pub push: Option<PushMetrics>,
    /// The task's condition holds on this frame.
    pub holds: bool,
    /// Particles in the frame.
    pub particles: usize,
}

/// The result of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    /// "flatten" or "push".
    pub task: &'static str,
    /// Held on every frame from `reached_at_s` to the end, for at least [`HOLD_S`], and no
    /// particle lost.
    pub reached: bool,
    /// Start of the final run of holding frames when it lasted [`HOLD_S`] or more.
    pub reached_at_s: Option<f64>,
    /// The first time the condition held for [`HOLD_S`] (it may have been lost later).
    pub first_held_s: Option<f64>,
    /// The first frame.
    pub start: Frame,
    /// The last frame.
    pub end: Frame,
    /// Particles of the first frame missing from a later one (the most over the run).
    pub lost_particles: usize,
    /// Frames judged.
    pub frames: usize,
}

/// Judges a run frame by frame.
#[derive(Debug, Clone)]
pub struct Judge {
    task: JudgeTask,
    frames: Vec<Frame>,
    start_map: Option<HeightMap>,
    map: HeightMap,
}

impl Judge {
    /// A judge of `task`.
    pub fn new(task: JudgeTask) -> Self {
        Judge {
            task,
            frames: Vec::new(),
            start_map: None,
            map: HeightMap::default(),
        }
    }

    /// The task.
    pub fn task(&self) -> JudgeTask {
        self.task
    }

    /// Judges one frame of particle centres (x y z interleaved) at scene time `time`; frames
    /// come in time order.
    pub fn push_frame(&mut self, time: f64, points: &[f64]) -> Frame {
        let frame = match self.task {
            JudgeTask::Flatten {
                target,
                tolerance,
                table,
            } => {
                let m = flatten_metrics(points, table, &mut self.map);
                if self.start_map.is_none() {
                    self.start_map = Some(self.map.clone());
                }
                Frame {
                    time,
                    flatten: Some(m),
                    push: None,
                    holds: m.p90 <= target + tolerance && m.max <= target + 2.0 * tolerance,
                    particles: m.particles,
                }
            }
            JudgeTask::Push { target, tolerance } => {
                let m = push_metrics(points, target);
                Frame {
                    time,
                    flatten: None,
                    push: Some(m),
                    holds: m.error <= tolerance,
                    particles: m.particles,
                }
            }
        };
        self.frames.push(frame);
        frame
    }

    /// Every frame so far.
    pub fn frames(&self) -> &[Frame] {
        &self.frames
    }

    /// The height maps of the first and the latest frame (flatten).
    pub fn maps(&self) -> Option<(&HeightMap, &HeightMap)> {
        self.start_map.as_ref().map(|s| (s, &self.map))
    }

    /// The verdict over the frames so far (None before the first).
    pub fn verdict(&self) -> Option<Verdict> {
        let start = *self.frames.first()?;
        let end = *self.frames.last()?;
        let lost = self
            .frames
            .iter()
            .map(|f| start.particles.saturating_sub(f.particles))
            .max()
            .unwrap_or(0);
        // The final run of holding frames.
        let mut run_start = None;
        for f in self.frames.iter().rev() {
            if !f.holds {
                break;
            }
            run_start = Some(f.time);
        }
        let reached_at_s = run_start.filter(|&t| end.time - t >= HOLD_S - 1e-9);
        // The first run that lasted HOLD_S.
        let mut first_held_s = None;
        let mut since = None;
        for f in &self.frames {
            if f.holds {
                let s = *since.get_or_insert(f.time);
                if f.time - s >= HOLD_S - 1e-9 {
                    first_held_s = Some(s);
                    break;
                }
            } else {
                since = None;
            }
        }
        Some(Verdict {
            task: self.task.name(),
            reached: reached_at_s.is_some() && lost == 0,
            reached_at_s,
            first_held_s,
            start,
            end,
            lost_particles: lost,
            frames: self.frames.len(),
        })
    }
}
