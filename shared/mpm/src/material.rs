//! The dough's constitutive model: fixed-corotated elasticity (Stomakhin et al. 2012) with a
//! von Mises yield surface applied as a return map in Hencky (logarithmic) strain, and optional
//! linear isotropic hardening.

use nalgebra::{Matrix3, Vector3};

use crate::math::svd3_from;

/// Elastoplastic material in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpmMaterial {
    /// Young's modulus E (Pa).
    pub youngs_modulus: f64,
    /// Poisson's ratio ν, in (−1, 0.5).
    pub poisson_ratio: f64,
    /// Uniaxial yield stress σ_y (Pa); `f64::INFINITY` for a purely elastic body. The von Mises
    /// shear yield is τ_Y = √(2/3)·σ_y.
    pub yield_stress: f64,
    /// Linear hardening modulus h (Pa): τ_Y grows by h per unit of accumulated plastic strain.
    pub hardening_modulus: f64,
    /// Density ρ (kg/m³).
    pub density: f64,
}

impl MpmMaterial {
    /// Shear modulus μ = E / (2(1 + ν)).
    pub fn mu(&self) -> f64 {
        self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))
    }

    /// First Lamé parameter λ = Eν / ((1 + ν)(1 − 2ν)).
    pub fn lambda(&self) -> f64 {
        self.youngs_modulus * self.poisson_ratio
            / ((1.0 + self.poisson_ratio) * (1.0 - 2.0 * self.poisson_ratio))
    }

    /// P-wave speed c = √((λ + 2μ)/ρ), the CFL limit's wave speed.
    pub fn wave_speed(&self) -> f64 {
        ((self.lambda() + 2.0 * self.mu()) / self.density).sqrt()
    }

    /// Von Mises shear yield τ_Y = √(2/3)·σ_y.
    pub fn shear_yield(&self) -> f64 {
        (2.0f64 / 3.0).sqrt() * self.yield_stress
    }

    /// Lamé parameters and yield, precomputed for the particle loop.
    pub(crate) fn constants(&self) -> Constants {
        let mu = self.mu();
        Constants {
            mu,
            lambda: self.lambda(),
            yield_strain: self.shear_yield() / (2.0 * mu),
            hardening_strain: self.hardening_modulus / (2.0 * mu),
            plastic: self.yield_stress.is_finite(),
        }
    }
}

/// What the particle loop needs of the material.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Constants {
    mu: f64,
    lambda: f64,
    /// τ_Y / 2μ: the deviatoric Hencky strain at which the material yields.
    yield_strain: f64,
    /// h / 2μ.
    hardening_strain: f64,
    plastic: bool,
}

/// Singular values are kept in this range before the logarithm: a particle squeezed flat or
/// inverted (which the grid cannot undo) is clamped instead of producing NaN.
const SIGMA_MIN: f64 = 1e-3;
const SIGMA_MAX: f64 = 1e3;

/// The result of [`update_particle`].
pub(crate) struct Updated {
    /// The (projected) elastic deformation gradient.
    pub f: Matrix3<f64>,
    /// Kirchhoff stress τ = P Fᵀ.
    pub tau: Matrix3<f64>,
    /// Plastic strain increment Δγ (0 when elastic).
    pub plastic_increment: f64,
    /// V of the SVD, to start the next substep's from.
    pub v: Matrix3<f64>,
}

