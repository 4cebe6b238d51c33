//! The MLS-MPM step (Hu et al. 2018): particle-to-grid scatter with APIC affine momentum and
//! the stress term, grid update with gravity and colliders, grid-to-particle gather with the
//! plastic return map. One [`MpmSolver::advance`] covers a fixed period (the robot's 1 ms) in
//! the fewest equal substeps the CFL condition allows, so substeps divide the period exactly.

use nalgebra::{Matrix3, Vector3};

use crate::grid::{Grid, Node};
use crate::material::{Constants, MpmMaterial, update_particle};
use crate::particles::{ParticleChunk, Particles};
use crate::pool::Team;
use crate::settings::{MAX_THREADS, MpmSettings, SettingsError, validate_material};
use crate::sphere::{Sphere, SphereDrive};

/// What one [`MpmSolver::advance`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TickReport {
    /// Substeps taken.
    pub substeps: usize,
    /// Substep length (s).
    pub dt: f64,
    /// Mean force of the dough on the sphere over the period (N), from the grid's momentum
    /// exchange.
    pub contact_force: [f64; 3],
    /// Mean force of the dough on the table over the period (N).
    pub table_force: [f64; 3],
    /// Largest particle speed at the end (m/s).
    pub max_speed: f64,
    /// Particles advanced × substeps.
    pub particle_steps: u64,
    /// The CFL condition asked for more than `max_substeps`: the step is less stable than
    /// the CFL number says.
    pub cfl_clamped: bool,
}

/// Per-worker results of the grid phase.
#[derive(Debug, Clone, Copy, Default)]
struct GridOut {
    sphere_impulse: [f64; 3],
    table_impulse: [f64; 3],
}

/// Per-worker results of the gather phase.
#[derive(Debug, Clone, Copy)]
struct GatherOut {
    lo: [i64; 3],
    hi: [i64; 3],
    max_speed: f64,
    lost: usize,
    active: usize,
}

impl Default for GatherOut {
    fn default() -> Self {
        Self {
            lo: [i64::MAX; 3],
            hi: [i64::MIN; 3],
            max_speed: 0.0,
            lost: 0,
            active: 0,
        }
    }
}

/// The simulator of one dough body, a table and an optional sphere.
///
/// ```
/// use knead_mpm::{MpmMaterial, MpmSettings, MpmSolver, Particles};
/// let material = MpmMaterial { youngs_modulus: 8e3, poisson_ratio: 0.3, yield_stress: 800.0,
///                              hardening_modulus: 0.0, density: 1200.0 };
/// let settings = MpmSettings::default();
/// let spacing = settings.dx / settings.particles_per_cell_axis as f64;
/// let dough = Particles::block([-0.03, -0.03, 0.0], [0.06, 0.06, 0.04], spacing, 1200.0);
/// let mut sim = MpmSolver::new(settings, material, dough, None).unwrap();
/// let tick = sim.advance(1e-3);
/// assert_eq!(tick.substeps, 1); // Δx = 7.5 mm and c ≈ 3 m/s: one substep per millisecond
/// ```
pub struct MpmSolver {
    settings: MpmSettings,
    constants: Constants,
    material: MpmMaterial,
    particles: Particles,
    sphere: Option<Sphere>,
    grid: Grid,
    team: Team,
    time: f64,
    lost: usize,
    active: usize,
    max_speed: f64,
    gravity_scale: f64,
    damping_rate: f64,
    total_particle_steps: u64,
}

/// Runs `f` on every item, item i on worker i of `team` (so the split, and with it the result,
/// never depends on timing).
fn for_each<T: Send>(team: &Team, items: &mut [T], f: &(dyn Fn(&mut T) + Sync)) {
    struct Items<T>(*mut T);
    // SAFETY: each worker index touches only its own item (below).
    unsafe impl<T: Send> Sync for Items<T> {}
    let n = items.len();
    let base = Items(items.as_mut_ptr());
    let base = &base;
    team.run(&move |i| {
        if i < n {
            // SAFETY: i < n and each index runs on exactly one thread per phase, so the
            // mutable borrows are disjoint and end before `run` returns.
            f(unsafe { &mut *base.0.add(i) });
        }
    });
}

