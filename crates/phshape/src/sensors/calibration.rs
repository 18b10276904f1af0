//! IMU calibration: the camera-from-earth rotation and each IMU's mounting axis from a
//! capture in which the IMU orientations and the true tangents are known (method note,
//! section 4).
//!
//! The model is `t_kf = R_CE R_kf m_k` for IMU `k` in frame `f`, with `R_kf` the IMU's
//! sensor-to-earth orientation, `m_k` its mounting axis and `t_kf` the tangent in the
//! measurement frame (from a straight pose of known direction, or from a marker-only
//! reconstruction). Least squares by alternation, each step exact:
//!
//! * given `R_CE`, `m_k = normalize(sum_f R_kf^T R_CE^T t_kf)` (the unit vector closest to
//!   the back-rotated tangents);
//! * given the axes, `R_CE` solves Wahba's problem `min sum |t - R v|^2` with `v = R_kf m_k`:
//!   from the SVD `B = sum t v^T = U S V^T`, `R = U diag(1, 1, det(U V^T)) V^T`.
//!
//! The rotation is observable only when the IMUs take several orientations (a single pose
//! leaves the twist about the tangent free); the result says how well the model fits.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// One observation: an IMU orientation (sensor to earth) and the true tangent (measurement
/// frame) at that moment.
pub type Observation = (UnitQuaternion<f64>, Vector3<f64>);

/// The result of a calibration.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    /// The rotation from earth to the measurement frame.
    pub camera_from_earth: UnitQuaternion<f64>,
    /// Each IMU's mounting axis, unit, in its sensor frame.
    pub axes: Vec<Vector3<f64>>,
    /// Each IMU's RMS angle between the modelled and the true tangents, degrees.
    pub residual_deg: Vec<f64>,
    /// Alternation steps taken.
    pub iterations: usize,
}

fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b)).to_degrees()
}

/// Calibrates from `observations[k]`, the observations of IMU `k`, starting from
/// `camera_from_earth` and `axes` (for example the robot file's). IMUs without observations
/// keep their axis. Stops when no angle changes by more than `1e-10` rad, or after 500 steps.
///
/// # Panics
/// If `observations` and `axes` differ in length.
pub fn calibrate(
    observations: &[Vec<Observation>],
    camera_from_earth: UnitQuaternion<f64>,
    axes: &[Vector3<f64>],
) -> Calibration {
    assert_eq!(observations.len(), axes.len(), "one axis per IMU");
    let mut rotation = camera_from_earth;
    let mut axes: Vec<Vector3<f64>> = axes.iter().map(|a| a.normalize()).collect();
    let mut iterations = 0;
    for step in 1..=500 {
        iterations = step;
        let mut change = 0.0f64;
        for (axis, obs) in axes.iter_mut().zip(observations) {
            let sum: Vector3<f64> = obs
                .iter()
                .map(|(q, t)| q.inverse() * (rotation.inverse() * t))
                .sum();
            if let Some(new) = sum.try_normalize(1e-12) {
                change = change.max(axis.angle(&new));
                *axis = new;
            }
        }
        let mut b = Matrix3::zeros();
        for (axis, obs) in axes.iter().zip(observations) {
            for (q, t) in obs {
                b += t * (q * axis).transpose();
            }
        }
        let svd = b.svd(true, true);
        if let (Some(u), Some(v_t)) = (svd.u, svd.v_t) {
            let d = (u * v_t).determinant().signum();
            let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t;
            let new = UnitQuaternion::from_matrix(&r);
            change = change.max(rotation.angle_to(&new));
            rotation = new;
        }
        if change < 1e-10 {
            break;
        }
    }
    let residual_deg = axes
        .iter()
        .zip(observations)
        .map(|(axis, obs)| {
            if obs.is_empty() {
                return 0.0;
            }
            let sum: f64 = obs
                .iter()
                .map(|(q, t)| angle_deg(&(rotation * (q * axis)), t).powi(2))
                .sum();
            (sum / obs.len() as f64).sqrt()
        })
        .collect();
    Calibration {
        camera_from_earth: rotation,
        axes,
        residual_deg,
        iterations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn recovers_a_planted_rotation_and_mounting_axes() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let planted = UnitQuaternion::from_scaled_axis(Vector3::new(0.2, -0.3, 0.25));
        let true_axes = [
            Vector3::new(0.05, -0.02, 1.0).normalize(),
            Vector3::new(-0.04, 0.08, 1.0).normalize(),
            Vector3::z(),
        ];
        // Random poses: a tangent and a random twist about it, and the IMU orientation that
        // maps the mounting axis onto it through the planted camera frame.
        let observations: Vec<Vec<Observation>> = true_axes
            .iter()
            .map(|axis| {
                (0..12)
                    .map(|_| {
                        let t =
                            Vector3::new(1.0, rng.gen_range(-0.8..0.8), rng.gen_range(-0.8..0.8))
                                .normalize();
                        let twist = UnitQuaternion::from_scaled_axis(t * rng.gen_range(-3.0..3.0));
                        let align =
                            UnitQuaternion::rotation_between(axis, &(planted.inverse() * t))
                                .unwrap();
                        let q = (planted.inverse() * twist * planted) * align;
                        (q, t)
                    })
                    .collect()
            })
            .collect();
        for (axis, obs) in true_axes.iter().zip(&observations) {
            for (q, t) in obs {
                assert!(
                    (planted * (q * axis) - t).norm() < 1e-12,
                    "consistent synthetic data"
                );
            }
        }
        let start_axes = vec![Vector3::z(); 3];
        let result = calibrate(&observations, UnitQuaternion::identity(), &start_axes);
        assert!(
            result.camera_from_earth.angle_to(&planted).to_degrees() < 0.1,
            "{:?}",
            result.camera_from_earth
        );
        for (found, truth) in result.axes.iter().zip(&true_axes) {
            assert!(
                found.angle(truth).to_degrees() < 0.1,
                "{found:?} vs {truth:?}"
            );
        }
        assert!(
            result.residual_deg.iter().all(|r| *r < 1e-6),
            "{:?}",
            result.residual_deg
        );
    }
}
