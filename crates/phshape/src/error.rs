//! Invalid input, named by where it is.
//!
//! Knot and segment fields hold 0-based indices; messages number knots from 1 at the base
//! and segments from 1 (segment `i` joins knots `i` and `i + 1`), as the paper does.

/// Why a reconstruction could not be set up.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// No segment lengths were given.
    #[error("no segments: at least one segment length is needed")]
    NoSegments,
    /// A segment length is zero, negative, NaN or infinite.
    #[error("segment {}: length {length_mm} mm is not a positive finite number", segment + 1)]
    InvalidSegmentLength {
        /// 0-based segment index.
        segment: usize,
        /// The offending value.
        length_mm: f64,
    },
    /// A per-knot list has the wrong number of entries.
    #[error("{what}: expected {expected} entries (one per knot), found {found}")]
    CountMismatch {
        /// Which list.
        what: &'static str,
        /// `N + 1`.
        expected: usize,
        /// What was given.
        found: usize,
    },
    /// A knot index is past the tip.
    #[error("knot {} does not exist: the backbone has knots 1 to {num_knots}", knot + 1)]
    KnotOutOfRange {
        /// 0-based knot index.
        knot: usize,
        /// `N + 1`.
        num_knots: usize,
    },
    /// A measured position has a NaN or infinite coordinate.
    #[error("knot {}: position {position_mm:?} mm is not finite", knot + 1)]
    NonFinitePosition {
        /// 0-based knot index.
        knot: usize,
        /// The offending value.
        position_mm: [f64; 3],
    },
    /// A measured tangent has a NaN or infinite component.
    #[error("knot {}: tangent {tangent:?} is not finite", knot + 1)]
    NonFiniteTangent {
        /// 0-based knot index.
        knot: usize,
        /// The offending value.
        tangent: [f64; 3],
    },
    /// A measured tangent is the zero vector (or too short to have a direction).
    #[error("knot {}: tangent {tangent:?} has no direction (zero length)", knot + 1)]
    ZeroTangent {
        /// 0-based knot index.
        knot: usize,
        /// The offending value.
        tangent: [f64; 3],
    },
    /// The planar mode was asked for with data out of the x-y plane.
    #[error("knot {}: the measured {what} has z = {z} but the planar mode needs the x-y plane", knot + 1)]
    NotPlanar {
        /// 0-based knot index.
        knot: usize,
        /// `"position"` or `"tangent"`.
        what: &'static str,
        /// The offending z value.
        z: f64,
    },
    /// A frame given to a [`crate::Tracker`] does not match the frames it was built for.
    #[error("the frame's {what} differ from the tracker's: build a new tracker for the new sensor layout")]
    FrameMismatch {
        /// What differs: `"segment lengths"`, `"seen markers"` or `"measured tangents"`.
        what: &'static str,
    },
    /// A parameter of the noise model that cannot weigh anything (NaN, infinite, or out of
    /// its range).
    #[error("noise model: {what} = {value} is not {expected}")]
    InvalidNoiseModel {
        /// The field, as in [`crate::NoiseModel`].
        what: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        expected: &'static str,
    },
    /// The tracker was asked for an estimator it does not run.
    #[error(
        "the tracker runs the noise-aware estimate only; reconstruct each frame for the exact one"
    )]
    TrackerNeedsNoiseAware,
    /// In exact mode, two seen knots are farther apart than the backbone between them.
    #[error(
        "segment{} {}: the measured chord from knot {} to knot {} is {chord_mm:.4} mm, longer than the {length_mm:.4} mm of backbone between them (infeasible with exact constraints)",
        if to_knot - from_knot > 1 { "s" } else { "" },
        if to_knot - from_knot > 1 { format!("{} to {}", from_knot + 1, to_knot) } else { format!("{to_knot}") },
        from_knot + 1,
        to_knot + 1
    )]
    ChordTooLong {
        /// 0-based index of the nearer knot.
        from_knot: usize,
        /// 0-based index of the farther knot.
        to_knot: usize,
        /// Measured distance between them.
        chord_mm: f64,
        /// Sum of the segment lengths between them.
        length_mm: f64,
    },
}
