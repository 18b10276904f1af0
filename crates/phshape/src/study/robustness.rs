//! Monte Carlo robustness (Tables I and II, Figs. 4 and 5): reconstruct from noisy copies of
//! the measurements and compare each with the noise-free reconstruction (the paper's `e^R`)
//! and, when known, with the ground truth.

use super::noise::{perturbed, SensorNoise};
use super::polyline;
use crate::metrics::{deviation, shape_errors, ShapeErrors};
use crate::{reconstruct, Error, Measurements, ReconstructOptions, Status};
use nalgebra::Vector3;
use rand::SeedableRng;
use rayon::prelude::*;

/// Settings of a robustness study.
#[derive(Clone, Debug, PartialEq)]
pub struct RobustnessConfig {
    /// The noise added to every measurement of the input.
    pub noise: SensorNoise,
    /// Monte Carlo samples.
    pub samples: usize,
    /// Seed: sample `i` uses its own generator seeded from `(seed, i)`.
    pub seed: u64,
    /// How each reconstruction is made.
    pub options: ReconstructOptions,
    /// Stations of the deviation RMS (uniform in the noise-free curve's arc length).
    pub stations: usize,
    /// Points per reconstruction kept for figures (0 keeps none).
    pub figure_points: usize,
}

impl Default for RobustnessConfig {
    /// The paper's study: 100 samples, +-3 mm markers and 5 degree tangents (uniform), seed 1.
    fn default() -> Self {
        Self {
            noise: SensorNoise::uniform(3.0, 5.0),
            samples: 100,
            seed: 1,
            options: ReconstructOptions::default(),
            stations: 201,
            figure_points: 101,
        }
    }
}

/// One noisy sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Trial {
    /// `None` when the noisy input was rejected (e.g. a chord longer than its segment with
    /// exact constraints).
    pub status: Option<Status>,
    /// Deviation from the noise-free reconstruction (`e^R`), for converged solves.
    pub deviation: Option<ShapeErrors>,
    /// Error against the ground truth, for converged solves when it is known.
    pub error: Option<ShapeErrors>,
    /// The reconstruction for figures, for converged solves.
    pub polyline: Vec<Vector3<f64>>,
}

/// Max and median over the converged samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    /// Largest tip distance, mm.
    pub max_end_knot_mm: f64,
    /// Median tip distance, mm.
    pub median_end_knot_mm: f64,
    /// Largest RMS distance, mm.
    pub max_rms_mm: f64,
    /// Median RMS distance, mm.
    pub median_rms_mm: f64,
}

fn summarize(values: impl Iterator<Item = ShapeErrors>) -> Option<Summary> {
    let (mut end, mut rms): (Vec<f64>, Vec<f64>) =
        values.map(|e| (e.end_knot_mm, e.rms_mm)).unzip();
    if end.is_empty() {
        return None;
    }
    end.sort_by(f64::total_cmp);
    rms.sort_by(f64::total_cmp);
    let median = |v: &[f64]| {
        let n = v.len();
        if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        }
    };
    Some(Summary {
        max_end_knot_mm: *end.last().expect("non-empty"),
        median_end_knot_mm: median(&end),
        max_rms_mm: *rms.last().expect("non-empty"),
        median_rms_mm: median(&rms),
    })
}

/// The result of a robustness study of one input.
#[derive(Clone, Debug, PartialEq)]
pub struct RobustnessRun {
    /// The noise-free reconstruction's error against the truth, when known.
    pub baseline_error: Option<ShapeErrors>,
    /// The noise-free reconstruction, for figures.
    pub baseline_polyline: Vec<Vector3<f64>>,
    /// Every sample, in order.
    pub trials: Vec<Trial>,
    /// Deviation from the noise-free reconstruction over the converged samples.
    pub deviation: Option<Summary>,
    /// Error against the truth over the converged samples.
    pub error: Option<Summary>,
    /// Samples that did not converge or whose input was rejected.
    pub failed: usize,
    /// Total length, mm (for percentages).
    pub total_length_mm: f64,
}

/// Runs `config.samples` noisy reconstructions of `clean` in parallel (rayon) and compares
/// them with the noise-free one. `truth` is `(arc length, position)` ground truth, if known.
///
/// `Err` when the noise-free input itself is invalid. Results are identical for any number
/// of threads.
pub fn robustness_study(
    clean: &Measurements,
    truth: Option<&[(f64, Vector3<f64>)]>,
    config: &RobustnessConfig,
) -> Result<RobustnessRun, Error> {
    let baseline = reconstruct(clean, &config.options)?;
    let total = clean.total_length_mm();
    let truth_tip = |truth: &[(f64, Vector3<f64>)]| {
        // The true tip: the truth at the total length, linearly interpolated.
        let i = truth.partition_point(|(s, _)| *s < total);
        match (i.checked_sub(1).map(|j| truth[j]), truth.get(i)) {
            (Some((s0, p0)), Some(&(s1, p1))) if s1 > s0 => {
                p0 + (p1 - p0) * ((total - s0) / (s1 - s0))
            }
            (_, Some(&(_, p))) | (Some((_, p)), None) => p,
            (None, None) => Vector3::zeros(),
        }
    };
    let error_of =
        |spline: &crate::PhSpline| truth.and_then(|t| shape_errors(spline, t, truth_tip(t)));
    let baseline_error = error_of(&baseline.spline);
    let trials: Vec<Trial> = (0..config.samples)
        .into_par_iter()
        .map(|i| {
            let mut rng = rand::rngs::StdRng::seed_from_u64(
                config
                    .seed
                    .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                    .wrapping_add(i as u64),
            );
            let noisy = perturbed(clean, &config.noise, &mut rng);
            match reconstruct(&noisy, &config.options) {
                Ok(r) if r.report.status == Status::Converged => Trial {
                    status: Some(r.report.status),
                    deviation: Some(deviation(&baseline.spline, &r.spline, config.stations)),
                    error: error_of(&r.spline),
                    polyline: if config.figure_points > 1 {
                        polyline(&r.spline, config.figure_points)
                    } else {
                        Vec::new()
                    },
                },
                Ok(r) => Trial {
                    status: Some(r.report.status),
                    deviation: None,
                    error: None,
                    polyline: Vec::new(),
                },
                Err(_) => Trial {
                    status: None,
                    deviation: None,
                    error: None,
                    polyline: Vec::new(),
                },
            }
        })
        .collect();
    let failed = trials
        .iter()
        .filter(|t| t.status != Some(Status::Converged))
        .count();
    Ok(RobustnessRun {
        baseline_error,
        baseline_polyline: if config.figure_points > 1 {
            polyline(&baseline.spline, config.figure_points)
        } else {
            Vec::new()
        },
        deviation: summarize(trials.iter().filter_map(|t| t.deviation)),
        error: summarize(trials.iter().filter_map(|t| t.error)),
        trials,
        failed,
        total_length_mm: total,
    })
}
