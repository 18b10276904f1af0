//! The C2 chain of quintic PH segments built from the coefficient vector (method note,
//! section 1; the paper's eq. 6).
//!
//! `N` segments use `N + 2` complex coefficient pairs `(a_k, b_k)`, `k = 0..=N+1`. Segment
//! `i = 1..=N` has the quadratic Bernstein control values
//!
//! ```text
//! alpha_i: (a_{i-1} + a_i)/2,  a_i,  (a_i + a_{i+1})/2        (beta_i likewise with b)
//! ```
//!
//! a uniform quadratic B-spline in `alpha` and `beta`, so the hodograph is C1 across knots
//! and the curve is C2 (position, tangent and curvature continuous) by construction.

use crate::ph::PhQuintic;
use nalgebra::{Complex, Vector3};

/// A point of the backbone at a given arc length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BackbonePoint {
    /// Arc length from the base, mm.
    pub arc_length_mm: f64,
    /// Position, mm.
    pub position_mm: Vector3<f64>,
    /// Unit tangent.
    pub tangent: Vector3<f64>,
}

/// A C2 spline of quintic PH segments: the reconstructed backbone.
#[derive(Clone, Debug, PartialEq)]
pub struct PhSpline {
    a: Vec<Complex<f64>>,
    b: Vec<Complex<f64>>,
    segments: Vec<PhQuintic>,
    /// Arc length at each knot, `N + 1` values starting at 0.
    knot_arc_lengths: Vec<f64>,
}

impl PhSpline {
    /// The spline with coefficients `a_k`, `b_k` (`k = 0..=N+1`, in sqrt(mm)) starting at
    /// `base_mm`.
    ///
    /// # Panics
    /// If `a` and `b` differ in length or hold fewer than three values (one segment).
    pub fn from_coefficients(
        a: Vec<Complex<f64>>,
        b: Vec<Complex<f64>>,
        base_mm: Vector3<f64>,
    ) -> Self {
        assert_eq!(a.len(), b.len(), "a and b must have the same length");
        assert!(
            a.len() >= 3,
            "a spline needs at least one segment (three coefficients)"
        );
        let n = a.len() - 2;
        let mut segments = Vec::with_capacity(n);
        let mut knot_arc_lengths = Vec::with_capacity(n + 1);
        knot_arc_lengths.push(0.0);
        let mut start = base_mm;
        for i in 1..=n {
            let alpha = [(a[i - 1] + a[i]) * 0.5, a[i], (a[i] + a[i + 1]) * 0.5];
            let beta = [(b[i - 1] + b[i]) * 0.5, b[i], (b[i] + b[i + 1]) * 0.5];
            let segment = PhQuintic::new(alpha, beta, start);
            start = segment.end();
            knot_arc_lengths.push(knot_arc_lengths[i - 1] + segment.length());
            segments.push(segment);
        }
        Self {
            a,
            b,
            segments,
            knot_arc_lengths,
        }
    }

    /// This spline with coefficient pair `k` replaced by `(a, b)`, in `O(N)` with a small
    /// constant: the (at most three) segments the pair shapes are built anew, the later ones
    /// moved with the last one's end (the posterior's central differences build one such
    /// spline per unknown and direction).
    ///
    /// # Panics
    /// If `k > N + 1`.
    pub fn with_pair(&self, k: usize, a: Complex<f64>, b: Complex<f64>) -> PhSpline {
        let mut out = self.clone();
        out.a[k] = a;
        out.b[k] = b;
        let n = self.segments.len();
        // Segment i (1..=N) takes the pairs i - 1, i, i + 1.
        let (first, last) = (k.saturating_sub(1).max(1), (k + 1).min(n));
        for i in first..=last {
            let start = if i == 1 {
                self.segments[0].start()
            } else {
                out.segments[i - 2].end()
            };
            let (a, b) = (&out.a, &out.b);
            let alpha = [(a[i - 1] + a[i]) * 0.5, a[i], (a[i] + a[i + 1]) * 0.5];
            let beta = [(b[i - 1] + b[i]) * 0.5, b[i], (b[i] + b[i + 1]) * 0.5];
            out.segments[i - 1] = PhQuintic::new(alpha, beta, start);
        }
        let offset = out.segments[last - 1].end() - self.segments[last - 1].end();
        for segment in &mut out.segments[last..] {
            *segment = segment.translated(offset);
        }
        for i in first..=n {
            out.knot_arc_lengths[i] = out.knot_arc_lengths[i - 1] + out.segments[i - 1].length();
        }
        out
    }