/// Quadratic B-spline weights of a particle at fractional offset `fx` from its base node.
#[inline(always)]
fn weights(fx: f64) -> [f64; 3] {
    [
        0.5 * (1.5 - fx) * (1.5 - fx),
        0.75 - (fx - 1.0) * (fx - 1.0),
        0.5 * (fx - 0.5) * (fx - 0.5),
    ]
}

impl MpmSolver {
    /// A solver for `particles` with an optional `sphere`. Fails on invalid settings or
    /// material; spawns `settings.threads − 1` worker threads.
    pub fn new(
        settings: MpmSettings,
        material: MpmMaterial,
        particles: Particles,
        sphere: Option<Sphere>,
    ) -> Result<Self, SettingsError> {
        settings.validate()?;
        validate_material(&material)?;
        let team = Team::new(settings.threads).map_err(|e| SettingsError::OutOfRange {
            field: "threads",
            message: format!("cannot start the worker threads: {e}"),
        })?;
        let mut solver = Self {
            constants: material.constants(),
            material,
            grid: Grid::new(settings.threads),
            settings,
            particles,
            sphere,
            team,
            time: 0.0,
            lost: 0,
            active: 0,
            max_speed: 0.0,
            gravity_scale: 1.0,
            damping_rate: 0.0,
            total_particle_steps: 0,
        };
        // Retire particles that start outside the domain, set stresses and size the grid.
        let out = solver.gather_stats();
        solver.lost = out.lost;
        solver.active = out.active;
        solver.resize_grid(&out);
        let k = solver.constants;
        let p = &mut solver.particles;
        for i in 0..p.len() {
            let u = update_particle(&k, &p.f[i], p.alpha[i], &p.rot[i]);
            p.f[i] = u.f;
            p.tau[i] = u.tau;
            p.rot[i] = u.v;
        }
        Ok(solver)
    }

    /// The settings.
    pub fn settings(&self) -> &MpmSettings {
        &self.settings
    }

    /// The material.
    pub fn material(&self) -> &MpmMaterial {
        &self.material
    }

    /// The particles.
    pub fn particles(&self) -> &Particles {
        &self.particles
    }

    /// The sphere, if any.
    pub fn sphere(&self) -> Option<&Sphere> {
        self.sphere.as_ref()
    }

    /// The sphere, to change its drive.
    pub fn sphere_mut(&mut self) -> Option<&mut Sphere> {
        self.sphere.as_mut()
    }

    /// Simulated time since construction or the last [`reset_time`](Self::reset_time) (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Sets simulated time to 0 (scene time starts after the pre-settle).
    pub fn reset_time(&mut self) {
        self.time = 0.0;
    }

    /// Particles retired for leaving the domain.
    pub fn lost_particles(&self) -> usize {
        self.lost
    }

    /// Particles still simulated.
    pub fn active_particles(&self) -> usize {
        self.active
    }

    /// All particle·substeps taken so far.
    pub fn total_particle_steps(&self) -> u64 {
        self.total_particle_steps
    }

    /// Grid nodes in use.
    pub fn grid_nodes(&self) -> usize {
        self.grid.nodes()
    }

    /// Mass-proportional damping of grid velocities (1/s); 0 (default) for none.
    pub fn set_damping(&mut self, rate: f64) {
        self.damping_rate = rate.max(0.0);
    }

    /// Scale of gravity in (0 … 1], for ramping it in during a settle.
    pub fn set_gravity_scale(&mut self, scale: f64) {
        self.gravity_scale = scale;
    }

