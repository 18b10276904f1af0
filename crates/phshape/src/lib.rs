//! # phshape
//!
//! Backbone shape reconstruction of soft and continuum manipulators from IMUs (knot
//! tangents) and camera markers (knot positions), with a C2 chain of quintic
//! Pythagorean-hodograph (PH) curves whose arc lengths are exact.
//!
//! `N` segments of known lengths join `N + 1` knots, numbered `0..=N` from the base in this
//! API (the paper and every message number them from 1). The backbone keeps every segment at
//! its length and agrees with the sensors: positions only, tangents only, or both with any
//! markers occluded. Two estimators ([`Estimator`]): **exact**, the spline of least bending
//! energy (the paper's eq. 13) meeting every measurement as a hard constraint, and the
//! default **noise-aware** estimate, which weighs each measurement by its noise with the
//! bending energy as a prior and so never becomes infeasible. See `shared/docs/method.md`
//! for the formulation and the paper's errors that are corrected here.
//!
//! **Units.** Lengths and positions in millimetres (`_mm`), angles in degrees where named
//! `_deg`, tangents as unit vectors, all in one measurement frame with the base at its
//! anchor. Coefficients `a_k`, `b_k` are in sqrt(mm).
//!
//! ```
//! use nalgebra::Vector3;
//! use phshape::{reconstruct, Estimator, Measurements, ReconstructOptions, Status};
//!
//! // Two 100 mm segments; markers at the base, the middle knot and the tip of a quarter
//! // circle.
//! let r = 200.0 / std::f64::consts::FRAC_PI_2;
//! let on_arc = |s: f64| Vector3::new(r * (s / r).sin(), r * (1.0 - (s / r).cos()), 0.0);
//! let measurements = Measurements::new(vec![100.0, 100.0])?
//!     .with_position(0, on_arc(0.0))?
//!     .with_position(1, on_arc(100.0))?
//!     .with_position(2, on_arc(200.0))?;
//! // Exact data: every measurement as a hard constraint.
//! let exact = ReconstructOptions { estimator: Estimator::Exact, ..Default::default() };
//! let shape = reconstruct(&measurements, &exact)?;
//! assert_eq!(shape.report.status, Status::Converged);
//! assert!((shape.spline.knot_position_mm(2) - on_arc(200.0)).norm() < 1e-8);
//! // The default, noise-aware estimate (1 mm markers) meets them to well within the noise.
//! let estimate = reconstruct(&measurements, &ReconstructOptions::default())?;
//! assert!(estimate.report.max_position_residual_mm < 0.5);
//! assert!((shape.spline.total_length_mm() - 200.0).abs() < 1e-8);
//! # Ok::<(), phshape::Error>(())
//! ```

pub mod benchmark;
pub mod constraints;
mod error;
pub mod hopf;
mod init;
pub mod layout;
mod measurements;
pub mod metrics;
pub mod outliers;
pub mod ph;
mod problem;
pub mod quadratic;
pub mod quadrature;
mod reconstruct;
pub mod sensors;
pub mod solver;
pub mod spline;
pub mod study;
mod tracker;
pub mod uncertainty;

pub use error::Error;
pub use layout::Mode;
pub use measurements::Measurements;
pub use metrics::{deviation, shape_errors, ShapeErrors};
pub use outliers::{OutlierPolicy, SensorCheck};
pub use ph::PhQuintic;
pub use problem::{ConstraintKind, Energy, NoiseModel, Sensor};
pub use reconstruct::{
    reconstruct, reconstruct_from, Estimator, ModeChoice, ReconstructOptions, Reconstruction,
    Report, Status,
};
pub use spline::{BackbonePoint, PhSpline};
pub use tracker::Tracker;
pub use uncertainty::Posterior;

/// The README's examples, compiled and run as doctests.
#[doc = include_str!("../../../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;
