//! Synthetic sensor noise for studies and tests, exactly as documented:
//!
//! * marker positions: each coordinate plus a value uniform in `[-a, a]` mm (the base marker,
//!   which is the anchor, is left exact);
//! * IMU tangents: rotated by an angle uniform in `[0, max]` degrees about a random axis
//!   perpendicular to the tangent.

use nalgebra::{Rotation3, Unit, Vector3};
use phshape::Measurements;
use rand::Rng;

/// Noise amplitudes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UniformNoise {
    /// Half-width of the uniform position noise per coordinate, mm.
    pub position_mm: f64,
    /// Largest tangent rotation, degrees.
    pub tangent_deg: f64,
}

/// A copy of `m` with noise added to every measured position (but the base) and tangent.
pub fn perturbed(m: &Measurements, noise: &UniformNoise, rng: &mut impl Rng) -> Measurements {
    let mut out = Measurements::new(m.segment_lengths_mm().to_vec())
        .and_then(|o| o.with_base_position(m.base_position_mm()))
        .expect("valid measurements stay valid");
    for k in 0..m.num_knots() {
        if let Some(p) = m.position_mm(k) {
            let offset = if k == 0 {
                Vector3::zeros()
            } else {
                Vector3::from_fn(|_, _| rng.gen_range(-noise.position_mm..=noise.position_mm))
            };
            out = out.with_position(k, p + offset).expect("finite");
        }
        if let Some(t) = m.tangent(k) {
            let axis = loop {
                let random = Vector3::from_fn(|_, _| rng.gen_range(-1.0..1.0));
                if let Some(axis) = t.cross(&random).try_normalize(1e-6) {
                    break axis;
                }
            };
            let angle = rng.gen_range(0.0..=noise.tangent_deg).to_radians();
            let rotated = Rotation3::from_axis_angle(&Unit::new_unchecked(axis), angle) * t;
            out = out.with_tangent(k, rotated).expect("unit");
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn noise_stays_within_its_bounds() {
        let mut m = Measurements::new(vec![10.0, 10.0]).unwrap();
        m = m.with_position(0, Vector3::zeros()).unwrap();
        m = m.with_position(2, Vector3::new(20.0, 0.0, 0.0)).unwrap();
        m = m.with_tangent(1, Vector3::x()).unwrap();
        let noise = UniformNoise {
            position_mm: 3.0,
            tangent_deg: 5.0,
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        for _ in 0..200 {
            let p = perturbed(&m, &noise, &mut rng);
            assert_eq!(p.position_mm(0), Some(Vector3::zeros()));
            let d = p.position_mm(2).unwrap() - Vector3::new(20.0, 0.0, 0.0);
            assert!(d.amax() <= 3.0);
            let angle = p.tangent(1).unwrap().angle(&Vector3::x()).to_degrees();
            assert!(angle <= 5.0 + 1e-9);
        }
    }
}