    /// Substeps the CFL condition asks for to cover `period` (before clamping).
    pub fn substeps_for(&self, period: f64) -> usize {
        let sphere_speed = self
            .sphere
            .map(|s| Vector3::from(s.velocity).norm())
            .unwrap_or(0.0);
        let speed = self.material.wave_speed() + self.max_speed.max(sphere_speed);
        let dt_max = self.settings.cfl * self.settings.dx / speed;
        let n = (period / dt_max).ceil();
        if n.is_finite() {
            n.max(1.0) as usize
        } else {
            usize::MAX
        }
    }

    /// Lets the dough come to rest under gravity before scene time 0: gravity ramps in over
    /// the first half of `seconds` while grid velocities are damped at `damping_rate` (1/s),
    /// the sphere held still. Time is reset to 0 afterwards.
    pub fn settle(&mut self, seconds: f64, damping_rate: f64, period: f64) {
        let saved_drive = self.sphere.map(|s| s.drive);
        if let Some(s) = self.sphere.as_mut() {
            s.drive = SphereDrive::Kinematic { velocity: [0.0; 3] };
        }
        let ticks = (seconds / period).round() as usize;
        let ramp = (ticks / 2).max(1);
        self.set_damping(damping_rate);
        for t in 0..ticks {
            self.set_gravity_scale(((t + 1) as f64 / ramp as f64).min(1.0));
            self.advance(period);
        }
        self.set_gravity_scale(1.0);
        self.set_damping(0.0);
        if let (Some(s), Some(d)) = (self.sphere.as_mut(), saved_drive) {
            s.drive = d;
            s.velocity = [0.0; 3];
        }
        for v in &mut self.particles.v {
            *v = Vector3::zeros();
        }
        for c in &mut self.particles.c {
            *c = Matrix3::zeros();
        }
        self.max_speed = 0.0;
        self.time = 0.0;
    }

    /// Advances by `period` seconds in equal CFL-limited substeps.
    pub fn advance(&mut self, period: f64) -> TickReport {
        let wanted = self.substeps_for(period);
        let substeps = wanted.min(self.settings.max_substeps);
        let dt = period / substeps as f64;
        let mut report = TickReport {
            substeps,
            dt,
            cfl_clamped: wanted > substeps,
            ..TickReport::default()
        };
        for _ in 0..substeps {
            let (sphere_impulse, table_impulse) = self.substep(dt);
            for i in 0..3 {
                report.contact_force[i] -= sphere_impulse[i] / period;
                report.table_force[i] -= table_impulse[i] / period;
            }
            report.particle_steps += self.active as u64;
        }
        self.total_particle_steps += report.particle_steps;
        report.max_speed = self.max_speed;
        report
    }

