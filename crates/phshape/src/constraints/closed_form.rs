//! Closed-form evaluation of the model's segment forms, from the coefficient pairs directly.
//!
//! A [`LocalQuadratic`](crate::quadratic::LocalQuadratic) is evaluated through the nonzeros
//! of its matrix: `(i, j, M_ij)` triplets, each an indexed load and two scattered updates.
//! The forms of the PH model are Hermitian forms in a few complex pairs, and the segment
//! integrals of eqs. 7, 8 and 11 share one structure. With `a = (a_0, a_1, a_2)` and `b` the
//! pairs of one segment and the Gram-weighted sums `u = W a`, `v = W b`,
//!
//! ```text
//! W = [[6, 13, 1], [13, 54, 13], [1, 13, 6]]      (120 x the Bernstein Gram matrix in the pairs)
//! L            = (a^H u + b^H v) / 120            (every product real: a^H u = sum Re(conj a_j u_j))
//! Delta x      = (a^H u - b^H v) / 120
//! Delta y + i Delta z = sum_j u_j conj(b_j) / 60
//! ```
//!
//! and the gradients, per pair `j` as `(Re a_j, Im a_j, Re b_j, Im b_j)`:
//! `grad L = (u_j, v_j) / 60`, `grad Delta x = (u_j, -v_j) / 60`,
//! `grad Delta y = (v_j, u_j) / 60`, `grad Delta z = (i v_j, -i u_j) / 60` (a complex number
//! standing for its real and imaginary part). The term of eq. 13 is `|e_a|^2 + |e_b|^2` with
//! `e = c_0 - 2 c_1 + c_2`, gradient `2 e (1, -2, 1)`. A segment's value and gradient cost
//! about 80 multiply-adds this way, against some 450 instructions per form through the
//! triplets (a tracked N = 3 fusion frame spent a quarter of its instructions in them).
//!
//! The code scales `u` and `v` by `1 / 120` (no division per evaluation). The planar mode
//! is the same with real pairs `(a_j, b_j)`, and `Delta z = 0`: its imaginary parts are
//! never summed.

use crate::layout::Mode;

/// `W / 120`: the Gram matrix `integral_0^1 c_j conj d_k dt` of one segment's quadratic
/// Bernstein control values, written in its three coefficient pairs (the control values
/// are `(c_0 + c_1) / 2, c_1, (c_1 + c_2) / 2`). The sums below are `u = W a / 120` and
/// `v = W b / 120`, so that no evaluation divides.
const SEGMENT_GRAM: [[f64; 3]; 3] = [
    [6.0 / 120.0, 13.0 / 120.0, 1.0 / 120.0],
    [13.0 / 120.0, 54.0 / 120.0, 13.0 / 120.0],
    [1.0 / 120.0, 13.0 / 120.0, 6.0 / 120.0],
];

/// Which integral of a segment a form is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum SegmentPart {
    /// The arc length (eq. 11).
    Length,
    /// One coordinate (0, 1, 2) of the displacement (eqs. 7 and 8).
    Displacement(usize),
}

/// A form of the model that has a closed-form evaluation on its window.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct ClosedForm {
    mode: Mode,
    shape: Shape,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Shape {
    /// `part` summed over `segments` consecutive segments: the window holds their
    /// `segments + 2` coefficient pairs.
    Segments { part: SegmentPart, segments: usize },
    /// The term of eq. 13 on a window of three pairs.
    SecondDifference,
}

/// A complex number as `[re, im]`.
type Complex = [f64; 2];

/// A coefficient pair `(a, b)`.
type Pair = (Complex, Complex);

/// Pair `k` of the window (`im = 0` in the planar mode).
#[inline(always)]
fn pair<const BLOCK: usize>(w: &[f64], k: usize) -> Pair {
    if BLOCK == 4 {
        let p = &w[4 * k..4 * k + 4];
        ([p[0], p[1]], [p[2], p[3]])
    } else {
        let p = &w[2 * k..2 * k + 2];
        ([p[0], 0.0], [p[1], 0.0])
    }
}

