//! Solver settings, with documented defaults and validation.

use crate::material::MpmMaterial;

/// Largest number of worker threads the solver splits work into.
pub const MAX_THREADS: usize = 16;

/// Settings of an [`MpmSolver`](crate::MpmSolver). `Default` is the project's default scene:
/// Δx = 7.5 mm, 2 particles per axis per cell, CFL 0.5, table at z = 0 with μ = 0.3.
#[derive(Debug, Clone, PartialEq)]
pub struct MpmSettings {
    /// Grid spacing Δx (m). Default 7.5 mm.
    pub dx: f64,
    /// Particles per axis per cell when a block is sampled. Default 2 (8 per cell).
    pub particles_per_cell_axis: usize,
    /// CFL number C in Δt ≤ C·Δx/(c + |v|max). Default 0.5 (stable for quadratic B-splines;
    /// PlasticineLab's defaults run at 0.48).
    pub cfl: f64,
    /// Most substeps per [`advance`](crate::MpmSolver::advance) call. Default 1000; a faster
    /// demand is clamped and reported (`TickReport::cfl_clamped`).
    pub max_substeps: usize,
    /// Gravity (m/s²). Default (0, 0, −9.81).
    pub gravity: [f64; 3],
    /// Table plane height (m), or `None` for no table. Default `Some(0.0)`.
    pub table_height: Option<f64>,
    /// Coulomb friction of the dough on the table. Default 0.3.
    pub table_friction: f64,
    /// Particles outside this box (m) are retired: they leave the simulation and are counted
    /// (`MpmSolver::lost_particles`). Default ±0.25 m in x, y and −0.05 … 0.4 m in z.
    pub domain_min: [f64; 3],
    /// Upper corner of the domain (m).
    pub domain_max: [f64; 3],
    /// Worker threads (1 ..= [`MAX_THREADS`]). Results are deterministic for a fixed count.
    /// Default 1.
    pub threads: usize,
}

impl Default for MpmSettings {
    fn default() -> Self {
        Self {
            dx: 0.0075,
            particles_per_cell_axis: 2,
            cfl: 0.5,
            max_substeps: 1000,
            gravity: [0.0, 0.0, -9.81],
            table_height: Some(0.0),
            table_friction: 0.3,
            domain_min: [-0.25, -0.25, -0.05],
            domain_max: [0.25, 0.25, 0.4],
            threads: 1,
        }
    }
}

/// Settings or a material that the solver cannot run with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SettingsError {
    /// A value out of range; names the field.
    #[error("{field}: {message}")]
    OutOfRange {
        /// The field.
        field: &'static str,
        /// What was expected and what was given.
        message: String,
    },
}

fn range(field: &'static str, ok: bool, message: String) -> Result<(), SettingsError> {
    if ok {
        Ok(())
    } else {
        Err(SettingsError::OutOfRange { field, message })
    }
}

impl MpmSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), SettingsError> {
        range(
            "dx",
            self.dx.is_finite() && self.dx > 1e-4 && self.dx < 1.0,
            format!("expected a grid spacing in (0.1 mm, 1 m), got {}", self.dx),
        )?;
        range(
            "particles_per_cell_axis",
            (1..=4).contains(&self.particles_per_cell_axis),
            format!("expected 1..=4, got {}", self.particles_per_cell_axis),
        )?;
        range(
            "cfl",
            self.cfl.is_finite() && self.cfl > 0.0 && self.cfl <= 1.0,
            format!("expected a CFL number in (0, 1], got {}", self.cfl),
        )?;
        range(
            "max_substeps",
            self.max_substeps >= 1,
            "expected at least 1".into(),
        )?;
        range(
            "gravity",
            self.gravity.iter().all(|g| g.is_finite()),
            format!("expected finite numbers, got {:?}", self.gravity),
        )?;
        range(
            "table_height",
            self.table_height.is_none_or(f64::is_finite),
            "expected a finite height".into(),
        )?;
        range(
            "table_friction",
            self.table_friction.is_finite() && self.table_friction >= 0.0,
            format!("expected μ ≥ 0, got {}", self.table_friction),
        )?;
        let ok = (0..3).all(|i| {
            self.domain_min[i].is_finite()
                && self.domain_max[i].is_finite()
                && self.domain_max[i] - self.domain_min[i] > 4.0 * self.dx
        });
        range(
            "domain_min/domain_max",
            ok,
            format!(
                "expected a finite box wider than 4 Δx on every axis, got {:?} … {:?}",
                self.domain_min, self.domain_max
            ),
        )?;
        let cells: f64 = (0..3)
            .map(|i| (self.domain_max[i] - self.domain_min[i]) / self.dx)
            .product();
        range(
            "domain_min/domain_max",
            cells <= 64e6,
            format!("the domain spans {cells:.3e} cells at this Δx; at most 6.4e7"),
        )?;
        range(
            "threads",
            (1..=MAX_THREADS).contains(&self.threads),
            format!("expected 1..={MAX_THREADS}, got {}", self.threads),
        )
    }
}

/// Checks a material for the solver.
pub fn validate_material(m: &MpmMaterial) -> Result<(), SettingsError> {
    range(
        "youngs_modulus",
        m.youngs_modulus.is_finite() && m.youngs_modulus > 0.0,
        format!("expected E > 0, got {}", m.youngs_modulus),
    )?;
    range(
        "poisson_ratio",
        m.poisson_ratio.is_finite() && m.poisson_ratio > -1.0 && m.poisson_ratio < 0.5,
        format!("expected ν in (−1, 0.5), got {}", m.poisson_ratio),
    )?;
    range(
        "yield_stress",
        !m.yield_stress.is_nan() && m.yield_stress >= 0.0,
        format!("expected σ_y ≥ 0 (∞: elastic), got {}", m.yield_stress),
    )?;
    range(
        "hardening_modulus",
        m.hardening_modulus.is_finite() && m.hardening_modulus >= 0.0,
        format!("expected h ≥ 0, got {}", m.hardening_modulus),
    )?;
    range(
        "density",
        m.density.is_finite() && m.density > 0.0,
        format!("expected ρ > 0, got {}", m.density),
    )
}
