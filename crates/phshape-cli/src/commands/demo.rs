//! `phshape demo`: built-in PyElastica poses reconstructed from vision only, IMUs only and
//! both; an error table and a figure, offline and with no files.

use super::figure::sensor_series;
use super::reconstruct::{run_pose, Settings};
use crate::plot::{render_grid, write_figure, Figure, Series};
use crate::pose::PoseFile;
use nalgebra::Vector3;
use std::fmt::Write as _;
use std::path::Path;

/// The built-in poses: the four canonical planar shapes and a spatial helix, from
/// `shared/data/elastica` with the centerline thinned to every tenth station.
pub const POSES: [(&str, &str); 5] = [
    (
        "planar_c_pos",
        include_str!("../../data/demo/planar_c_pos.json"),
    ),
    (
        "planar_c_neg",
        include_str!("../../data/demo/planar_c_neg.json"),
    ),
    (
        "planar_s_pos_neg",
        include_str!("../../data/demo/planar_s_pos_neg.json"),
    ),
    (
        "planar_s_neg_pos",
        include_str!("../../data/demo/planar_s_neg_pos.json"),
    ),
    (
        "spatial_helix",
        include_str!("../../data/demo/spatial_helix.json"),
    ),
];

const MODES: [(&str, &str, &str, &str); 3] = [
    ("vision only", "all", "none", "#2ca02c"),
    ("IMU only", "none", "all", "#1f77b4"),
    ("fusion", "all", "all", "#d62728"),
];

/// Runs the demo, writes the figure to `plot` (.png or .svg) and returns the markdown table.
pub fn run(plot: &Path) -> anyhow::Result<String> {
    let mut table = String::from(
        "| pose | vision only: RMS mm (%) | end knot mm (%) | IMU only: RMS mm (%) | end knot mm (%) | fusion: RMS mm (%) | end knot mm (%) |\n|---|---|---|---|---|---|---|\n",
    );
    let mut figures = Vec::new();
    for (name, text) in POSES {
        let pose = PoseFile::parse(text)?;
        let mut series = sensor_series(&pose, &Settings::parse("all", "all"));
        let _ = write!(table, "| {name} ");
        for (label, positions, tangents, color) in MODES {
            let result = run_pose(text, &Settings::parse(positions, tangents));
            match (&result.errors, result.status) {
                (Some(e), "converged") => {
                    let _ = write!(
                        table,
                        "| {:.2} ({:.2}%) | {:.2} ({:.2}%) ",
                        e.rms_mm, e.rms_pct, e.end_knot_mm, e.end_knot_pct
                    );
                }
                _ => {
                    let _ = write!(table, "| {} | ", result.status);
                }
            }
            if let Some(samples) = &result.samples {
                let points = samples.position.iter().map(|p| Vector3::from(*p)).collect();
                series.push(Series::line(points, color, 2.0).labelled(label));
            }
        }
        table.push_str("|\n");
        let spatial = pose.positions()?.iter().flatten().any(|p| p.z.abs() > 1e-9);
        figures.push(Figure {
            title: format!("{name} (PyElastica)"),
            series,
            spatial,
        });
    }
    // The four planar poses two by two, the spatial one (two projections) below.
    write_figure(plot, &render_grid(&figures, 2))?;
    let _ = writeln!(table, "\nRMS by arc length (eq. 19) and tip distance (eq. 20) against the PyElastica centerline, noise-aware estimate; figure: {}", plot.display());
    Ok(table)
}
