//! Sensor time series: one CSV row per frame, `time` then per knot `k{i}_x,k{i}_y,k{i}_z`
//! (marker) and/or `k{i}_qw,k{i}_qx,k{i}_qy,k{i}_qz` (IMU orientation, sensor to earth), knots
//! numbered from 1 at the base. An empty cell means not seen in that frame. See
//! `docs/robot-file.md`.

use crate::robot::{unit_quaternion, QuaternionOrder, Robot};
use anyhow::bail;
use nalgebra::Vector3;
use phshape::Measurements;
use std::io::Read;

/// What one CSV column holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Column {
    Time,
    /// Marker coordinate `axis` (0..3) of 0-based `knot`.
    Position {
        knot: usize,
        axis: usize,
    },
    /// Quaternion component `component` (0 = w, 1..4 = x, y, z) of 0-based `knot`.
    Quaternion {
        knot: usize,
        component: usize,
    },
}

fn parse_column(name: &str, robot: &Robot) -> anyhow::Result<Column> {
    if name == "time" {
        return Ok(Column::Time);
    }
    let invalid = || {
        anyhow::anyhow!("column '{name}': expected time, k<i>_x|y|z or k<i>_qw|qx|qy|qz with a knot number i from 1")
    };
    let rest = name.strip_prefix('k').ok_or_else(invalid)?;
    let (number, field) = rest.split_once('_').ok_or_else(invalid)?;
    let knot: usize = number.parse().map_err(|_| invalid())?;
    if knot == 0 || knot > robot.knots.len() {
        bail!(
            "column '{name}': knot {knot} does not exist (the robot has knots 1 to {})",
            robot.knots.len()
        );
    }
    let sensors = &robot.knots[knot - 1];
    let column = match field {
        "x" | "y" | "z" => Column::Position {
            knot: knot - 1,
            axis: ["x", "y", "z"]
                .iter()
                .position(|f| *f == field)
                .expect("matched"),
        },
        "qw" | "qx" | "qy" | "qz" => Column::Quaternion {
            knot: knot - 1,
            component: ["qw", "qx", "qy", "qz"]
                .iter()
                .position(|f| *f == field)
                .expect("matched"),
        },
        _ => return Err(invalid()),
    };
    match column {
        Column::Position { .. } if !sensors.marker => {
            bail!("column '{name}': knot {knot} has no marker in the robot file")
        }
        Column::Quaternion { .. } if sensors.imu.is_none() => {
            bail!("column '{name}': knot {knot} has no IMU in the robot file")
        }
        _ => Ok(column),
    }
}

/// One frame of a time series.
#[derive(Clone, Debug)]
pub struct Frame {
    /// 1-based line of the CSV file.
    pub line: u64,
    /// The `time` cell.
    pub time: f64,
    /// The measurements of this frame.
    pub measurements: Measurements,
    /// The raw IMU orientations (sensor to earth) per knot, for calibration.
    pub orientations: Vec<Option<nalgebra::UnitQuaternion<f64>>>,
}

/// Reads frames one by one, as they arrive.
pub struct FrameReader<'a> {
    robot: &'a Robot,
    columns: Vec<Column>,
    header: Vec<String>,
    records: csv::StringRecordsIntoIter<Box<dyn Read + 'a>>,
}

impl<'a> FrameReader<'a> {
    /// Reads and checks the header: every column known, every sensor declared in the robot
    /// file, each IMU's quaternion columns complete and in its `quaternion_order`.
    pub fn new(robot: &'a Robot, input: Box<dyn Read + 'a>) -> anyhow::Result<Self> {
        let mut reader = csv::ReaderBuilder::new()
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(input);
        let header: Vec<String> = reader
            .headers()
            .map_err(|e| anyhow::anyhow!("line 1: {e}"))?
            .iter()
            .map(String::from)
            .collect();
        if header.first().map(String::as_str) != Some("time") {
            bail!(
                "line 1: the first column must be 'time', found {:?}",
                header.first().map(String::as_str).unwrap_or("")
            );
        }
        let columns: Vec<Column> = header
            .iter()
            .map(|name| parse_column(name, robot))
            .collect::<anyhow::Result<_>>()
            .map_err(|e| anyhow::anyhow!("line 1: {e}"))?;
        for (i, column) in columns.iter().enumerate() {
            if columns[..i].contains(column) {
                bail!("line 1: column '{}' appears twice", header[i]);
            }
        }
        for (knot, sensors) in robot.knots.iter().enumerate() {
            let Some(imu) = &sensors.imu else { continue };
            let present: Vec<usize> = columns
                .iter()
                .filter_map(|c| match c {
                    Column::Quaternion { knot: k, component } if *k == knot => Some(*component),
                    _ => None,
                })
                .collect();
            if present.is_empty() {
                continue;
            }
            let expected: Vec<usize> = imu
                .quaternion_order
                .components()
                .iter()
                .map(|c| {
                    ["w", "x", "y", "z"]
                        .iter()
                        .position(|x| x == c)
                        .expect("letter")
                })
                .collect();
            if present != expected {
                let names = |v: &[usize]| {
                    v.iter()
                        .map(|c| format!("k{}_q{}", knot + 1, ["w", "x", "y", "z"][*c]))
                        .collect::<Vec<_>>()
                        .join(",")
                };
                let order = match imu.quaternion_order {
                    QuaternionOrder::Wxyz => "wxyz",
                    QuaternionOrder::Xyzw => "xyzw",
                };
                bail!("line 1: knot {} has quaternion columns {} but its IMU's quaternion_order is {order} ({})", knot + 1, names(&present), names(&expected));
            }
        }
        Ok(Self {
            robot,
            columns,
            header,
            records: reader.into_records(),
        })
    }