    /// One substep; returns the impulses the sphere and the table gave the dough.
    fn substep(&mut self, dt: f64) -> ([f64; 3], [f64; 3]) {
        let workers = self.settings.threads;
        let n = self.particles.len();
        let dx = self.settings.dx;
        let nodes = self.grid.nodes();
        let origin = self.grid.origin;
        let dims = self.grid.dims;

        // 1. Particle to grid: each worker into its own buffer.
        {
            let mass = self.particles.mass;
            let volume = self.particles.volume;
            let mut jobs = share_particles(
                self.particles.chunk(0..n),
                workers,
                self.grid.buffers.iter_mut(),
            );
            let scatter = |job: &mut Option<(ParticleChunk<'_>, &mut Vec<Node>)>| {
                if let Some((p, buffer)) = job.as_mut() {
                    scatter(p, &mut buffer[..nodes], origin, dims, dx, dt, mass, volume);
                }
            };
            for_each(&self.team, &mut jobs[..workers], &scatter);
        }

        // 2. Grid: sum the buffers in order, momentum to velocity, gravity, colliders.
        let gravity: [f64; 3] =
            std::array::from_fn(|i| self.settings.gravity[i] * self.gravity_scale);
        let damping = 1.0 / (1.0 + self.damping_rate * dt);
        let sphere = self.sphere;
        let table = self
            .settings
            .table_height
            .map(|h| (h, self.settings.table_friction));
        let min_mass = self.particles.mass * 1e-9;
        let (first, others) = self.grid.buffers.split_first_mut().expect("a buffer");
        let others: &[Vec<Node>] = others;
        let mut grid_out = [GridOut::default(); MAX_THREADS];
        {
            let mut rest: &mut [Node] = &mut first[..nodes];
            let mut jobs: [Option<(usize, &mut [Node], &mut GridOut)>; MAX_THREADS] =
                std::array::from_fn(|_| None);
            let mut outs = grid_out.iter_mut();
            let mut start = 0;
            for (w, job) in jobs.iter_mut().enumerate().take(workers) {
                let end = (w + 1) * nodes / workers;
                let (mine, tail) = rest.split_at_mut(end - start);
                rest = tail;
                *job = Some((start, mine, outs.next().expect("an output per worker")));
                start = end;
            }
            let update = |job: &mut Option<(usize, &mut [Node], &mut GridOut)>| {
                if let Some((start, mine, out)) = job.as_mut() {
                    let ctx = GridContext {
                        origin,
                        dims,
                        dx,
                        dt,
                        gravity,
                        damping,
                        sphere,
                        table,
                        min_mass,
                    };
                    update_nodes(&ctx, *start, mine, others, out);
                }
            };
            for_each(&self.team, &mut jobs[..workers], &update);
        }
        let mut sphere_impulse = [0.0; 3];
        let mut table_impulse = [0.0; 3];
        for out in &grid_out[..workers] {
            for i in 0..3 {
                sphere_impulse[i] += out.sphere_impulse[i];
                table_impulse[i] += out.table_impulse[i];
            }
        }

        // 3. The sphere moves under the dough's reaction.
        if let Some(s) = self.sphere.as_mut() {
            let contact = std::array::from_fn(|i| -sphere_impulse[i] / dt);
            s.integrate(contact, self.settings.gravity, dt);
        }

        // 4. Grid to particles: velocities, positions, deformation, plasticity.
        let mut gather_out = [GatherOut::default(); MAX_THREADS];
        {
            let grid: &[Node] = &self.grid.buffers[0][..nodes];
            let k = self.constants;
            let lo = std::array::from_fn(|i| self.settings.domain_min[i] + 2.0 * dx);
            let hi = std::array::from_fn(|i| self.settings.domain_max[i] - 2.0 * dx);
            let mut jobs =
                share_particles(self.particles.chunk(0..n), workers, gather_out.iter_mut());
            let g2p = |job: &mut Option<(ParticleChunk<'_>, &mut GatherOut)>| {
                if let Some((p, out)) = job.as_mut() {
                    gather(p, grid, origin, dims, dx, dt, &k, lo, hi, out);
                }
            };
            for_each(&self.team, &mut jobs[..workers], &g2p);
        }
        let merged = merge(&gather_out[..workers]);
        self.lost += merged.lost;
        self.active = merged.active;
        self.max_speed = merged.max_speed;
        self.resize_grid(&merged);
        self.time += dt;
        (sphere_impulse, table_impulse)
    }

    /// Bounding box, speed and domain check of all particles, outside the substep.
    fn gather_stats(&mut self) -> GatherOut {
        let dx = self.settings.dx;
        let lo: [f64; 3] = std::array::from_fn(|i| self.settings.domain_min[i] + 2.0 * dx);
        let hi: [f64; 3] = std::array::from_fn(|i| self.settings.domain_max[i] - 2.0 * dx);
        let mut out = GatherOut::default();
        let p = &mut self.particles;
        for i in 0..p.len() {
            if !p.active[i] {
                continue;
            }
            if !(0..3).all(|a| p.x[i][a] >= lo[a] && p.x[i][a] <= hi[a]) {
                p.active[i] = false;
                p.v[i] = Vector3::zeros();
                out.lost += 1;
                continue;
            }
            out.active += 1;
            out.max_speed = out.max_speed.max(p.v[i].norm());
            for a in 0..3 {
                let b = (p.x[i][a] / dx - 0.5).floor() as i64;
                out.lo[a] = out.lo[a].min(b);
                out.hi[a] = out.hi[a].max(b);
            }
        }
        out
    }

