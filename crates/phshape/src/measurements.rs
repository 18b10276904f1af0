//! What the sensors saw: segment lengths, the base anchor, and any subset of knot positions
//! (camera markers) and knot tangents (IMUs).

use crate::error::Error;
use nalgebra::Vector3;

/// Validated input of a reconstruction. Knots are indexed `0..=N` from the base.
///
/// The curve always starts at the *anchor*, the base position (the origin unless
/// [`Measurements::with_base_position`] says otherwise). Displacement constraints join
/// consecutive *seen* knots; the base counts as seen only when its position was given with
/// [`Measurements::with_position`]`(0, ..)`, so that the paper's cases keep their meaning
/// (P23 constrains segment 2 only; P123 segments 1 and 2). Tangents are stored as unit
/// vectors.
#[derive(Clone, Debug, PartialEq)]
pub struct Measurements {
    segment_lengths_mm: Vec<f64>,
    base_position_mm: Vector3<f64>,
    positions_mm: Vec<Option<Vector3<f64>>>,
    tangents: Vec<Option<Vector3<f64>>>,
}

fn check_finite_position(knot: usize, p: &Vector3<f64>) -> Result<(), Error> {
    if p.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(Error::NonFinitePosition {
            knot,
            position_mm: [p.x, p.y, p.z],
        })
    }
}

impl Measurements {
    /// A backbone of `segment_lengths_mm.len()` segments with nothing measured yet.
    pub fn new(segment_lengths_mm: Vec<f64>) -> Result<Self, Error> {
        if segment_lengths_mm.is_empty() {
            return Err(Error::NoSegments);
        }
        if let Some((segment, &length_mm)) = segment_lengths_mm
            .iter()
            .enumerate()
            .find(|(_, l)| !(l.is_finite() && **l > 0.0))
        {
            return Err(Error::InvalidSegmentLength { segment, length_mm });
        }
        let knots = segment_lengths_mm.len() + 1;
        Ok(Self {
            segment_lengths_mm,
            base_position_mm: Vector3::zeros(),
            positions_mm: vec![None; knots],
            tangents: vec![None; knots],
        })
    }

    /// From per-knot lists (`N + 1` entries each, `None` for unseen). The base's entry in
    /// `positions_mm`, if any, is the anchor and counts as seen; otherwise the anchor is the
    /// origin.
    pub fn from_knots(
        segment_lengths_mm: Vec<f64>,
        positions_mm: &[Option<Vector3<f64>>],
        tangents: &[Option<Vector3<f64>>],
    ) -> Result<Self, Error> {
        let mut m = Self::new(segment_lengths_mm)?;
        let expected = m.num_knots();
        for (what, found) in [
            ("positions", positions_mm.len()),
            ("tangents", tangents.len()),
        ] {
            if found != expected {
                return Err(Error::CountMismatch {
                    what,
                    expected,
                    found,
                });
            }
        }
        for (knot, p) in positions_mm.iter().enumerate() {
            if let Some(p) = p {
                m = m.with_position(knot, *p)?;
            }
        }
        for (knot, t) in tangents.iter().enumerate() {
            if let Some(t) = t {
                m = m.with_tangent(knot, *t)?;
            }
        }
        Ok(m)
    }

    fn check_knot(&self, knot: usize) -> Result<(), Error> {
        if knot < self.num_knots() {
            Ok(())
        } else {
            Err(Error::KnotOutOfRange {
                knot,
                num_knots: self.num_knots(),
            })
        }
    }

    /// Sets the anchor (where the curve starts) without marking the base as seen.
    pub fn with_base_position(mut self, position_mm: Vector3<f64>) -> Result<Self, Error> {
        check_finite_position(0, &position_mm)?;
        self.base_position_mm = position_mm;
        if self.positions_mm[0].is_some() {
            self.positions_mm[0] = Some(position_mm);
        }
        Ok(self)
    }

    /// Records the measured position of `knot`; for knot 0 this is also the anchor.
    pub fn with_position(mut self, knot: usize, position_mm: Vector3<f64>) -> Result<Self, Error> {
        self.check_knot(knot)?;
        check_finite_position(knot, &position_mm)?;
        if knot == 0 {
            self.base_position_mm = position_mm;
        }
        self.positions_mm[knot] = Some(position_mm);
        Ok(self)
    }

    /// Records the measured tangent direction of `knot` (any positive length).
    pub fn with_tangent(mut self, knot: usize, tangent: Vector3<f64>) -> Result<Self, Error> {
        self.check_knot(knot)?;
        let raw = [tangent.x, tangent.y, tangent.z];
        if !tangent.iter().all(|v| v.is_finite()) {
            return Err(Error::NonFiniteTangent { knot, tangent: raw });
        }
        let norm = tangent.norm();
        if norm.is_nan() || norm <= 1e-12 {
            return Err(Error::ZeroTangent { knot, tangent: raw });
        }
        self.tangents[knot] = Some(tangent / norm);
        Ok(self)
    }

    /// Forgets the measured position of `knot` (the anchor stays).
    pub fn without_position(mut self, knot: usize) -> Result<Self, Error> {
        self.check_knot(knot)?;
        self.positions_mm[knot] = None;
        Ok(self)
    }

    /// Forgets the measured tangent of `knot`.
    pub fn without_tangent(mut self, knot: usize) -> Result<Self, Error> {
        self.check_knot(knot)?;
        self.tangents[knot] = None;
        Ok(self)
    }