    fn frame(&self, record: &csv::StringRecord, line: u64) -> anyhow::Result<Frame> {
        if record.len() != self.columns.len() {
            bail!(
                "line {line}: {} cells, but the header has {} columns",
                record.len(),
                self.columns.len()
            );
        }
        let n = self.robot.knots.len();
        let mut time = None;
        let mut positions = vec![[None; 3]; n];
        let mut quaternions = vec![[None; 4]; n];
        for (i, (cell, column)) in record.iter().zip(&self.columns).enumerate() {
            if cell.is_empty() {
                continue;
            }
            let value: f64 = cell.parse().map_err(|_| {
                anyhow::anyhow!(
                    "line {line}, column {} ({}): '{cell}' is not a number",
                    i + 1,
                    self.header[i]
                )
            })?;
            if !value.is_finite() {
                bail!(
                    "line {line}, column {} ({}): {cell} is not finite",
                    i + 1,
                    self.header[i]
                );
            }
            match *column {
                Column::Time => time = Some(value),
                Column::Position { knot, axis } => positions[knot][axis] = Some(value),
                Column::Quaternion { knot, component } => {
                    quaternions[knot][component] = Some(value)
                }
            }
        }
        let time = time.ok_or_else(|| anyhow::anyhow!("line {line}: the time cell is empty"))?;
        let mut m = Measurements::new(self.robot.segment_lengths.clone())?
            .with_base_position(Vector3::from(self.robot.base_position))?;
        let mut orientations = vec![None; n];
        for knot in 0..n {
            let p = positions[knot];
            if p.iter().any(Option::is_some) {
                let [Some(x), Some(y), Some(z)] = p else {
                    bail!("line {line}: knot {}'s marker has some coordinates but not all (a marker is seen whole or not at all)", knot + 1);
                };
                m = m.with_position(knot, Vector3::new(x, y, z))?;
            }
            let q = quaternions[knot];
            if q.iter().any(Option::is_some) {
                let [Some(w), Some(x), Some(y), Some(z)] = q else {
                    bail!(
                        "line {line}: knot {}'s quaternion has some components but not all",
                        knot + 1
                    );
                };
                let rotation =
                    unit_quaternion([w, x, y, z], &format!("line {line}, knot {}", knot + 1))?;
                let tangent = self
                    .robot
                    .tangent(knot, &rotation)
                    .expect("an IMU column needs an IMU");
                m = m.with_tangent(knot, tangent)?;
                orientations[knot] = Some(rotation);
            }
        }
        Ok(Frame {
            line,
            time,
            measurements: m,
            orientations,
        })
    }
}