/// `out[BLOCK k ..] += (a-part, b-part)`, each `[re, im]` (the planar mode takes the real
/// parts).
#[inline(always)]
fn add_pair<const BLOCK: usize>(out: &mut [f64], k: usize, a: Complex, b: Complex) {
    if BLOCK == 4 {
        let o = &mut out[4 * k..4 * k + 4];
        o[0] += a[0];
        o[1] += a[1];
        o[2] += b[0];
        o[3] += b[1];
    } else {
        let o = &mut out[2 * k..2 * k + 2];
        o[0] += a[0];
        o[1] += b[0];
    }
}

impl ClosedForm {
    /// `part` summed over `segments` consecutive segments.
    pub fn segments(mode: Mode, part: SegmentPart, segments: usize) -> Self {
        Self {
            mode,
            shape: Shape::Segments { part, segments },
        }
    }

    /// The term of eq. 13.
    pub fn second_difference(mode: Mode) -> Self {
        Self {
            mode,
            shape: Shape::SecondDifference,
        }
    }

    /// The window's length in reals.
    pub fn window_len(&self) -> usize {
        let pairs = match self.shape {
            Shape::Segments { segments, .. } => segments + 2,
            Shape::SecondDifference => 3,
        };
        pairs * self.mode.block_size()
    }

    /// The form's quadratic part at the window `w` (no constant), and `out += scale grad`
    /// on the window when `gradient` is `Some((scale, out))`.
    #[inline]
    pub fn evaluate(&self, w: &[f64], gradient: Option<(f64, &mut [f64])>) -> f64 {
        debug_assert_eq!(w.len(), self.window_len());
        match self.mode {
            Mode::Spatial => self.evaluate_in::<4>(w, gradient),
            Mode::Planar => self.evaluate_in::<2>(w, gradient),
        }
    }

    fn evaluate_in<const BLOCK: usize>(
        &self,
        w: &[f64],
        gradient: Option<(f64, &mut [f64])>,
    ) -> f64 {
        match self.shape {
            Shape::Segments { part, segments } => segment_sum::<BLOCK>(part, segments, w, gradient),
            Shape::SecondDifference => second_difference::<BLOCK>(w, gradient),
        }
    }
}

/// Segment `s`'s three pairs (from pair `s` of the window) and their Gram-weighted sums
/// `u = W a / 120`, `v = W b / 120`.
#[inline(always)]
fn segment_pairs<const BLOCK: usize>(
    w: &[f64],
    s: usize,
) -> ([Pair; 3], [Complex; 3], [Complex; 3]) {
    let p = [
        pair::<BLOCK>(w, s),
        pair::<BLOCK>(w, s + 1),
        pair::<BLOCK>(w, s + 2),
    ];
    let (mut u, mut v) = ([[0.0; 2]; 3], [[0.0; 2]; 3]);
    for (j, row) in SEGMENT_GRAM.iter().enumerate() {
        for (k, &g) in row.iter().enumerate() {
            let (a, b) = p[k];
            u[j][0] += g * a[0];
            v[j][0] += g * b[0];
            // (The planar mode's imaginary parts are zero: not summed.)
            if BLOCK == 4 {
                u[j][1] += g * a[1];
                v[j][1] += g * b[1];
            }
        }
    }
    (p, u, v)
}

/// `Re(conj x y)`, the real dot product of two complex numbers (of the real parts alone in
/// the planar mode).
#[inline(always)]
fn dot<const BLOCK: usize>(x: Complex, y: Complex) -> f64 {
    if BLOCK == 4 {
        x[0] * y[0] + x[1] * y[1]
    } else {
        x[0] * y[0]
    }
}

/// `Im(conj y x)`: `Im(x conj y)`.
#[inline(always)]
fn cross(x: Complex, y: Complex) -> f64 {
    x[1] * y[0] - x[0] * y[1]
}

/// Pair `j`'s term of `part` in its segment's value, from the pair `(a, b)` and its sums
/// `u_j`, `v_j`.
#[inline(always)]
fn term<const BLOCK: usize>(part: SegmentPart, (a, b): Pair, u: Complex, v: Complex) -> f64 {
    match part {
        SegmentPart::Length => dot::<BLOCK>(a, u) + dot::<BLOCK>(b, v),
        SegmentPart::Displacement(0) => dot::<BLOCK>(a, u) - dot::<BLOCK>(b, v),
        // Re and Im of `u_j conj b_j`, twice (the Hopf map's `2 alpha conj beta`).
        SegmentPart::Displacement(1) => 2.0 * dot::<BLOCK>(u, b),
        _ if BLOCK == 4 => 2.0 * cross(u, b),
        _ => 0.0,
    }
}

