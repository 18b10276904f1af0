//! The robot description (TOML): segments, the sensors at each knot, the measurement frame and
//! the sensor noise. See `docs/robot-file.md` and `examples/robot.toml`.

use anyhow::{bail, Context};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// The order of a device's quaternion components.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum QuaternionOrder {
    /// Scalar first: `w, x, y, z`.
    #[default]
    Wxyz,
    /// Scalar last: `x, y, z, w`.
    Xyzw,
}

impl QuaternionOrder {
    /// The component letters in this order.
    pub fn components(self) -> [&'static str; 4] {
        match self {
            QuaternionOrder::Wxyz => ["w", "x", "y", "z"],
            QuaternionOrder::Xyzw => ["x", "y", "z", "w"],
        }
    }
}

/// An IMU mounted at a knot.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Imu {
    /// The sensor-frame axis along the backbone (normalized on load).
    pub axis: [f64; 3],
    /// Order of the quaternion columns in the frame files.
    #[serde(default)]
    pub quaternion_order: QuaternionOrder,
}

/// The sensors at one knot.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Knot {
    /// Whether a camera marker sits on this knot.
    #[serde(default)]
    pub marker: bool,
    /// The IMU on this knot, if any.
    #[serde(default)]
    pub imu: Option<Imu>,
}

/// Sensor noise, one standard deviation.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Noise {
    /// Marker position noise per coordinate, mm.
    pub position_sigma_mm: Option<f64>,
    /// IMU tangent noise, degrees.
    pub tangent_sigma_deg: Option<f64>,
    /// Segment length noise, mm: extensible segments, each length estimated around its
    /// nominal value (absent: inextensible).
    pub length_sigma_mm: Option<f64>,
    /// Take sensors that fail the outlier test out of the estimate.
    pub reject_outliers: Option<bool>,
}

/// A robot description.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Robot {
    /// Name.
    pub name: String,
    /// Length unit; only `"mm"` is supported.
    #[serde(default = "default_unit")]
    pub length_unit: String,
    /// Segment lengths, base first.
    pub segment_lengths: Vec<f64>,
    /// Where the base sits when its marker is not seen, in the measurement frame, mm.
    #[serde(default)]
    pub base_position: [f64; 3],
    /// The rotation from the IMUs' earth frame to the measurement (camera) frame, as a unit
    /// quaternion `[w, x, y, z]` (identity by default): `t_camera = R_CE R(q) axis`.
    #[serde(default = "identity")]
    pub camera_from_earth_wxyz: [f64; 4],
    /// One entry per knot, base first.
    pub knots: Vec<Knot>,
    /// Sensor noise for the noise-aware estimate.
    #[serde(default)]
    pub noise: Option<Noise>,
}

fn default_unit() -> String {
    "mm".into()
}

fn identity() -> [f64; 4] {
    [1.0, 0.0, 0.0, 0.0]
}

/// Accepted deviation of a quaternion's norm from one before it is rejected.
pub const UNIT_TOLERANCE: f64 = 1e-3;

/// `q` (components in `w, x, y, z`) as a rotation, rejecting non-unit input with `what` named.
pub fn unit_quaternion(wxyz: [f64; 4], what: &str) -> anyhow::Result<UnitQuaternion<f64>> {
    let q = Quaternion::new(wxyz[0], wxyz[1], wxyz[2], wxyz[3]);
    let norm = q.norm();
    if !norm.is_finite() {
        bail!("{what}: quaternion {wxyz:?} is not finite");
    }
    if (norm - 1.0).abs() > UNIT_TOLERANCE {
        bail!("{what}: quaternion {wxyz:?} has norm {norm:.6}, not 1 (within {UNIT_TOLERANCE})");
    }
    Ok(UnitQuaternion::from_quaternion(q))
}

impl Robot {
    /// Parses and validates a robot file; errors name the file and the line or key.
    pub fn load(path: &std::path::Path) -> anyhow::Result<Self> {
        let text = crate::pose::read_file(path)?;
        Self::parse(&text).with_context(|| format!("{}", path.display()))
    }

    /// Parses and validates a robot description.
    pub fn parse(text: &str) -> anyhow::Result<Self> {
        let robot: Robot = toml::from_str(text)
            .map_err(|e| anyhow::anyhow!("invalid robot file: {}", e.to_string().trim_end()))?;
        robot.validate()?;
        Ok(robot)
    }