    /// The coefficients `a_k`, `k = 0..=N+1`.
    pub fn a(&self) -> &[Complex<f64>] {
        &self.a
    }

    /// The coefficients `b_k`, `k = 0..=N+1`.
    pub fn b(&self) -> &[Complex<f64>] {
        &self.b
    }

    /// The segments, base first.
    pub fn segments(&self) -> &[PhQuintic] {
        &self.segments
    }

    /// Number of segments `N`.
    pub fn num_segments(&self) -> usize {
        self.segments.len()
    }

    /// Exact total arc length, mm.
    pub fn total_length_mm(&self) -> f64 {
        *self.knot_arc_lengths.last().expect("at least one knot")
    }

    /// Exact length of each segment, mm.
    pub fn segment_lengths_mm(&self) -> Vec<f64> {
        self.segments.iter().map(PhQuintic::length).collect()
    }

    /// Arc length of each of the `N + 1` knots, mm.
    pub fn knot_arc_lengths_mm(&self) -> &[f64] {
        &self.knot_arc_lengths
    }

    /// Position of knot `k` (`0..=N`), mm.
    ///
    /// # Panics
    /// If `k > N`.
    pub fn knot_position_mm(&self, k: usize) -> Vector3<f64> {
        if k == 0 {
            self.segments[0].start()
        } else {
            self.segments[k - 1].end()
        }
    }

    /// Unit tangent at knot `k` (`0..=N`).
    ///
    /// # Panics
    /// If `k > N`.
    pub fn knot_tangent(&self, k: usize) -> Vector3<f64> {
        if k == 0 {
            self.segments[0].unit_tangent(0.0)
        } else {
            self.segments[k - 1].unit_tangent(1.0)
        }
    }

    /// The segment holding arc length `s_mm` (clamped to the curve) and the arc length
    /// within it.
    fn locate(&self, s_mm: f64) -> (usize, f64) {
        let s = s_mm.clamp(0.0, self.total_length_mm());
        let upper = self.knot_arc_lengths[1..].partition_point(|&end| end < s);
        let i = upper.min(self.segments.len() - 1);
        (i, s - self.knot_arc_lengths[i])
    }

    /// Position at arc length `s_mm` from the base (clamped to `[0, total length]`), mm.
    pub fn position_at_arc_length(&self, s_mm: f64) -> Vector3<f64> {
        let (i, local) = self.locate(s_mm);
        let segment = &self.segments[i];
        segment.position(segment.parameter_at_arc_length(local))
    }

    /// Unit tangent at arc length `s_mm`.
    pub fn tangent_at_arc_length(&self, s_mm: f64) -> Vector3<f64> {
        let (i, local) = self.locate(s_mm);
        let segment = &self.segments[i];
        segment.unit_tangent(segment.parameter_at_arc_length(local))
    }

    /// Curvature at arc length `s_mm`, 1/mm.
    pub fn curvature_at_arc_length(&self, s_mm: f64) -> f64 {
        let (i, local) = self.locate(s_mm);
        let segment = &self.segments[i];
        segment.curvature(segment.parameter_at_arc_length(local))
    }

    /// Point, with tangent, at arc length `s_mm`.
    pub fn point_at_arc_length(&self, s_mm: f64) -> BackbonePoint {
        let (i, local) = self.locate(s_mm);
        let segment = &self.segments[i];
        let t = segment.parameter_at_arc_length(local);
        BackbonePoint {
            arc_length_mm: s_mm.clamp(0.0, self.total_length_mm()),
            position_mm: segment.position(t),
            tangent: segment.unit_tangent(t),
        }
    }

    /// The elastic bending energy of the curve itself, `integral kappa^2 ds` (1/mm), by
    /// 16-point Gauss-Legendre quadrature per segment in the parameter
    /// (`ds = sigma dt`; the integrand is rational, so this is accurate, not exact).
    pub fn elastic_energy(&self) -> f64 {
        static RULE: std::sync::OnceLock<crate::quadrature::GaussLegendre> =
            std::sync::OnceLock::new();
        let rule = RULE.get_or_init(|| crate::quadrature::GaussLegendre::new(16));
        self.segments
            .iter()
            .map(|segment| {
                rule.integrate(0.0, 1.0, |t| {
                    segment.curvature(t).powi(2) * segment.speed(t)
                })
            })
            .sum()
    }