impl Iterator for FrameReader<'_> {
    /// A frame, or what was wrong with its line; reading goes on after a bad line.
    type Item = Result<Frame, (u64, anyhow::Error)>;

    fn next(&mut self) -> Option<Self::Item> {
        let record = self.records.next()?;
        Some(match record {
            Ok(record) => {
                let line = record.position().map_or(0, |p| p.line());
                if record.iter().all(str::is_empty) {
                    return self.next();
                }
                self.frame(&record, line).map_err(|e| (line, e))
            }
            Err(e) => {
                let line = e.position().map_or(0, |p| p.line());
                Err((line, anyhow::anyhow!("line {line}: {e}")))
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROBOT: &str = r#"
name = "two"
segment_lengths = [100.0, 100.0]
[[knots]]
marker = true
[[knots]]
marker = true
imu = { axis = [1.0, 0.0, 0.0] }
[[knots]]
marker = true
imu = { axis = [1.0, 0.0, 0.0], quaternion_order = "xyzw" }
"#;

    fn frames(csv: &str) -> anyhow::Result<Vec<Result<Frame, (u64, anyhow::Error)>>> {
        let robot = Box::leak(Box::new(Robot::parse(ROBOT).unwrap()));
        Ok(FrameReader::new(robot, Box::new(std::io::Cursor::new(csv.to_string())))?.collect())
    }

    const HEADER: &str = "time,k1_x,k1_y,k1_z,k2_x,k2_y,k2_z,k2_qw,k2_qx,k2_qy,k2_qz,k3_x,k3_y,k3_z,k3_qx,k3_qy,k3_qz,k3_qw";

    #[test]
    fn reads_frames_with_missing_cells() {
        let csv = format!(
            "{HEADER}\n0.0,0,0,0,100,0,0,1,0,0,0,200,0,0,0,0,0,1\n0.1,0,0,0,,,,1,0,0,0,,,,,,,\n\n"
        );
        let frames = frames(&csv).unwrap();
        assert_eq!(frames.len(), 2, "blank lines are skipped");
        let first = frames[0].as_ref().unwrap();
        assert_eq!(
            first.measurements.seen_knots().collect::<Vec<_>>(),
            vec![0, 1, 2]
        );
        assert_eq!(first.measurements.tangent(1), Some(Vector3::x()));
        let second = frames[1].as_ref().unwrap();
        assert_eq!((second.line, second.time), (3, 0.1));
        assert_eq!(
            second.measurements.seen_knots().collect::<Vec<_>>(),
            vec![0]
        );
        assert_eq!(
            second.measurements.tangent_knots().collect::<Vec<_>>(),
            vec![1],
            "knot 3's IMU dropped out"
        );
    }

    #[test]
    fn bad_rows_name_their_line_and_column_and_the_rest_goes_on() {
        let rows = [
            "0.0,0,0,0,100,0,0,1,0,0,0,200,0,0,0,0,0,1",
            "0.1,0,0,0,abc,0,0,1,0,0,0,,,,,,,",
            "0.2,0,0,0,100,0,0",
            "0.3,0,0,0,100,,0,1,0,0,0,,,,,,,",
            "0.4,0,0,0,,,,0,0,0,0,,,,,,,",
            "0.5,0,0,0,,,,1,0,0,0,,,,,,,nan",
            "0.6,0,0,0,100,0,0,1,0,0,0,200,0,0,0,0,0,1",
        ];
        let csv = format!("{HEADER}\n{}\n", rows.join("\n"));
        let frames = frames(&csv).unwrap();
        assert_eq!(frames.len(), 7);
        assert!(frames[0].is_ok() && frames[6].is_ok());
        let message = |i: usize| {
            frames[i]
                .as_ref()
                .err()
                .map(|(_, e)| format!("{e:#}"))
                .unwrap()
        };
        assert!(
            message(1).contains("line 3, column 5 (k2_x): 'abc' is not a number"),
            "{}",
            message(1)
        );
        assert!(
            message(2).contains("line 4: 7 cells, but the header has 18 columns"),
            "{}",
            message(2)
        );
        assert!(
            message(3).contains("line 5: knot 2's marker has some coordinates but not all"),
            "{}",
            message(3)
        );
        assert!(
            message(4)
                .contains("line 6, knot 2: quaternion [0.0, 0.0, 0.0, 0.0] has norm 0.000000"),
            "{}",
            message(4)
        );
        assert!(
            message(5).contains("line 7, column 18 (k3_qw): nan is not finite"),
            "{}",
            message(5)
        );
    }

    #[test]
    fn bad_headers_are_rejected() {
        for (header, expected) in [
            ("k1_x,time", "first column must be 'time'"),
            ("time,k9_x", "knot 9 does not exist"),
            ("time,k1_qw", "knot 1 has no IMU"),
            ("time,k2_v", "column 'k2_v': expected"),
            ("time,k2_qx,k2_qw,k2_qy,k2_qz", "knot 2 has quaternion columns k2_qx,k2_qw,k2_qy,k2_qz but its IMU's quaternion_order is wxyz"),
            ("time,k1_x,k1_x", "appears twice"),
        ] {
            let err = frames(&format!("{header}\n")).err().unwrap().to_string();
            assert!(err.contains(expected), "{header}: {err}");
        }
    }
}
