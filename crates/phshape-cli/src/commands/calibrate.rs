//! `phshape calibrate`: the camera-from-earth rotation and the IMU mounting axes from a
//! calibration capture (IMU quaternions with markers, or with straight poses of known
//! direction), written into a robot file.

use crate::frames::FrameReader;
use crate::robot::Robot;
use nalgebra::Vector3;
use phshape::sensors::calibration::{calibrate as fit, Calibration, Observation};
use phshape::{reconstruct, ReconstructOptions, Status};
use std::fmt::Write as _;

/// The result and a report for the user.
pub struct CalibrationRun {
    /// The robot with the calibrated rotation and axes.
    pub robot: Robot,
    /// The fit.
    pub calibration: Calibration,
    /// A markdown report: per-IMU residual angle and the frames used.
    pub report: String,
}

/// Calibrates `robot` from the frames of `capture`. With `straight`, every frame is a straight
/// pose along that direction (measurement frame); otherwise the true tangents come from a
/// marker-only reconstruction of each frame in which every declared marker is seen.
pub fn calibrate(
    robot: &Robot,
    capture: Box<dyn std::io::Read + '_>,
    straight: Option<Vector3<f64>>,
) -> anyhow::Result<CalibrationRun> {
    let imus: Vec<usize> = (0..robot.knots.len())
        .filter(|&k| robot.knots[k].imu.is_some())
        .collect();
    anyhow::ensure!(!imus.is_empty(), "the robot file declares no IMU");
    let markers = robot.knots.iter().filter(|k| k.marker).count();
    let mut observations: Vec<Vec<Observation>> = vec![Vec::new(); imus.len()];
    let (mut used, mut skipped) = (0, 0);
    let options = ReconstructOptions::default();
    for frame in FrameReader::new(robot, capture).map_err(crate::InputError)? {
        let frame = frame.map_err(|(_, e)| crate::InputError(e))?;
        let tangents: Vec<Vector3<f64>> = match straight {
            Some(direction) => vec![direction.normalize(); robot.knots.len()],
            None => {
                if frame.measurements.seen_knots().count() < markers.max(2) {
                    skipped += 1;
                    continue;
                }
                // Markers only: the IMUs are what is being calibrated.
                let mut vision = frame.measurements.clone();
                for k in 0..vision.num_knots() {
                    vision = vision.without_tangent(k)?;
                }
                let shape = reconstruct(&vision, &options)?;
                if shape.report.status != Status::Converged {
                    skipped += 1;
                    continue;
                }
                (0..robot.knots.len())
                    .map(|k| shape.spline.knot_tangent(k))
                    .collect()
            }
        };
        used += 1;
        for (slot, &k) in imus.iter().enumerate() {
            if let Some(q) = frame.orientations[k] {
                observations[slot].push((q, tangents[k]));
            }
        }
    }
    anyhow::ensure!(
        used > 0,
        "no usable frame: {skipped} frames lacked a marker or did not reconstruct"
    );
    let start_axes: Vec<Vector3<f64>> = imus
        .iter()
        .map(|&k| Vector3::from(robot.knots[k].imu.as_ref().expect("imu").axis))
        .collect();
    let calibration = fit(&observations, robot.camera_from_earth(), &start_axes);
    let mut calibrated = robot.clone();
    let q = calibration.camera_from_earth.into_inner();
    calibrated.camera_from_earth_wxyz = [q.w, q.i, q.j, q.k];
    for (slot, &k) in imus.iter().enumerate() {
        let axis = calibration.axes[slot];
        calibrated.knots[k].imu.as_mut().expect("imu").axis = [axis.x, axis.y, axis.z];
    }
    let mut report = format!(
        "Calibrated from {used} frames ({skipped} skipped), {} alternation steps; camera_from_earth rotates by {:.3} deg.\n\n| knot | observations | mounting axis | RMS residual deg |\n|---|---|---|---|\n",
        calibration.iterations,
        calibration.camera_from_earth.angle().to_degrees()
    );
    for (slot, &k) in imus.iter().enumerate() {
        let a = calibration.axes[slot];
        let _ = writeln!(
            report,
            "| {} | {} | [{:.5}, {:.5}, {:.5}] | {:.3} |",
            k + 1,
            observations[slot].len(),
            a.x,
            a.y,
            a.z,
            calibration.residual_deg[slot]
        );
    }
    Ok(CalibrationRun {
        robot: calibrated,
        calibration,
        report,
    })
}