    fn validate(&self) -> anyhow::Result<()> {
        if self.length_unit != "mm" {
            bail!(
                "length_unit = {:?}: only \"mm\" is supported",
                self.length_unit
            );
        }
        phshape::Measurements::new(self.segment_lengths.clone()).context("segment_lengths")?;
        if self.knots.len() != self.segment_lengths.len() + 1 {
            bail!(
                "knots: {} entries for {} segments (expected {}, one per knot, base first)",
                self.knots.len(),
                self.segment_lengths.len(),
                self.segment_lengths.len() + 1
            );
        }
        for (k, knot) in self.knots.iter().enumerate() {
            if let Some(imu) = &knot.imu {
                let axis = Vector3::from(imu.axis);
                if !(axis.iter().all(|v| v.is_finite()) && axis.norm() > 1e-9) {
                    bail!(
                        "knots[{k}] (knot {}): imu.axis {:?} has no direction",
                        k + 1,
                        imu.axis
                    );
                }
            }
        }
        unit_quaternion(self.camera_from_earth_wxyz, "camera_from_earth_wxyz")?;
        if let Some(noise) = &self.noise {
            for (key, value) in [
                ("noise.position_sigma_mm", noise.position_sigma_mm),
                ("noise.tangent_sigma_deg", noise.tangent_sigma_deg),
                ("noise.length_sigma_mm", noise.length_sigma_mm),
            ] {
                if let Some(v) = value {
                    if !(v.is_finite() && v > 0.0) {
                        bail!("{key} = {v}: not a positive number");
                    }
                }
            }
        }
        Ok(())
    }

    /// The rotation from earth to the measurement frame.
    pub fn camera_from_earth(&self) -> UnitQuaternion<f64> {
        unit_quaternion(self.camera_from_earth_wxyz, "camera_from_earth_wxyz").expect("validated")
    }

    /// The measured tangent, in the measurement frame, of the IMU of `knot` reporting the
    /// sensor-to-earth orientation `earth_from_sensor` (method note, section 4).
    pub fn tangent(
        &self,
        knot: usize,
        earth_from_sensor: &UnitQuaternion<f64>,
    ) -> Option<Vector3<f64>> {
        let imu = self.knots.get(knot)?.imu.as_ref()?;
        Some(self.camera_from_earth() * (earth_from_sensor * Vector3::from(imu.axis).normalize()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROBOT: &str = r#"
name = "test"
segment_lengths = [100.0, 100.0]
camera_from_earth_wxyz = [0.7071067811865476, 0.0, 0.0, 0.7071067811865476]
[[knots]]
marker = true
imu = { axis = [0.0, 0.0, 2.0] }
[[knots]]
marker = false
[[knots]]
marker = true
imu = { axis = [1.0, 0.0, 0.0], quaternion_order = "xyzw" }
"#;

    #[test]
    fn parses_and_maps_imu_orientations_to_tangents() {
        let robot = Robot::parse(ROBOT).unwrap();
        assert_eq!(
            robot.knots[2].imu.as_ref().unwrap().quaternion_order,
            QuaternionOrder::Xyzw
        );
        // The IMU at the base is unrotated: its axis +z stays +z; the camera frame is earth
        // turned by 90 degrees about z, which leaves z alone.
        let t = robot.tangent(0, &UnitQuaternion::identity()).unwrap();
        assert!((t - Vector3::z()).norm() < 1e-12);
        // Knot 3's +x axis, turned by the camera frame: +y.
        let t = robot.tangent(2, &UnitQuaternion::identity()).unwrap();
        assert!((t - Vector3::y()).norm() < 1e-12);
        assert!(robot.tangent(1, &UnitQuaternion::identity()).is_none());
    }

    #[test]
    fn rejects_bad_robot_files_naming_the_place() {
        let wrong_count = ROBOT.replace("[[knots]]\nmarker = false\n", "");
        assert!(Robot::parse(&wrong_count)
            .unwrap_err()
            .to_string()
            .contains("knots: 2 entries for 2 segments"));
        let negative = ROBOT.replace("[100.0, 100.0]", "[100.0, -1.0]");
        assert!(format!("{:#}", Robot::parse(&negative).unwrap_err()).contains("segment 2"));
        let typo = ROBOT.replace("marker = false", "markr = false");
        let err = Robot::parse(&typo).unwrap_err().to_string();
        assert!(err.contains("line") && err.contains("markr"), "{err}");
        let not_unit = ROBOT.replace(
            "0.7071067811865476, 0.0, 0.0, 0.7071067811865476",
            "0.5, 0.0, 0.0, 0.5",
        );
        assert!(Robot::parse(&not_unit)
            .unwrap_err()
            .to_string()
            .contains("norm 0.707107"));
        let zero_axis = ROBOT.replace("[0.0, 0.0, 2.0]", "[0.0, 0.0, 0.0]");
        assert!(Robot::parse(&zero_axis)
            .unwrap_err()
            .to_string()
            .contains("knots[0] (knot 1): imu.axis"));
    }
}