    /// `count` points uniform in arc length from the base to the tip (both included; a single
    /// point is the base).
    pub fn sample_uniform(&self, count: usize) -> Vec<BackbonePoint> {
        let total = self.total_length_mm();
        (0..count)
            .map(|j| {
                let s = if count > 1 {
                    total * j as f64 / (count - 1) as f64
                } else {
                    0.0
                };
                self.point_at_arc_length(s)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn random_spline(n: usize, seed: u64) -> PhSpline {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut c = || Complex::new(rng.gen_range(-2.0..2.0), rng.gen_range(-2.0..2.0));
        let a: Vec<_> = (0..n + 2).map(|_| c()).collect();
        let b: Vec<_> = (0..n + 2).map(|_| c()).collect();
        PhSpline::from_coefficients(a, b, Vector3::new(0.5, 0.0, -1.0))
    }

    #[test]
    fn the_spline_is_c2_at_every_knot() {
        let spline = random_spline(5, 11);
        for w in spline.segments().windows(2) {
            let (left, right) = (&w[0], &w[1]);
            assert!((left.end() - right.start()).norm() < 1e-13);
            assert!((left.hodograph(1.0) - right.hodograph(0.0)).norm() < 1e-12);
            assert!((left.second_derivative(1.0) - right.second_derivative(0.0)).norm() < 1e-11);
        }
    }

    #[test]
    fn elastic_energy_matches_fine_quadrature() {
        let spline = random_spline(3, 13);
        let rule = crate::quadrature::GaussLegendre::new(64);
        let reference: f64 = spline
            .segments()
            .iter()
            .map(|s| rule.integrate(0.0, 1.0, |t| s.curvature(t).powi(2) * s.speed(t)))
            .sum();
        assert!((spline.elastic_energy() - reference).abs() < 1e-6 * reference);
    }

    #[test]
    fn uniform_samples_are_uniform_in_arc_length() {
        let spline = random_spline(4, 12);
        let samples = spline.sample_uniform(41);
        assert_eq!(samples.len(), 41);
        assert_eq!(samples[0].position_mm, spline.knot_position_mm(0));
        assert!((samples[40].position_mm - spline.knot_position_mm(4)).norm() < 1e-12);
        let step = spline.total_length_mm() / 40.0;
        for (j, p) in samples.iter().enumerate() {
            assert!((p.arc_length_mm - j as f64 * step).abs() < 1e-9);
        }
        // Knots sit at their arc lengths.
        for k in 0..=4 {
            let s = spline.knot_arc_lengths_mm()[k];
            assert!((spline.position_at_arc_length(s) - spline.knot_position_mm(k)).norm() < 1e-9);
        }
    }

    /// A replaced pair gives the spline built from the changed coefficients: at the ends
    /// and inside, for one segment and several.
    #[test]
    fn a_replaced_pair_is_the_spline_of_the_changed_coefficients() {
        for n in [1, 2, 5] {
            let spline = random_spline(n, 40 + n as u64);
            for k in 0..n + 2 {
                let (a, b) = (
                    spline.a()[k] + Complex::new(0.3, -0.2),
                    spline.b()[k] + Complex::new(-0.1, 0.4),
                );
                let replaced = spline.with_pair(k, a, b);
                let (mut ea, mut eb) = (spline.a().to_vec(), spline.b().to_vec());
                ea[k] = a;
                eb[k] = b;
                let expected = PhSpline::from_coefficients(ea, eb, spline.knot_position_mm(0));
                assert_eq!(replaced.a(), expected.a());
                for j in 0..=n {
                    let (p, q) = (replaced.knot_position_mm(j), expected.knot_position_mm(j));
                    assert!(
                        (p - q).norm() < 1e-12 * (1.0 + q.norm()),
                        "n {n} k {k} j {j}"
                    );
                    let (s, t) = (
                        replaced.knot_arc_lengths_mm()[j],
                        expected.knot_arc_lengths_mm()[j],
                    );
                    assert!((s - t).abs() < 1e-12 * (1.0 + t), "n {n} k {k} j {j}");
                }
                let (p, q) = (
                    replaced.position_at_arc_length(0.7 * replaced.total_length_mm()),
                    expected.position_at_arc_length(0.7 * expected.total_length_mm()),
                );
                assert!((p - q).norm() < 1e-10 * (1.0 + q.norm()), "n {n} k {k}");
                // (The change is not nothing: the end moved.)
                let moved = expected.knot_position_mm(n) - spline.knot_position_mm(n);
                assert!(moved.norm() > 1e-6, "n {n} k {k}");
            }
        }
    }
}
