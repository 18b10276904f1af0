//! The figure of a reconstruction: ground truth, the reconstructed backbone, the measured
//! knots and the measured (IMU) tangents as arrows.

use super::reconstruct::{measurements, PoseResult, Settings};
use crate::plot::{Figure, Series};
use crate::pose::PoseFile;
use nalgebra::Vector3;

fn points(list: &[[f64; 3]]) -> Vec<Vector3<f64>> {
    list.iter().map(|p| Vector3::from(*p)).collect()
}

/// Arrows of `length_mm` from each origin along each direction, as segment pairs.
pub fn arrows(
    origins: &[Vector3<f64>],
    directions: &[Vector3<f64>],
    length_mm: f64,
) -> Vec<Vector3<f64>> {
    origins
        .iter()
        .zip(directions)
        .flat_map(|(o, d)| [*o, o + d * length_mm])
        .collect()
}

/// Ground truth and measured sensors of a pose, for figures.
pub fn sensor_series(pose: &PoseFile, settings: &Settings) -> Vec<Series> {
    let mut series = Vec::new();
    if let Ok(Some(truth)) = pose.ground_truth() {
        series.push(Series {
            dashed: true,
            ..Series::line(truth.iter().map(|(_, p)| *p).collect(), "#555", 1.5)
                .labelled("ground truth")
        });
    }
    if let Ok(m) = measurements(pose, settings) {
        let total = m.total_length_mm();
        let seen: Vec<Vector3<f64>> = m.seen_knots().filter_map(|k| m.position_mm(k)).collect();
        if !seen.is_empty() {
            series.push(Series {
                markers: true,
                ..Series::line(seen, "black", 1.0).labelled("markers")
            });
        }
        // The measured tangents drawn at the measured knot, or at the anchor for the base.
        let positions = pose.positions().unwrap_or_default();
        let (origins, directions): (Vec<_>, Vec<_>) = m
            .tangent_knots()
            .filter_map(|k| {
                let at = if k == 0 {
                    Some(m.base_position_mm())
                } else {
                    positions.get(k).copied().flatten()
                };
                Some((at?, m.tangent(k)?))
            })
            .unzip();
        if !origins.is_empty() {
            series.push(Series {
                segments: true,
                ..Series::line(arrows(&origins, &directions, 0.1 * total), "#ff7f0e", 2.5)
                    .labelled("IMU tangents")
            });
        }
    }
    series
}

/// The figure of one reconstructed pose.
pub fn reconstruction_figure(
    pose: &PoseFile,
    settings: &Settings,
    result: &PoseResult,
) -> Option<Figure> {
    let samples = result.samples.as_ref()?;
    let knots = result.knots.as_ref()?;
    let mut series = sensor_series(pose, settings);
    series.push(Series {
        band: samples.covariance_mm2.clone().unwrap_or_default(),
        ..Series::line(points(&samples.position), "#d62728", 2.0).labelled(format!(
            "reconstruction ({}{})",
            result.status,
            if samples.covariance_mm2.is_some() {
                ", 1-sigma band"
            } else {
                ""
            }
        ))
    });
    series.push(Series {
        markers: true,
        ..Series::line(points(&knots.position), "#d62728", 1.0)
    });
    let total = samples.arc_length.last().copied().unwrap_or(1.0);
    let tangent_arrows = arrows(
        &points(&knots.position),
        &points(&knots.tangent),
        0.07 * total,
    );
    series.push(Series {
        segments: true,
        opacity: 0.8,
        ..Series::line(tangent_arrows, "#d62728", 1.5).labelled("reconstructed tangents")
    });
    let spatial = samples.position.iter().any(|p| p[2].abs() > 1e-9);
    let name = result.name.clone().unwrap_or_default();
    let rms = result.errors.as_ref().map_or(String::new(), |e| {
        format!(", RMS error {:.2} mm ({:.2} %)", e.rms_mm, e.rms_pct)
    });
    Some(Figure {
        title: format!("{name}{rms}"),
        series,
        spatial,
    })
}