    /// Number of segments `N`.
    pub fn num_segments(&self) -> usize {
        self.segment_lengths_mm.len()
    }

    /// Number of knots `N + 1`.
    pub fn num_knots(&self) -> usize {
        self.segment_lengths_mm.len() + 1
    }

    /// Segment lengths, mm.
    pub fn segment_lengths_mm(&self) -> &[f64] {
        &self.segment_lengths_mm
    }

    /// Total backbone length, mm.
    pub fn total_length_mm(&self) -> f64 {
        self.segment_lengths_mm.iter().sum()
    }

    /// The anchor: position of knot 0, mm.
    pub fn base_position_mm(&self) -> Vector3<f64> {
        self.base_position_mm
    }

    /// Measured position of a seen `knot`, mm.
    pub fn position_mm(&self, knot: usize) -> Option<Vector3<f64>> {
        self.positions_mm.get(knot).copied().flatten()
    }

    /// Measured unit tangent of `knot`.
    pub fn tangent(&self, knot: usize) -> Option<Vector3<f64>> {
        self.tangents.get(knot).copied().flatten()
    }

    /// Seen knots (with a measured position), ascending.
    pub fn seen_knots(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.num_knots()).filter(|&k| self.positions_mm[k].is_some())
    }

    /// Knots with a measured tangent, ascending.
    pub fn tangent_knots(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.num_knots()).filter(|&k| self.tangents[k].is_some())
    }

    /// Whether every measurement lies in the x-y plane through the base (within
    /// `tolerance_mm` for positions and `1e-12` for unit tangents).
    pub fn is_planar(&self, tolerance_mm: f64) -> bool {
        self.first_out_of_plane(tolerance_mm).is_none()
    }

    /// The first measurement out of the x-y plane through the base, as an error.
    pub(crate) fn first_out_of_plane(&self, tolerance_mm: f64) -> Option<Error> {
        let z0 = self.base_position_mm.z;
        for knot in 0..self.num_knots() {
            if let Some(p) = self.positions_mm[knot] {
                if (p.z - z0).abs() > tolerance_mm {
                    return Some(Error::NotPlanar {
                        knot,
                        what: "position",
                        z: p.z,
                    });
                }
            }
            if let Some(t) = self.tangents[knot] {
                if t.z.abs() > 1e-12 {
                    return Some(Error::NotPlanar {
                        knot,
                        what: "tangent",
                        z: t.z,
                    });
                }
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_lengths_naming_the_segment() {
        assert_eq!(Measurements::new(vec![]), Err(Error::NoSegments));
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let err = Measurements::new(vec![1.0, bad, 2.0]).unwrap_err();
            assert!(
                matches!(err, Error::InvalidSegmentLength { segment: 1, .. }),
                "{err}"
            );
            assert!(err.to_string().starts_with("segment 2:"), "{err}");
        }
    }

    #[test]
    fn rejects_bad_knot_data_naming_the_knot() {
        let m = Measurements::new(vec![1.0, 1.0]).unwrap();
        let err = m.clone().with_position(3, Vector3::zeros()).unwrap_err();
        assert_eq!(
            err,
            Error::KnotOutOfRange {
                knot: 3,
                num_knots: 3
            }
        );
        assert_eq!(
            err.to_string(),
            "knot 4 does not exist: the backbone has knots 1 to 3"
        );
        let err = m
            .clone()
            .with_position(1, Vector3::new(f64::NAN, 0.0, 0.0))
            .unwrap_err();
        assert!(matches!(err, Error::NonFinitePosition { knot: 1, .. }));
        let err = m.clone().with_tangent(2, Vector3::zeros()).unwrap_err();
        assert!(matches!(err, Error::ZeroTangent { knot: 2, .. }));
        let err = m
            .clone()
            .with_tangent(0, Vector3::new(1.0, f64::INFINITY, 0.0))
            .unwrap_err();
        assert!(matches!(err, Error::NonFiniteTangent { knot: 0, .. }));
        let err = Measurements::from_knots(vec![1.0], &[None; 3], &[None; 2]).unwrap_err();
        assert_eq!(
            err,
            Error::CountMismatch {
                what: "positions",
                expected: 2,
                found: 3
            }
        );
    }

    #[test]
    fn normalizes_tangents_and_keeps_the_anchor() {
        let m = Measurements::new(vec![2.0])
            .unwrap()
            .with_tangent(1, Vector3::new(0.0, 3.0, 0.0))
            .unwrap()
            .with_base_position(Vector3::new(1.0, 2.0, 3.0))
            .unwrap();
        assert_eq!(m.tangent(1), Some(Vector3::y()));
        assert_eq!(m.base_position_mm(), Vector3::new(1.0, 2.0, 3.0));
        assert_eq!(
            m.position_mm(0),
            None,
            "an anchor alone is not a seen marker"
        );
        let seen = m.with_position(0, Vector3::new(0.0, 1.0, 0.0)).unwrap();
        assert_eq!(seen.seen_knots().collect::<Vec<_>>(), vec![0]);
        let unseen = seen.without_position(0).unwrap();
        assert_eq!(unseen.base_position_mm(), Vector3::new(0.0, 1.0, 0.0));
        assert_eq!(unseen.seen_knots().count(), 0);
    }
}