/// The gradient of `part` on pair `j` (its `a` and `b` parts) from `c u_j` and `c v_j`,
/// `c` twice the scale.
#[inline(always)]
fn gradient_term(part: SegmentPart, u: Complex, v: Complex) -> (Complex, Complex) {
    match part {
        SegmentPart::Length => (u, v),
        SegmentPart::Displacement(0) => (u, [-v[0], -v[1]]),
        SegmentPart::Displacement(1) => (v, u),
        // `i v` and `-i u`.
        _ => ([-v[1], v[0]], [u[1], -u[0]]),
    }
}

/// `c z` for a complex `z`.
#[inline(always)]
fn scaled(c: f64, z: Complex) -> Complex {
    [c * z[0], c * z[1]]
}

/// [`Shape::Segments`]: the value, and the gradient into `gradient`'s window.
fn segment_sum<const BLOCK: usize>(
    part: SegmentPart,
    segments: usize,
    w: &[f64],
    mut gradient: Option<(f64, &mut [f64])>,
) -> f64 {
    let mut value = 0.0;
    for s in 0..segments {
        let (p, u, v) = segment_pairs::<BLOCK>(w, s);
        value += (0..3)
            .map(|j| term::<BLOCK>(part, p[j], u[j], v[j]))
            .sum::<f64>();
        if let Some((scale, out)) = gradient.as_mut() {
            let c = 2.0 * *scale;
            for j in 0..3 {
                let (ga, gb) = gradient_term(part, scaled(c, u[j]), scaled(c, v[j]));
                add_pair::<BLOCK>(out, s + j, ga, gb);
            }
        }
    }
    value
}

/// [`Shape::SecondDifference`]: `|e_a|^2 + |e_b|^2`, `e = c_0 - 2 c_1 + c_2`.
fn second_difference<const BLOCK: usize>(w: &[f64], gradient: Option<(f64, &mut [f64])>) -> f64 {
    let p = [
        pair::<BLOCK>(w, 0),
        pair::<BLOCK>(w, 1),
        pair::<BLOCK>(w, 2),
    ];
    let e = |c: fn(&Pair) -> Complex| {
        let (c0, c1, c2) = (c(&p[0]), c(&p[1]), c(&p[2]));
        [c0[0] - 2.0 * c1[0] + c2[0], c0[1] - 2.0 * c1[1] + c2[1]]
    };
    let (ea, eb) = (e(|q| q.0), e(|q| q.1));
    if let Some((scale, out)) = gradient {
        for (k, weight) in [1.0, -2.0, 1.0].into_iter().enumerate() {
            let c = 2.0 * scale * weight;
            add_pair::<BLOCK>(out, k, [c * ea[0], c * ea[1]], [c * eb[0], c * eb[1]]);
        }
    }
    ea[0] * ea[0] + ea[1] * ea[1] + eb[0] * eb[0] + eb[1] * eb[1]
}

/// The displacement over `segments` consecutive segments, every coordinate at once: its
/// coordinates (`axes`: 2 planar, 3 spatial) into `values`, and their gradients on the
/// window `w` into `gradients` (`axes` rows of the window's length, one after the other;
/// overwritten). One `u`, `v` per segment serves the three coordinates (the
/// forms one at a time compute them three times).
pub(crate) fn displacement_and_gradients(
    mode: Mode,
    segments: usize,
    w: &[f64],
    values: &mut [f64],
    gradients: &mut [f64],
) {
    match mode {
        Mode::Spatial => displacement_in::<4>(segments, w, values, gradients),
        Mode::Planar => displacement_in::<2>(segments, w, values, gradients),
    }
}