/// Projects the trial elastic gradient `f` onto the yield surface (given the particle's
/// accumulated plastic strain `alpha`) and returns it with its Kirchhoff stress; `v0` is the
/// particle's previous SVD rotation V (any rotation is correct, a recent one is fast).
#[inline]
pub(crate) fn update_particle(
    k: &Constants,
    f: &Matrix3<f64>,
    alpha: f64,
    v0: &Matrix3<f64>,
) -> Updated {
    let d = svd3_from(f, v0);
    let mut sigma = d.sigma;
    let mut changed = false;
    for s in sigma.iter_mut() {
        let c = s.clamp(SIGMA_MIN, SIGMA_MAX);
        if c != *s {
            *s = c;
            changed = true;
        }
    }
    let mut plastic_increment = 0.0;
    if k.plastic {
        let eps = sigma.map(f64::ln);
        let mean = (eps[0] + eps[1] + eps[2]) / 3.0;
        let dev = eps - Vector3::repeat(mean);
        let norm = dev.norm();
        let dgamma = norm - (k.yield_strain + k.hardening_strain * alpha);
        if dgamma > 0.0 && norm > 0.0 {
            let eps = eps - dev * (dgamma / norm);
            sigma = eps.map(f64::exp);
            changed = true;
            plastic_increment = dgamma;
        }
    }
    let f = if changed { d.recompose(&sigma) } else { *f };
    let j = sigma.product();
    let vol = k.lambda * j * (j - 1.0);
    let diag = sigma.map(|s| 2.0 * k.mu * (s - 1.0) * s + vol);
    let tau = d.u * Matrix3::from_diagonal(&diag) * d.u.transpose();
    Updated {
        f,
        tau,
        plastic_increment,
        v: d.v,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dough() -> MpmMaterial {
        MpmMaterial {
            youngs_modulus: 8000.0,
            poisson_ratio: 0.3,
            yield_stress: 800.0,
            hardening_modulus: 0.0,
            density: 1200.0,
        }
    }

    #[test]
    fn small_strain_stress_is_linear_elasticity() {
        let m = MpmMaterial {
            yield_stress: f64::INFINITY,
            ..dough()
        };
        let e = 1e-6;
        let f = Matrix3::from_diagonal(&Vector3::new(1.0 + e, 1.0, 1.0));
        let u = update_particle(&m.constants(), &f, 0.0, &Matrix3::identity());
        // Uniaxial strain: σ_xx = (λ + 2μ) e, σ_yy = λ e.
        let rel = |got: f64, want: f64| ((got - want) / want).abs();
        assert!(rel(u.tau.m11 / e, m.lambda() + 2.0 * m.mu()) < 1e-5);
        assert!(rel(u.tau.m22 / e, m.lambda()) < 1e-5);
        assert_eq!(u.plastic_increment, 0.0);
    }

    #[test]
    fn return_map_lands_on_the_yield_surface_and_keeps_volume() {
        let m = dough();
        let k = m.constants();
        let f = Matrix3::from_diagonal(&Vector3::new(1.2, 1.0 / 1.2, 1.0));
        let u = update_particle(&k, &f, 0.0, &Matrix3::identity());
        assert!(u.plastic_increment > 0.0);
        let s = crate::math::svd3(&u.f).sigma;
        let eps = s.map(f64::ln);
        let mean = eps.sum() / 3.0;
        let dev = (eps - Vector3::repeat(mean)).norm();
        assert!(
            (dev - k.yield_strain).abs() < 1e-12,
            "{dev} vs {}",
            k.yield_strain
        );
        assert!(
            (u.f.determinant() - 1.0).abs() < 1e-12,
            "plastic flow is isochoric"
        );
    }

    #[test]
    fn hardening_raises_the_yield_surface_with_plastic_strain() {
        let m = MpmMaterial {
            hardening_modulus: 2000.0,
            ..dough()
        };
        let k = m.constants();
        let f = Matrix3::from_diagonal(&Vector3::new(1.2, 1.0 / 1.2, 1.0));
        let fresh = update_particle(&k, &f, 0.0, &Matrix3::identity());
        let worked = update_particle(&k, &f, 0.1, &Matrix3::identity());
        // τ_Y/2μ grows by (h/2μ)·α: the worked particle yields less.
        let expected = fresh.plastic_increment - 2000.0 / (2.0 * m.mu()) * 0.1;
        assert!((worked.plastic_increment - expected).abs() < 1e-12);
    }

    #[test]
    fn inverted_or_collapsed_gradients_give_finite_stress() {
        let k = dough().constants();
        for f in [
            Matrix3::zeros(),
            Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -0.5)),
            Matrix3::repeat(1e9),
        ] {
            let u = update_particle(&k, &f, 0.0, &Matrix3::identity());
            assert!(u.f.iter().all(|x| x.is_finite()));
            assert!(u.tau.iter().all(|x| x.is_finite()));
        }
    }
}
