//! Robustness and occlusion studies in the protocol of the paper's Section III (Tables I-III),
//! seeded and parallel: results depend on the seed only, not on the number of threads.

mod faults;
pub mod noise;
mod occlusion;
mod robustness;

pub use faults::{fault_study, with_moved_marker, with_turned_imu, FaultConfig, FaultTally};
pub use occlusion::{occlusion_cases, occlusion_study, OcclusionCase, OcclusionRow};
pub use robustness::{robustness_study, RobustnessConfig, RobustnessRun, Summary, Trial};

use crate::PhSpline;
use nalgebra::Vector3;

/// `count` points of `spline` uniform in arc length, for figures.
pub(crate) fn polyline(spline: &PhSpline, count: usize) -> Vec<Vector3<f64>> {
    spline
        .sample_uniform(count)
        .into_iter()
        .map(|p| p.position_mm)
        .collect()
}
