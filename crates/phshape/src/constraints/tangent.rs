//! Knot tangents: the hodograph at a knot, and the direction form of method section 3.1.
//!
//! At knot `k` (`0..=N`) the Hopf values are `alpha = (a_k + a_{k+1})/2`,
//! `beta = (b_k + b_{k+1})/2` (the start of segment `k + 1`, or the end of segment `N`).
//! An IMU measures the direction `t` of `h(alpha, beta)`, not the parametric speed. With a
//! unit Hopf preimage `(A, B)` of `t`, `h(alpha, beta)` points along `t` exactly when
//! `(alpha, beta)` is a complex multiple of `(A, B)`, i.e.
//!
//! ```text
//! B alpha - A beta = 0        (one complex linear equation; one real one in the planar mode)
//! ```
//!
//! Writing `(alpha, beta) = lambda (A, B) + mu (-conj B, conj A)` (an orthonormal basis of
//! `C^2`) gives `B alpha - A beta = -mu` and `tan(theta/2) = |mu| / |lambda|`, so
//! `|B alpha - A beta| = sqrt(sigma) sin(theta / 2)` exactly, with `theta` the angle between
//! the curve's tangent and `t` and `sigma` the parametric speed at the knot.

use super::{add_im_product, add_re_product, ComplexLinear, Window};
use crate::hopf::hopf_preimage;
use crate::layout::{Component, Layout, Mode};
use crate::quadratic::LocalQuadratic;
use nalgebra::{Complex, Vector3};

fn knot_values(window: &Window, knot: usize) -> (ComplexLinear, ComplexLinear) {
    let half = Complex::new(0.5, 0.0);
    let value = |c| {
        window
            .coefficient(knot, c)
            .scaled(half)
            .plus(half, &window.coefficient(knot + 1, c))
    };
    (value(Component::A), value(Component::B))
}

/// The direction constraint `B alpha - A beta = 0` at knot `k` for the measured direction
/// `tangent`: its real and imaginary parts (spatial) or its real part (planar; the imaginary
/// part vanishes identically there). `None` for a zero or non-finite direction.
///
/// In the planar mode the tangent's z component must be zero for the form to be exact; the
/// caller checks that.
///
/// Built from `direction_coefficients` (the general complex-linear algebra of the other
/// forms allocated a dozen vectors per knot, 4 % of a cold N = 3 solve); the tests check the
/// two against each other.
pub fn knot_direction(
    layout: Layout,
    knot: usize,
    tangent: &Vector3<f64>,
) -> Option<Vec<LocalQuadratic>> {
    let window = Window::new(layout, knot, 2);
    let parts: &[bool] = match layout.mode {
        Mode::Spatial => &[false, true],
        Mode::Planar => &[false],
    };
    parts
        .iter()
        .map(|&imaginary| {
            let (values, len) = direction_coefficients(layout.mode, tangent, imaginary)?;
            let mut form = window.zero_form();
            debug_assert_eq!(len, form.len());
            form.add_linear(1.0, &values[..len]);
            Some(form)
        })
        .collect()
}

/// The linear part of one part of the direction form at a knot, for the measured direction
/// `tangent`, on its window (coefficient pairs `k` and `k + 1`: 8 unknowns spatial, 4
/// planar), without allocating: what [`knot_direction`] builds, for updating a form in place
/// when a new frame arrives. `None` for a zero or non-finite direction.
///
/// With `(A, B)` the Hopf preimage and `alpha = (a_k + a_{k+1}) / 2` (likewise `beta`), the
/// real part of `B alpha - A beta` has, per pair, coefficients `(B_r, -B_i, -A_r, A_i) / 2` on
/// `(Re a, Im a, Re b, Im b)` and the imaginary part `(B_i, B_r, -A_i, -A_r) / 2`; the planar
/// mode keeps `(B_r, -A_r) / 2` on `(a, b)`.
pub(crate) fn direction_coefficients(
    mode: Mode,
    tangent: &Vector3<f64>,
    imaginary: bool,
) -> Option<([f64; 8], usize)> {
    let (a, b) = hopf_preimage(tangent)?;
    let mut out = [0.0; 8];
    let block: [f64; 4] = if imaginary {
        [b.im, b.re, -a.im, -a.re]
    } else {
        [b.re, -b.im, -a.re, a.im]
    };
    let len = match mode {
        Mode::Spatial => {
            for pair in 0..2 {
                for (o, v) in out[4 * pair..4 * pair + 4].iter_mut().zip(block) {
                    *o = 0.5 * v;
                }
            }
            8
        }
        Mode::Planar => {
            for pair in 0..2 {
                out[2 * pair] = 0.5 * block[0];
                out[2 * pair + 1] = 0.5 * block[2];
            }
            4
        }
    };
    Some((out, len))
}

