//! Synthetic sensor noise for studies and tests, exactly as documented:
//!
//! * marker positions: each coordinate plus a value uniform in `[-a, a]` mm, or Gaussian with
//!   standard deviation `a`; the base marker (the anchor) only when asked, since the paper's
//!   base is fixed to the robot's mount;
//! * IMU tangents: rotated about a random axis perpendicular to the tangent (uniform on the
//!   circle of such axes) by an angle uniform in `[0, max]` degrees, or by `|g|` for a Gaussian
//!   `g` of standard deviation `max` degrees.

use crate::{Measurements, NoiseModel};
use nalgebra::{Rotation3, Unit, Vector3};
use rand::Rng;

/// The distribution of the noise.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum NoiseKind {
    /// Uniform in `[-a, a]` per coordinate; tangent angles uniform in `[0, max]`.
    #[default]
    Uniform,
    /// Gaussian with standard deviation `a` per coordinate; tangent angles `|N(0, max)|`.
    Gaussian,
}

/// Noise amplitudes and where they apply.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorNoise {
    /// Position amplitude per coordinate, mm (half-width or standard deviation).
    pub position_mm: f64,
    /// Tangent angle amplitude, degrees (largest angle or standard deviation).
    pub tangent_deg: f64,
    /// The distribution.
    pub kind: NoiseKind,
    /// Whether the base marker, when seen, is perturbed too (which moves the anchor).
    pub perturb_base: bool,
}

impl SensorNoise {
    /// Uniform noise of the paper's robustness study, base exact.
    pub fn uniform(position_mm: f64, tangent_deg: f64) -> Self {
        Self {
            position_mm,
            tangent_deg,
            kind: NoiseKind::Uniform,
            perturb_base: false,
        }
    }

    /// Gaussian noise: standard deviation `position_mm` per coordinate, tangent angles
    /// `|N(0, tangent_deg)|`; base exact.
    pub fn gaussian(position_mm: f64, tangent_deg: f64) -> Self {
        Self {
            kind: NoiseKind::Gaussian,
            ..Self::uniform(position_mm, tangent_deg)
        }
    }
}

impl SensorNoise {
    /// The noise model whose sigmas match this noise, one standard deviation per position
    /// coordinate and per tangent axis: uniform `a / sqrt 3` and `max / sqrt 6` (an angle
    /// uniform in `[0, max]` has mean square `max^2 / 3`, shared by the two axes
    /// perpendicular to the tangent), Gaussian `a` and `max / sqrt 2`. The other settings are
    /// the defaults'.
    pub fn matched_model(&self) -> NoiseModel {
        let (position, tangent) = match self.kind {
            NoiseKind::Uniform => (
                self.position_mm / 3f64.sqrt(),
                self.tangent_deg / 6f64.sqrt(),
            ),
            NoiseKind::Gaussian => (self.position_mm, self.tangent_deg / 2f64.sqrt()),
        };
        NoiseModel {
            sigma_position_mm: position,
            sigma_tangent_deg: tangent,
            ..NoiseModel::default()
        }
    }
}

/// A standard normal sample (Box-Muller).
fn standard_normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    let u: f64 = rng.gen_range(f64::EPSILON..1.0);
    let v: f64 = rng.gen_range(0.0..1.0);
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// A copy of `m` with noise added to every measured position and tangent.
pub fn perturbed(m: &Measurements, noise: &SensorNoise, rng: &mut impl Rng) -> Measurements {
    let mut out = Measurements::new(m.segment_lengths_mm().to_vec())
        .and_then(|o| o.with_base_position(m.base_position_mm()))
        .expect("valid measurements stay valid");
    let sample = |rng: &mut dyn rand::RngCore, amplitude: f64| match noise.kind {
        NoiseKind::Uniform => rng.gen_range(-amplitude..=amplitude),
        NoiseKind::Gaussian => amplitude * standard_normal(rng),
    };
    for k in 0..m.num_knots() {
        if let Some(p) = m.position_mm(k) {
            let offset = if k == 0 && !noise.perturb_base {
                Vector3::zeros()
            } else {
                Vector3::from_fn(|_, _| sample(rng, noise.position_mm))
            };
            out = out.with_position(k, p + offset).expect("finite");
        }
        if let Some(t) = m.tangent(k) {
            // A uniformly random axis perpendicular to t.
            let helper = if t.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            let e1 = t.cross(&helper).normalize();
            let e2 = t.cross(&e1);
            let phi = rng.gen_range(0.0..std::f64::consts::TAU);
            let axis = e1 * phi.cos() + e2 * phi.sin();
            let angle_deg = match noise.kind {
                NoiseKind::Uniform => rng.gen_range(0.0..=noise.tangent_deg),
                NoiseKind::Gaussian => (noise.tangent_deg * standard_normal(rng)).abs(),
            };
            let rotated =
                Rotation3::from_axis_angle(&Unit::new_normalize(axis), angle_deg.to_radians()) * t;
            out = out.with_tangent(k, rotated).expect("unit");
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn measurements() -> Measurements {
        Measurements::new(vec![10.0, 10.0])
            .unwrap()
            .with_position(0, Vector3::zeros())
            .unwrap()
            .with_position(2, Vector3::new(20.0, 0.0, 0.0))
            .unwrap()
            .with_tangent(1, Vector3::x())
            .unwrap()
    }

    #[test]
    fn uniform_noise_stays_within_its_bounds() {
        let m = measurements();
        let noise = SensorNoise::uniform(3.0, 5.0);
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        for _ in 0..200 {
            let p = perturbed(&m, &noise, &mut rng);
            assert_eq!(
                p.position_mm(0),
                Some(Vector3::zeros()),
                "the base stays exact"
            );
            let d = p.position_mm(2).unwrap() - Vector3::new(20.0, 0.0, 0.0);
            assert!(d.amax() <= 3.0);
            let angle = p.tangent(1).unwrap().angle(&Vector3::x()).to_degrees();
            assert!(angle <= 5.0 + 1e-9);
        }
    }

    #[test]
    fn gaussian_noise_has_its_standard_deviation() {
        let m = measurements();
        let noise = SensorNoise {
            kind: NoiseKind::Gaussian,
            perturb_base: true,
            ..SensorNoise::uniform(2.0, 3.0)
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(2);
        let samples: Vec<Measurements> =
            (0..4000).map(|_| perturbed(&m, &noise, &mut rng)).collect();
        let variance = samples
            .iter()
            .map(|p| p.position_mm(2).unwrap().y.powi(2))
            .sum::<f64>()
            / 4000.0;
        assert!((variance.sqrt() - 2.0).abs() < 0.1, "{}", variance.sqrt());
        let base_moved = samples
            .iter()
            .filter(|p| p.base_position_mm() != Vector3::zeros())
            .count();
        assert_eq!(base_moved, 4000);
        // Mean |N(0, 3)| = 3 sqrt(2 / pi).
        let mean_angle = samples
            .iter()
            .map(|p| p.tangent(1).unwrap().angle(&Vector3::x()).to_degrees())
            .sum::<f64>()
            / 4000.0;
        assert!(
            (mean_angle - 3.0 * (2.0 / std::f64::consts::PI).sqrt()).abs() < 0.1,
            "{mean_angle}"
        );
    }
}