    fn resize_grid(&mut self, out: &GatherOut) {
        if out.active == 0 {
            self.grid.cover([0; 3], [0; 3]);
        } else {
            self.grid.cover(out.lo, out.hi);
        }
    }
}

/// Splits the particles into `workers` contiguous, nearly equal ranges, each paired with the
/// next item of `extra` (that worker's buffer or output).
fn share_particles<'a, T>(
    all: ParticleChunk<'a>,
    workers: usize,
    mut extra: impl Iterator<Item = T>,
) -> [Option<(ParticleChunk<'a>, T)>; MAX_THREADS] {
    let n = all.x.len();
    let mut jobs: [Option<(ParticleChunk<'a>, T)>; MAX_THREADS] = std::array::from_fn(|_| None);
    let mut rest = all;
    let mut start = 0;
    for (w, job) in jobs.iter_mut().enumerate().take(workers) {
        let end = (w + 1) * n / workers;
        let (mine, others) = rest.split_at(end - start);
        rest = others;
        start = end;
        *job = Some((mine, extra.next().expect("one per worker")));
    }
    jobs
}

fn merge(outs: &[GatherOut]) -> GatherOut {
    let mut m = GatherOut::default();
    for o in outs {
        for a in 0..3 {
            m.lo[a] = m.lo[a].min(o.lo[a]);
            m.hi[a] = m.hi[a].max(o.hi[a]);
        }
        m.max_speed = m.max_speed.max(o.max_speed);
        m.lost += o.lost;
        m.active += o.active;
    }
    m
}

/// Local base node and fractional offset of a particle on the grid.
#[inline(always)]
fn locate(x: &Vector3<f64>, origin: [i64; 3], inv_dx: f64) -> ([usize; 3], [f64; 3]) {
    let mut base = [0usize; 3];
    let mut fx = [0.0; 3];
    for a in 0..3 {
        let s = x[a] * inv_dx;
        let b = (s - 0.5).floor();
        fx[a] = s - b;
        base[a] = (b as i64 - origin[a]) as usize;
    }
    (base, fx)
}

/// Particle-to-grid scatter of one chunk into `buffer` (cleared first).
#[allow(clippy::too_many_arguments)]
fn scatter(
    p: &ParticleChunk<'_>,
    buffer: &mut [Node],
    origin: [i64; 3],
    dims: [usize; 3],
    dx: f64,
    dt: f64,
    mass: f64,
    volume: f64,
) {
    buffer.fill([0.0; 4]);
    let inv_dx = 1.0 / dx;
    let stress_scale = -dt * volume * 4.0 * inv_dx * inv_dx;
    let (sy, sx) = (dims[2], dims[1] * dims[2]);
    for i in 0..p.x.len() {
        if !p.active[i] {
            continue;
        }
        let (base, fx) = locate(&p.x[i], origin, inv_dx);
        let w = [weights(fx[0]), weights(fx[1]), weights(fx[2])];
        // Node momentum w·(m v + A (o − fx) Δx), A = stress term + m C.
        let ad = (p.tau[i] * stress_scale + p.c[i] * mass) * dx;
        let q0 = p.v[i] * mass - ad * Vector3::from(fx);
        let (c0, c1, c2) = (
            ad.column(0).into_owned(),
            ad.column(1).into_owned(),
            ad.column(2).into_owned(),
        );
        let row = base[0] * sx + base[1] * sy + base[2];
        for a in 0..3 {
            let qa = q0 + c0 * a as f64;
            for b in 0..3 {
                let qb = qa + c1 * b as f64;
                let wab = w[0][a] * w[1][b];
                let idx = row + a * sx + b * sy;
                for c in 0..3 {
                    let q = qb + c2 * c as f64;
                    let wt = wab * w[2][c];
                    let node = &mut buffer[idx + c];
                    node[0] += wt * q[0];
                    node[1] += wt * q[1];
                    node[2] += wt * q[2];
                    node[3] += wt * mass;
                }
            }
        }
    }
}

/// Everything the grid phase reads.
struct GridContext {
    origin: [i64; 3],
    dims: [usize; 3],
    dx: f64,
    dt: f64,
    gravity: [f64; 3],
    damping: f64,
    sphere: Option<Sphere>,
    table: Option<(f64, f64)>,
    min_mass: f64,
}

/// Nodes deeper inside the sphere than this many Δx are pushed out (the sphere started inside
/// the dough, or was driven into it faster than contact can act).
const DEEP_CELLS: f64 = 1.0;
/// Fraction of the excess depth removed per substep, and the speed cap of that push (m/s).
const PUSH_RATE: f64 = 0.2;
const PUSH_MAX_SPEED: f64 = 0.5;

/// Sums the other workers' buffers into `mine` (nodes `start ..`), turns momentum into
/// velocity and applies gravity, damping and the colliders.
fn update_nodes(
    ctx: &GridContext,
    start: usize,
    mine: &mut [Node],
    others: &[Vec<Node>],
    out: &mut GridOut,
) {
    let (nz, nyz) = (ctx.dims[2], ctx.dims[1] * ctx.dims[2]);
    for (offset, node) in mine.iter_mut().enumerate() {
        let idx = start + offset;
        for o in others {
            let n = &o[idx];
            node[0] += n[0];
            node[1] += n[1];
            node[2] += n[2];
            node[3] += n[3];
        }
        let m = node[3];
        if m <= ctx.min_mass {
            *node = [0.0, 0.0, 0.0, m];
            continue;
        }
        let mut v = [0.0; 3];
        for a in 0..3 {
            v[a] = (node[a] / m + ctx.dt * ctx.gravity[a]) * ctx.damping;
        }
        let local = [idx / nyz, (idx / nz) % ctx.dims[1], idx % nz];
        let x: [f64; 3] =
            std::array::from_fn(|a| (ctx.origin[a] + local[a] as i64) as f64 * ctx.dx);
        if let Some(s) = &ctx.sphere {
            let before = v;
            sphere_contact(s, &x, &mut v, ctx.dx, ctx.dt);
            for a in 0..3 {
                out.sphere_impulse[a] += m * (v[a] - before[a]);
            }
        }
        if let Some((height, mu)) = ctx.table
            && x[2] <= height
            && v[2] < 0.0
        {
            let before = v;
            let vn = v[2];
            let vt = (v[0] * v[0] + v[1] * v[1]).sqrt();
            let keep = if vt > 0.0 {
                (1.0 - mu * (-vn) / vt).max(0.0)
            } else {
                0.0
            };
            v = [v[0] * keep, v[1] * keep, 0.0];
            for a in 0..3 {
                out.table_impulse[a] += m * (v[a] - before[a]);
            }
        }
        *node = [v[0], v[1], v[2], m];
    }
}

/// Coulomb contact of a grid node at `x` with velocity `v` against the sphere.
#[inline]
fn sphere_contact(s: &Sphere, x: &[f64; 3], v: &mut [f64; 3], dx: f64, dt: f64) {
    let d = [
        x[0] - s.position[0],
        x[1] - s.position[1],
        x[2] - s.position[2],
    ];
    let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let phi = dist - s.radius;
    if phi >= 0.0 {
        return;
    }
    let n = if dist > 1e-12 {
        [d[0] / dist, d[1] / dist, d[2] / dist]
    } else {
        [0.0, 0.0, 1.0]
    };
    let rel = [
        v[0] - s.velocity[0],
        v[1] - s.velocity[1],
        v[2] - s.velocity[2],
    ];
    let vn = rel[0] * n[0] + rel[1] * n[1] + rel[2] * n[2];
    let mut out = rel;
    let mut vn_out = vn;
    if vn < 0.0 {
        let t = [rel[0] - vn * n[0], rel[1] - vn * n[1], rel[2] - vn * n[2]];
        let vt = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
        let keep = if vt > 0.0 {
            (1.0 - s.friction * (-vn) / vt).max(0.0)
        } else {
            0.0
        };
        out = [t[0] * keep, t[1] * keep, t[2] * keep];
        vn_out = 0.0;
    }
    let deep = -phi - DEEP_CELLS * dx;
    if deep > 0.0 {
        let push = (PUSH_RATE * deep / dt).min(PUSH_MAX_SPEED);
        if vn_out < push {
            for a in 0..3 {
                out[a] += (push - vn_out) * n[a];
            }
        }
    }
    for a in 0..3 {
        v[a] = out[a] + s.velocity[a];
    }
}

/// Grid-to-particle gather of one chunk, then advection, deformation update and return map.
#[allow(clippy::too_many_arguments)]
fn gather(
    p: &mut ParticleChunk<'_>,
    grid: &[Node],
    origin: [i64; 3],
    dims: [usize; 3],
    dx: f64,
    dt: f64,
    k: &Constants,
    lo: [f64; 3],
    hi: [f64; 3],
    out: &mut GatherOut,
) {
    let inv_dx = 1.0 / dx;
    let (sy, sx) = (dims[2], dims[1] * dims[2]);
    for i in 0..p.x.len() {
        if !p.active[i] {
            continue;
        }
        let (base, fx) = locate(&p.x[i], origin, inv_dx);
        let w = [weights(fx[0]), weights(fx[1]), weights(fx[2])];
        let mut v = Vector3::zeros();
        let mut b = Matrix3::zeros();
        let row = base[0] * sx + base[1] * sy + base[2];
        for a in 0..3 {
            for bb in 0..3 {
                let wab = w[0][a] * w[1][bb];
                let idx = row + a * sx + bb * sy;
                for c in 0..3 {
                    let wt = wab * w[2][c];
                    let node = &grid[idx + c];
                    let gv = Vector3::new(node[0], node[1], node[2]) * wt;
                    v += gv;
                    let d = Vector3::new(a as f64 - fx[0], bb as f64 - fx[1], c as f64 - fx[2]);
                    b += gv * d.transpose();
                }
            }
        }
        let c = b * (4.0 * inv_dx);
        let x = p.x[i] + v * dt;
        let f_trial = (Matrix3::identity() + c * dt) * p.f[i];
        let u = update_particle(k, &f_trial, p.alpha[i], &p.rot[i]);
        let finite = x.iter().all(|s| s.is_finite()) && u.f.iter().all(|s| s.is_finite());
        let inside = (0..3).all(|a| x[a] >= lo[a] && x[a] <= hi[a]);
        if !(finite && inside) {
            p.active[i] = false;
            p.v[i] = Vector3::zeros();
            out.lost += 1;
            continue;
        }
        p.x[i] = x;
        p.v[i] = v;
        p.c[i] = c;
        p.f[i] = u.f;
        p.tau[i] = u.tau;
        p.rot[i] = u.v;
        p.alpha[i] += u.plastic_increment;
        out.active += 1;
        out.max_speed = out.max_speed.max(v.norm());
        for a in 0..3 {
            let bse = (x[a] * inv_dx - 0.5).floor() as i64;
            out.lo[a] = out.lo[a].min(bse);
            out.hi[a] = out.hi[a].max(bse);
        }
    }
}