/// The hodograph `r'` at knot `k` as three quadratic forms (the paper's `h_k` of eq. 15).
pub fn knot_hodograph(layout: Layout, knot: usize) -> [LocalQuadratic; 3] {
    let window = Window::new(layout, knot, 2);
    let (alpha, beta) = knot_values(&window, knot);
    let mut forms = [window.zero_form(), window.zero_form(), window.zero_form()];
    add_re_product(&mut forms[0], 1.0, &alpha, &alpha);
    add_re_product(&mut forms[0], -1.0, &beta, &beta);
    add_re_product(&mut forms[1], 2.0, &alpha, &beta);
    add_im_product(&mut forms[2], 2.0, &alpha, &beta);
    forms
}

#[cfg(test)]
mod tests {
    use super::super::add_part;
    use super::*;

    /// `B alpha - A beta` by the complex-linear algebra of the other forms: its real and
    /// imaginary parts (the reference for [`knot_direction`]).
    fn reference_direction(layout: Layout, knot: usize, tangent: &Vector3<f64>) -> ComplexLinear {
        let (big_a, big_b) = hopf_preimage(tangent).unwrap();
        let window = Window::new(layout, knot, 2);
        let (alpha, beta) = knot_values(&window, knot);
        alpha.scaled(big_b).plus(-big_a, &beta)
    }

    /// The direction forms are the real and imaginary parts of `B alpha - A beta` built by
    /// the general algebra, and a form's linear part is what `direction_coefficients` (the
    /// in-place update of a tracked frame) writes.
    #[test]
    fn the_in_place_coefficients_are_the_direction_forms() {
        use crate::constraints::test_support::{layouts, random_x};
        for layout in layouts() {
            let x = random_x(layout, 41);
            let tangent = Vector3::new(
                0.3,
                -0.8,
                if layout.mode == Mode::Planar {
                    0.0
                } else {
                    0.5
                },
            );
            for knot in 0..=layout.num_segments {
                let forms = knot_direction(layout, knot, &tangent).unwrap();
                let residual = reference_direction(layout, knot, &tangent);
                let parts = if layout.mode == Mode::Planar { 1 } else { 2 };
                assert_eq!(forms.len(), parts);
                for (part, form) in forms.iter().enumerate() {
                    let mut reference = Window::new(layout, knot, 2).zero_form();
                    add_part(&mut reference, 1.0, &residual, part == 1);
                    assert_eq!(form.offset(), reference.offset());
                    assert!(
                        (form.value(&x) - reference.value(&x)).abs() < 1e-14,
                        "{layout:?} knot {knot} part {part}"
                    );
                    let (c, len) =
                        direction_coefficients(layout.mode, &tangent, part == 1).unwrap();
                    assert_eq!(len, form.len());
                    let value: f64 = (0..len).map(|i| c[i] * x[form.offset() + i]).sum();
                    assert!(
                        (value - form.value(&x)).abs() < 1e-14,
                        "{layout:?} knot {knot}"
                    );
                }
            }
        }
    }
    use crate::constraints::test_support::{layouts, random_x};
    use crate::spline::PhSpline;

    #[test]
    fn knot_hodograph_matches_the_spline() {
        for (n, layout) in layouts().into_iter().enumerate() {
            let x = random_x(layout, 400 + n as u64);
            let (a, b) = layout.coefficients(&x, 1.0);
            let spline = PhSpline::from_coefficients(a, b, Vector3::zeros());
            for k in 0..=layout.num_segments {
                let forms = knot_hodograph(layout, k);
                let closed =
                    Vector3::new(forms[0].value(&x), forms[1].value(&x), forms[2].value(&x));
                let exact = if k == 0 {
                    spline.segments()[0].hodograph(0.0)
                } else {
                    spline.segments()[k - 1].hodograph(1.0)
                };
                assert!((closed - exact).norm() <= 1e-13 * exact.norm().max(1.0));
            }
        }
    }

    #[test]
    fn direction_residual_is_sqrt_speed_times_sine_of_half_the_angle() {
        for (n, layout) in layouts().into_iter().enumerate() {
            let x = random_x(layout, 500 + n as u64);
            for k in 0..=layout.num_segments {
                let h = knot_hodograph(layout, k);
                let hodograph = Vector3::new(h[0].value(&x), h[1].value(&x), h[2].value(&x));
                let measured = match layout.mode {
                    Mode::Spatial => Vector3::new(0.3, -0.5, 0.8),
                    Mode::Planar => Vector3::new(-0.6, 0.8, 0.0),
                };
                let forms = knot_direction(layout, k, &measured).unwrap();
                let residual: f64 = forms
                    .iter()
                    .map(|f| f.value(&x).powi(2))
                    .sum::<f64>()
                    .sqrt();
                let angle = hodograph.angle(&measured);
                let expected = hodograph.norm().sqrt() * (angle / 2.0).sin();
                assert!(
                    (residual - expected).abs() < 1e-12,
                    "{residual} vs {expected}"
                );
                // Zero along the curve's own tangent.
                let own = knot_direction(layout, k, &hodograph).unwrap();
                assert!(own.iter().all(|f| f.value(&x).abs() < 1e-12));
            }
        }
    }
}
