//! The Hopf map from a pair of complex numbers to a vector of R^3, and its inverse on
//! unit directions.
//!
//! For `(alpha, beta) in C^2` the Hopf map is
//!
//! ```text
//! h(alpha, beta) = ( |alpha|^2 - |beta|^2,  2 Re(alpha conj beta),  2 Im(alpha conj beta) ),
//! |h(alpha, beta)| = |alpha|^2 + |beta|^2.
//! ```
//!
//! It is what makes the hodograph of a spatial PH curve Pythagorean (method note, section 1).
//! `h(lambda alpha, lambda beta) = |lambda|^2 h(alpha, beta)` for every complex `lambda`, so
//! the preimage of a direction is a complex line through the origin.

use nalgebra::{Complex, Vector3};

/// `h(alpha, beta)`: the Hopf map.
pub fn hopf_map(alpha: Complex<f64>, beta: Complex<f64>) -> Vector3<f64> {
    let cross = alpha * beta.conj();
    Vector3::new(
        alpha.norm_sqr() - beta.norm_sqr(),
        2.0 * cross.re,
        2.0 * cross.im,
    )
}

/// A Hopf preimage `(A, B)` of the unit vector along `direction`, with `|A|^2 + |B|^2 = 1`
/// and `h(A, B) = direction / |direction|`.
///
/// The branch is chosen to avoid cancellation: `A` is real and positive when `t_x >= 0`,
/// otherwise `B` is. When `direction` lies in the x-y plane both `A` and `B` are real,
/// which is what the planar mode needs.
///
/// Returns `None` for a zero or non-finite direction.
pub fn hopf_preimage(direction: &Vector3<f64>) -> Option<(Complex<f64>, Complex<f64>)> {
    let norm = direction.norm();
    if !(norm.is_finite() && norm > 0.0) {
        return None;
    }
    let t = direction / norm;
    // y + i z of the direction.
    let transverse = Complex::new(t.y, t.z);
    if t.x >= 0.0 {
        // 2 A conj(B) = ty + i tz with A real:  B = conj(ty + i tz) / (2A).
        let a = ((1.0 + t.x) / 2.0).sqrt();
        Some((Complex::new(a, 0.0), transverse.conj() / (2.0 * a)))
    } else {
        // B real: A = (ty + i tz) / (2B).
        let b = ((1.0 - t.x) / 2.0).sqrt();
        Some((transverse / (2.0 * b), Complex::new(b, 0.0)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn preimage_maps_back_to_the_direction() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        for _ in 0..1000 {
            let d = Vector3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            let (a, b) = hopf_preimage(&d).unwrap();
            let back = hopf_map(a, b);
            assert!((back - d.normalize()).norm() < 1e-14, "{d:?} -> {back:?}");
            assert!((a.norm_sqr() + b.norm_sqr() - 1.0).abs() < 1e-14);
        }
    }

    #[test]
    fn preimage_of_planar_directions_is_real() {
        for angle_deg in [
            -180.0f64, -179.0, -90.0, -1.0, 0.0, 45.0, 90.0, 135.0, 180.0,
        ] {
            let t = Vector3::new(
                angle_deg.to_radians().cos(),
                angle_deg.to_radians().sin(),
                0.0,
            );
            let (a, b) = hopf_preimage(&t).unwrap();
            assert_eq!(a.im, 0.0);
            assert_eq!(b.im, 0.0);
            assert!((hopf_map(a, b) - t).norm() < 1e-14);
        }
    }

    #[test]
    fn zero_and_nan_directions_have_no_preimage() {
        assert!(hopf_preimage(&Vector3::zeros()).is_none());
        assert!(hopf_preimage(&Vector3::new(f64::NAN, 0.0, 0.0)).is_none());
        assert!(hopf_preimage(&Vector3::new(f64::INFINITY, 0.0, 0.0)).is_none());
    }
}
