//! Error metrics against a reference curve (the paper's eqs. 19 and 20, corrected as in
//! method section 3.5: the curves are compared at equal arc length, and the end-knot error is
//! a distance, not its square).

use crate::spline::PhSpline;
use nalgebra::Vector3;

/// Errors of a reconstruction against ground truth, mm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShapeErrors {
    /// `sqrt( (1/l) integral_0^l |r(s) - r_true(s)|^2 ds )` (eq. 19), trapezoidal in the
    /// reference's arc-length stations.
    pub rms_mm: f64,
    /// Distance between the reconstructed and the true tip (eq. 20, as a norm).
    pub end_knot_mm: f64,
    /// Largest distance at a reference station.
    pub max_mm: f64,
}

/// Errors of `spline` against reference `stations` `(arc length mm, position mm)`, sorted by
/// arc length, and the true tip position `tip_mm`.
///
/// With a single station the RMS is that station's distance. Returns `None` for no stations.
pub fn shape_errors(
    spline: &PhSpline,
    stations: &[(f64, Vector3<f64>)],
    tip_mm: Vector3<f64>,
) -> Option<ShapeErrors> {
    let distance = |(s, p): &(f64, Vector3<f64>)| (spline.position_at_arc_length(*s) - p).norm();
    let distances: Vec<f64> = stations.iter().map(distance).collect();
    let max_mm = distances
        .iter()
        .copied()
        .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.max(d))))?;
    let span = stations.last()?.0 - stations.first()?.0;
    let rms_mm = if stations.len() < 2 || span <= 0.0 {
        (distances.iter().map(|d| d * d).sum::<f64>() / distances.len() as f64).sqrt()
    } else {
        let integral: f64 = stations
            .windows(2)
            .zip(distances.windows(2))
            .map(|(s, d)| 0.5 * (s[1].0 - s[0].0) * (d[0] * d[0] + d[1] * d[1]))
            .sum();
        (integral / span).sqrt()
    };
    let end_knot_mm = (spline.knot_position_mm(spline.num_segments()) - tip_mm).norm();
    Some(ShapeErrors {
        rms_mm,
        end_knot_mm,
        max_mm,
    })
}

/// The deviation of `other` from `reference` (the paper's `e^R`): RMS distance at equal arc
/// length over `stations` points uniform in the reference's arc length, and the distance
/// between the two tips.
///
/// # Panics
/// If `stations < 2`.
pub fn deviation(reference: &PhSpline, other: &PhSpline, stations: usize) -> ShapeErrors {
    assert!(stations >= 2, "a deviation needs at least two stations");
    let samples: Vec<(f64, Vector3<f64>)> = reference
        .sample_uniform(stations)
        .into_iter()
        .map(|p| (p.arc_length_mm, p.position_mm))
        .collect();
    let tip = reference.knot_position_mm(reference.num_segments());
    shape_errors(other, &samples, tip).expect("at least two stations")
}
