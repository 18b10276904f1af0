//! The pose file schema of `shared/data/elastica/README.md`: one pose per JSON document.
//!
//! Unknown keys are ignored. A knot's position or tangent may be `null` (not seen in this
//! pose). Ground truth, when present, is a dense `centerline` or sparse `stations`, both
//! `{arc_length, position}`.

use anyhow::{bail, Context};
use nalgebra::Vector3;
use serde::Deserialize;

/// A pose as read from JSON.
#[derive(Clone, Debug, Deserialize)]
pub struct PoseFile {
    /// Short id.
    #[serde(default)]
    pub name: Option<String>,
    /// Segment lengths, mm.
    pub segment_lengths: Vec<f64>,
    /// Per-knot measurements.
    pub knots: KnotData,
    /// Dense ground truth.
    #[serde(default)]
    pub centerline: Option<Stations>,
    /// Sparse ground truth.
    #[serde(default)]
    pub stations: Option<Stations>,
}

/// Per-knot arrays of a pose.
#[derive(Clone, Debug, Deserialize)]
pub struct KnotData {
    /// Knot positions `[x, y, z]` (or `[x, y]`), mm; `null` for unseen knots.
    #[serde(default)]
    pub position: Option<Vec<Option<Vec<f64>>>>,
    /// Knot tangents `[tx, ty, tz]` (or `[tx, ty]`); `null` where no IMU reading.
    #[serde(default)]
    pub tangent: Option<Vec<Option<Vec<f64>>>>,
}

/// A ground-truth curve sampled at arc lengths.
#[derive(Clone, Debug, Deserialize)]
pub struct Stations {
    /// Arc lengths from the base, mm, ascending.
    pub arc_length: Vec<f64>,
    /// Positions, mm.
    pub position: Vec<Vec<f64>>,
}

/// Ground truth as `(arc length mm, position mm)` stations, sorted by arc length.
pub type GroundTruth = Vec<(f64, Vector3<f64>)>;

/// A vector of 2 or 3 finite-or-not numbers (finiteness is the library's check).
pub fn to_vector(values: &[f64], what: &str) -> anyhow::Result<Vector3<f64>> {
    match values {
        [x, y] => Ok(Vector3::new(*x, *y, 0.0)),
        [x, y, z] => Ok(Vector3::new(*x, *y, *z)),
        _ => bail!(
            "{what}: expected [x, y, z] or [x, y], found {} numbers",
            values.len()
        ),
    }
}

impl PoseFile {
    /// Parses one pose; errors name the JSON line and column.
    pub fn parse(text: &str) -> anyhow::Result<Self> {
        serde_json::from_str(text).map_err(|e| anyhow::anyhow!("invalid pose JSON: {e}"))
    }

    /// Number of knots `N + 1`.
    pub fn num_knots(&self) -> usize {
        self.segment_lengths.len() + 1
    }

    fn per_knot(
        &self,
        list: &Option<Vec<Option<Vec<f64>>>>,
        what: &str,
    ) -> anyhow::Result<Vec<Option<Vector3<f64>>>> {
        let Some(list) = list else {
            return Ok(vec![None; self.num_knots()]);
        };
        if list.len() != self.num_knots() {
            bail!(
                "knots.{what}: {} entries for {} segments (expected {}, one per knot)",
                list.len(),
                self.segment_lengths.len(),
                self.num_knots()
            );
        }
        list.iter()
            .enumerate()
            .map(|(k, v)| {
                v.as_deref()
                    .map(|v| to_vector(v, &format!("knots.{what}[{k}] (knot {})", k + 1)))
                    .transpose()
            })
            .collect()
    }

    /// Measured knot positions, `None` where unseen.
    pub fn positions(&self) -> anyhow::Result<Vec<Option<Vector3<f64>>>> {
        self.per_knot(&self.knots.position, "position")
    }

    /// Measured knot tangents, `None` where unmeasured.
    pub fn tangents(&self) -> anyhow::Result<Vec<Option<Vector3<f64>>>> {
        self.per_knot(&self.knots.tangent, "tangent")
    }

    /// Ground truth `(arc length, position)` stations, dense centerline preferred.
    pub fn ground_truth(&self) -> anyhow::Result<Option<GroundTruth>> {
        let (key, stations) = match (&self.centerline, &self.stations) {
            (Some(c), _) => ("centerline", c),
            (None, Some(s)) => ("stations", s),
            (None, None) => return Ok(None),
        };
        if stations.arc_length.len() != stations.position.len() {
            bail!(
                "{key}: {} arc lengths but {} positions",
                stations.arc_length.len(),
                stations.position.len()
            );
        }
        if stations.arc_length.is_empty() {
            bail!("{key}: no stations");
        }
        let mut out = Vec::with_capacity(stations.arc_length.len());
        for (j, (s, p)) in stations
            .arc_length
            .iter()
            .zip(&stations.position)
            .enumerate()
        {
            let p = to_vector(p, &format!("{key}.position[{j}]"))?;
            if !(s.is_finite() && p.iter().all(|v| v.is_finite())) {
                bail!("{key}: station {j} is not finite");
            }
            if let Some((previous, _)) = out.last() {
                if s < previous {
                    bail!("{key}.arc_length[{j}] = {s} is smaller than the one before: stations must be sorted");
                }
            }
            out.push((*s, p));
        }
        Ok(Some(out))
    }
}

/// Linear interpolation of ground-truth stations at arc length `s` (clamped to the ends).
pub fn interpolate(stations: &[(f64, Vector3<f64>)], s: f64) -> Vector3<f64> {
    let i = stations.partition_point(|(t, _)| *t < s);
    if i == 0 {
        return stations[0].1;
    }
    if i == stations.len() {
        return stations[i - 1].1;
    }
    let ((s0, p0), (s1, p1)) = (stations[i - 1], stations[i]);
    if s1 == s0 {
        return p1;
    }
    p0 + (p1 - p0) * ((s - s0) / (s1 - s0))
}

impl PoseFile {
    /// Reads and parses one pose file, naming it on failure.
    pub fn load(path: &std::path::Path) -> anyhow::Result<Self> {
        Self::parse(&read_file(path)?).with_context(|| format!("{}", path.display()))
    }
}

/// The `.json` pose files of a folder, sorted by name.
pub fn pose_files_in(dir: &std::path::Path) -> anyhow::Result<Vec<std::path::PathBuf>> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read the folder {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    files.sort();
    Ok(files)
}

/// Reads a file into a string, naming it on failure (an [`crate::InputError`]: exit code 2).
pub fn read_file(path: &std::path::Path) -> anyhow::Result<String> {
    std::fs::read_to_string(path).map_err(|e| {
        crate::InputError(anyhow::anyhow!("cannot read {}: {e}", path.display())).into()
    })
}
