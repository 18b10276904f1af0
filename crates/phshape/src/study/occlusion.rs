//! Occlusion (Table III, Fig. 6): IMU only, vision only, and every IMU with every subset of at
//! least two seen markers, each against the ground truth.

use super::polyline;
use crate::metrics::{shape_errors, ShapeErrors};
use crate::{reconstruct, Measurements, ReconstructOptions, Status};
use nalgebra::Vector3;
use rayon::prelude::*;

/// Which sensors a case uses.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OcclusionCase {
    /// `"IMU only"`, `"vision only"`, or the paper's name of the seen markers (`"P12"`; knots
    /// numbered from 1, comma-separated when a knot number has two digits).
    pub label: String,
    /// Seen markers, 0-based knots.
    pub markers: Vec<usize>,
    /// Whether every IMU is used.
    pub imus: bool,
}

/// The cases for `num_knots` knots: IMU only, vision only, then every subset of at least two
/// markers with every IMU, by size and then in lexicographic order (for four knots: P12, P13,
/// P14, P23, P24, P34, P123, ..., P1234).
pub fn occlusion_cases(num_knots: usize) -> Vec<OcclusionCase> {
    let all: Vec<usize> = (0..num_knots).collect();
    let mut cases = vec![
        OcclusionCase {
            label: "IMU only".into(),
            markers: Vec::new(),
            imus: true,
        },
        OcclusionCase {
            label: "vision only".into(),
            markers: all.clone(),
            imus: false,
        },
    ];
    let mut subsets: Vec<Vec<usize>> = (1u64..(1u64 << num_knots.min(20)))
        .map(|mask| {
            all.iter()
                .copied()
                .filter(|k| mask & (1 << k) != 0)
                .collect::<Vec<usize>>()
        })
        .filter(|s| s.len() >= 2)
        .collect();
    subsets.sort_by(|a, b| a.len().cmp(&b.len()).then_with(|| a.cmp(b)));
    let separator = if num_knots > 9 { "," } else { "" };
    for markers in subsets {
        let names: Vec<String> = markers.iter().map(|k| (k + 1).to_string()).collect();
        cases.push(OcclusionCase {
            label: format!("P{}", names.join(separator)),
            markers,
            imus: true,
        });
    }
    cases
}

/// One case of the study.
#[derive(Clone, Debug, PartialEq)]
pub struct OcclusionRow {
    /// The case.
    pub case: OcclusionCase,
    /// `None` when the input was rejected (exact constraints and a chord too long).
    pub status: Option<Status>,
    /// Error against the truth.
    pub error: Option<ShapeErrors>,
    /// The reconstruction, for figures.
    pub polyline: Vec<Vector3<f64>>,
}

/// Reconstructs every case of [`occlusion_cases`] from `full` (every marker and IMU measured),
/// in parallel, and measures each against `truth` (`(arc length, position)`, tip `truth_tip`).
pub fn occlusion_study(
    full: &Measurements,
    truth: &[(f64, Vector3<f64>)],
    truth_tip: Vector3<f64>,
    options: &ReconstructOptions,
    figure_points: usize,
) -> Vec<OcclusionRow> {
    occlusion_cases(full.num_knots())
        .into_par_iter()
        .map(|case| {
            let mut m = Measurements::new(full.segment_lengths_mm().to_vec())
                .and_then(|m| m.with_base_position(full.base_position_mm()))
                .expect("valid");
            for k in 0..full.num_knots() {
                if let (true, Some(p)) = (case.markers.contains(&k), full.position_mm(k)) {
                    m = m.with_position(k, p).expect("valid");
                }
                if let (true, Some(t)) = (case.imus, full.tangent(k)) {
                    m = m.with_tangent(k, t).expect("valid");
                }
            }
            match reconstruct(&m, options) {
                Ok(r) => OcclusionRow {
                    error: shape_errors(&r.spline, truth, truth_tip),
                    polyline: if figure_points > 1 {
                        polyline(&r.spline, figure_points)
                    } else {
                        Vec::new()
                    },
                    status: Some(r.report.status),
                    case,
                },
                Err(_) => OcclusionRow {
                    case,
                    status: None,
                    error: None,
                    polyline: Vec::new(),
                },
            }
        })
        .collect()
}
