//! The default scene's dough (6 × 6 × 4 cm, E 8 kPa, ν 0.3, σ_y 800 Pa, ρ 1200 kg/m³, Δx 7.5 mm)
//! and the measurements the physics tests share.

#![allow(dead_code)]

use knead_mpm::{MpmMaterial, MpmSettings, MpmSolver, Particles, Sphere, SphereDrive};

pub const PERIOD: f64 = 1e-3;
pub const HEIGHT: f64 = 0.04;

pub fn dough() -> MpmMaterial {
    MpmMaterial {
        youngs_modulus: 8000.0,
        poisson_ratio: 0.3,
        yield_stress: 800.0,
        hardening_modulus: 0.0,
        density: 1200.0,
    }
}

pub fn block(settings: &MpmSettings, size: [f64; 3]) -> Particles {
    let spacing = settings.dx / settings.particles_per_cell_axis as f64;
    Particles::block([-size[0] / 2.0, -size[1] / 2.0, 0.0], size, spacing, 1200.0)
}

pub fn solver(material: MpmMaterial, sphere: Option<Sphere>) -> MpmSolver {
    let settings = MpmSettings::default();
    let particles = block(&settings, [0.06, 0.06, HEIGHT]);
    MpmSolver::new(settings, material, particles, sphere).expect("valid settings")
}

pub fn ball(position: [f64; 3], mass: f64, drive: SphereDrive) -> Sphere {
    Sphere {
        radius: 0.02,
        mass,
        position,
        velocity: [0.0; 3],
        friction: 0.2,
        drive,
        gravity_compensated: true,
    }
}

/// Mean height of the highest 10% of particles (m).
pub fn top_height(p: &Particles) -> f64 {
    let mut z: Vec<f64> =
        p.x.iter()
            .zip(&p.active)
            .filter(|(_, a)| **a)
            .map(|(x, _)| x[2])
            .collect();
    z.sort_by(|a, b| b.total_cmp(a));
    let k = (z.len() / 10).max(1);
    z[..k].iter().sum::<f64>() / k as f64
}

/// Height of the highest particle within `radius` of the z axis (m): the surface under the
/// sphere.
pub fn centre_height(p: &Particles, radius: f64) -> f64 {
    p.x.iter()
        .filter(|x| x[0] * x[0] + x[1] * x[1] <= radius * radius)
        .map(|x| x[2])
        .fold(f64::MIN, f64::max)
}

pub fn all_finite(sim: &MpmSolver) -> bool {
    let p = sim.particles();
    p.x.iter().all(|x| x.iter().all(|s| s.is_finite()))
        && p.v.iter().all(|v| v.iter().all(|s| s.is_finite()))
        && p.f.iter().all(|f| f.iter().all(|s| s.is_finite()))
        && sim
            .sphere()
            .is_none_or(|s| s.position.iter().chain(&s.velocity).all(|x| x.is_finite()))
}

pub fn run(sim: &mut MpmSolver, seconds: f64) {
    for _ in 0..(seconds / PERIOD).round() as usize {
        sim.advance(PERIOD);
    }
}