fn displacement_in<const BLOCK: usize>(
    segments: usize,
    w: &[f64],
    values: &mut [f64],
    gradients: &mut [f64],
) {
    let axes = if BLOCK == 4 { 3 } else { 2 };
    let len = w.len();
    debug_assert_eq!(len, (segments + 2) * BLOCK);
    debug_assert_eq!(gradients.len(), axes * len);
    gradients.fill(0.0);
    values[..axes].fill(0.0);
    for s in 0..segments {
        let (p, u, v) = segment_pairs::<BLOCK>(w, s);
        for (axis, (value, rows)) in values
            .iter_mut()
            .zip(gradients.chunks_exact_mut(len))
            .enumerate()
        {
            let part = SegmentPart::Displacement(axis);
            for j in 0..3 {
                *value += term::<BLOCK>(part, p[j], u[j], v[j]);
                let (ga, gb) = gradient_term(part, scaled(2.0, u[j]), scaled(2.0, v[j]));
                add_pair::<BLOCK>(rows, s + j, ga, gb);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constraints::test_support::{layouts, random_x};
    use crate::constraints::{bending_energy, displacement_between_knots, segment_length};
    use crate::quadratic::LocalQuadratic;

    /// Value and full-length gradient of `form` at `x`.
    fn evaluate(form: &LocalQuadratic, x: &[f64]) -> (f64, Vec<f64>) {
        let mut gradient = vec![0.0; x.len()];
        form.add_gradient(x, 1.0, &mut gradient);
        (form.value(x), gradient)
    }

    /// The closed form against the form's own nonzeros, at several random points.
    fn assert_agrees(form: &LocalQuadratic, x: &[f64], what: &str) {
        let (value, gradient) = evaluate(form, x);
        let (expected, expected_gradient) = evaluate(&form.without_closed_form(), x);
        let scale = 1.0 + expected.abs();
        assert!(
            (value - expected).abs() <= 1e-13 * scale,
            "{what}: {value} vs {expected}"
        );
        for (i, (g, e)) in gradient.iter().zip(&expected_gradient).enumerate() {
            assert!(
                (g - e).abs() <= 1e-13 * (1.0 + e.abs()),
                "{what}, d/dx_{i}: {g} vs {e}"
            );
        }
        assert!(
            expected_gradient.iter().any(|&g| g.abs() > 0.1),
            "{what}: a gradient that could be wrong"
        );
    }

    #[test]
    fn closed_forms_agree_with_the_forms_nonzeros() {
        for (n, layout) in layouts().into_iter().enumerate() {
            let axes = if layout.mode == Mode::Planar { 2 } else { 3 };
            for seed in 0..4 {
                let x = random_x(layout, 900 + 10 * n as u64 + seed);
                for i in 1..=layout.num_segments {
                    assert_agrees(&segment_length(layout, i), &x, "length");
                    assert_agrees(&bending_energy(layout, i), &x, "energy");
                }
                // Single segments and runs of them.
                for (from, to) in [(0, 1), (0, layout.num_segments), (1, layout.num_segments)] {
                    if from >= to {
                        continue;
                    }
                    let forms = displacement_between_knots(layout, from, to);
                    for (axis, form) in forms.iter().enumerate().take(axes) {
                        assert_agrees(form, &x, &format!("displacement {from}..{to} axis {axis}"));
                    }
                }
            }
        }
    }

    #[test]
    fn all_coordinates_at_once_agree_with_each_form() {
        for (n, layout) in layouts().into_iter().enumerate() {
            let axes = if layout.mode == Mode::Planar { 2 } else { 3 };
            let x = random_x(layout, 950 + n as u64);
            let (from, to) = (0, layout.num_segments);
            let forms = displacement_between_knots(layout, from, to);
            let (start, len) = (forms[0].offset(), forms[0].len());
            let mut values = [f64::NAN; 3];
            // Stale entries the kernel must overwrite.
            let mut gradients = vec![7.0; axes * len];
            displacement_and_gradients(
                layout.mode,
                to - from,
                &x[start..start + len],
                &mut values[..axes],
                &mut gradients,
            );
            for axis in 0..axes {
                let general = forms[axis].without_closed_form();
                let (expected, expected_gradient) = evaluate(&general, &x);
                assert!((values[axis] - expected).abs() <= 1e-13 * (1.0 + expected.abs()));
                let row = &gradients[axis * len..(axis + 1) * len];
                for (g, e) in row.iter().zip(&expected_gradient[start..start + len]) {
                    assert!(
                        (g - e).abs() <= 1e-13 * (1.0 + e.abs()),
                        "axis {axis}: {g} vs {e}"
                    );
                }
            }
        }
    }
}
