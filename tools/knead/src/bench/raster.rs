//! Open-loop EE paths for the closed-loop bench's baseline (v): what a person would script
//! without a camera, laid out over the block's footprint at the start.
//!
//! - **grid**: 5 × 5 presses 17.5 mm apart, the sphere's bottom to 2 mm below the target,
//!   twice over (55 s on the default scene);
//! - **sweeps**: the sphere's bottom 1 mm below the target, dragged along rows 11.7 mm
//!   apart, three passes alternating x and y (42.5 s);
//! - **push**: behind the block at mid-height, straight along the push direction by the
//!   distance to go plus the sphere's indentation.
//!
//! Each path starts and ends at the scene's EE start and is followed under a stiff
//! Cartesian impedance (2000 N/m, critically damped).

use knead_model::{Scene, scene_sim::ScriptSpec, scene_task::TaskKind};

/// Builds waypoints from moves at a speed.
struct Path {
    points: Vec<[f64; 4]>,
    speed: f64,
}

impl Path {
    fn start(at: [f64; 3], speed: f64) -> Self {
        Path {
            points: vec![[0.0, at[0], at[1], at[2]]],
            speed,
        }
    }

    fn last(&self) -> [f64; 4] {
        *self.points.last().expect("a start")
    }

    fn to(&mut self, p: [f64; 3]) -> &mut Self {
        let l = self.last();
        let d = ((p[0] - l[1]).powi(2) + (p[1] - l[2]).powi(2) + (p[2] - l[3]).powi(2)).sqrt();
        if d > 1e-9 {
            self.points.push([l[0] + d / self.speed, p[0], p[1], p[2]]);
        }
        self
    }

    fn hold(&mut self, seconds: f64) -> &mut Self {
        let l = self.last();
        self.points.push([l[0] + seconds, l[1], l[2], l[3]]);
        self
    }

    fn script(self) -> ScriptSpec {
        ScriptSpec {
            waypoints: self.points,
            stiffness: 2000.0,
        }
    }
}

/// The block's footprint centre, half extents and height at rest.
fn footprint(scene: &Scene) -> ([f64; 2], [f64; 2], f64) {
    let (lo, size) = knead_sim::block_box(scene);
    (
        [lo[0] + 0.5 * size[0], lo[1] + 0.5 * size[1]],
        [0.5 * size[0], 0.5 * size[1]],
        lo[2] + size[2],
    )
}

/// The grid of presses.
pub fn grid(scene: &Scene) -> ScriptSpec {
    let (c, _, top) = footprint(scene);
    let r = scene.world.ee_radius;
    let target = scene.task.as_ref().map_or(top, |t| t.target_height);
    let above = top + r + 0.01;
    let bottom = target - 0.002 + r;
    let mut p = Path::start(scene.ee_start, 0.1);
    for _ in 0..2 {
        for j in 0..5 {
            for i in 0..5 {
                let x = c[0] + (i as f64 - 2.0) * 0.0175;
                let y = c[1] + (j as f64 - 2.0) * 0.0175;
                p.to([x, y, above])
                    .to([x, y, bottom])
                    .hold(0.15)
                    .to([x, y, above]);
            }
        }
    }
    p.to(scene.ee_start);
    p.script()
}

/// The sweeps.
pub fn sweeps(scene: &Scene) -> ScriptSpec {
    let (c, h, top) = footprint(scene);
    let r = scene.world.ee_radius;
    let target = scene.task.as_ref().map_or(top, |t| t.target_height);
    let above = top + r + 0.01;
    let z = target - 0.001 + r;
    let reach = [h[0] + 0.015, h[1] + 0.015];
    let mut p = Path::start(scene.ee_start, 0.05);
    for pass in 0..3 {
        let (along, across) = if pass % 2 == 0 { (0, 1) } else { (1, 0) };
        let rows = ((2.0 * reach[across]) / 0.0117).round() as usize;
        for row in 0..=rows {
            let off = -reach[across] + row as f64 * 2.0 * reach[across] / rows as f64;
            let sign = if row % 2 == 0 { -1.0 } else { 1.0 };
            let mut a = [0.0; 3];
            let mut b = [0.0; 3];
            a[along] = c[along] + sign * reach[along];
            b[along] = c[along] - sign * reach[along];
            a[across] = c[across] + off;
            b[across] = c[across] + off;
            a[2] = z;
            b[2] = z;
            if row == 0 {
                p.to([a[0], a[1], above]);
            }
            p.to(a).to(b);
        }
        let l = p.last();
        p.to([l[1], l[2], above]);
    }
    p.to(scene.ee_start);
    p.script()
}

/// The push.
pub fn push(scene: &Scene) -> ScriptSpec {
    let (c, h, top) = footprint(scene);
    let r = scene.world.ee_radius;
    let target = scene.task.as_ref().map_or(c, |t| t.target);
    let (dx, dy) = (target[0] - c[0], target[1] - c[1]);
    let l = (dx * dx + dy * dy).sqrt().max(1e-9);
    let d = [dx / l, dy / l];
    let extent = (h[0] * d[0]).abs() + (h[1] * d[1]).abs();
    let z = (0.5 * top).max(scene.world.table_height + r + 0.002);
    let back = extent + r + 0.01;
    let start = [c[0] - d[0] * back, c[1] - d[1] * back];
    let end = [start[0] + d[0] * (l + 0.012), start[1] + d[1] * (l + 0.012)];
    let mut p = Path::start(scene.ee_start, 0.05);
    p.to([start[0], start[1], top + r + 0.01])
        .to([start[0], start[1], z])
        .to([end[0], end[1], z])
        .to([end[0] - d[0] * 0.02, end[1] - d[1] * 0.02, z])
        .to([end[0] - d[0] * 0.02, end[1] - d[1] * 0.02, top + r + 0.01]);
    p.script()
}

/// The open-loop baselines for the scene's task: (name, path).
pub fn baselines(scene: &Scene) -> Vec<(&'static str, ScriptSpec)> {
    match scene.task.as_ref().map(|t| t.kind) {
        Some(TaskKind::Push) => vec![("raster_push", push(scene))],
        _ => vec![
            ("raster_grid", grid(scene)),
            ("raster_sweeps", sweeps(scene)),
        ],
    }
}
