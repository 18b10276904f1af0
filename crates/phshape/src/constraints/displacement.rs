//! Segment displacement (eqs. 7 and 8, corrected):
//! `Delta p_i = integral_0^1 h(alpha_i, beta_i) dt`, and its sums over runs of segments.

use super::{add_im_product, add_re_product, ClosedForm, SegmentPart, Window, BERNSTEIN2_GRAM};
use crate::layout::{Component, Layout, Mode};
use crate::quadratic::LocalQuadratic;

fn add_segment(window: &Window, segment: usize, forms: &mut [LocalQuadratic; 3]) {
    let alpha = window.control_values(segment, Component::A);
    let beta = window.control_values(segment, Component::B);
    for (j, row) in BERNSTEIN2_GRAM.iter().enumerate() {
        for (k, g) in row.iter().enumerate() {
            // Delta x: |alpha|^2 - |beta|^2; Delta y + i Delta z: 2 alpha conj(beta).
            add_re_product(&mut forms[0], *g, &alpha[j], &alpha[k]);
            add_re_product(&mut forms[0], -*g, &beta[j], &beta[k]);
            add_re_product(&mut forms[1], 2.0 * g, &alpha[j], &beta[k]);
            add_im_product(&mut forms[2], 2.0 * g, &alpha[j], &beta[k]);
        }
    }
}

/// `(Delta x_i, Delta y_i, Delta z_i)` of segment `i` (`1..=N`). In the planar mode the z
/// form is identically zero.
pub fn segment_displacement(layout: Layout, segment: usize) -> [LocalQuadratic; 3] {
    displacement_between_knots(layout, segment - 1, segment)
}

/// `p_to - p_from` for knots `from < to` (`0..=N`): the sum of the displacements of the
/// segments `from + 1 ..= to`, the equation that ties two seen knots with unseen knots
/// between them.
///
/// # Panics
/// If `from >= to` or `to > N`.
pub fn displacement_between_knots(layout: Layout, from: usize, to: usize) -> [LocalQuadratic; 3] {
    assert!(
        from < to && to <= layout.num_segments,
        "knots {from}..{to} out of order or range"
    );
    let window = Window::new(layout, from, to - from + 2);
    let mut forms = [window.zero_form(), window.zero_form(), window.zero_form()];
    for segment in from + 1..=to {
        add_segment(&window, segment, &mut forms);
    }
    if layout.mode == Mode::Planar {
        debug_assert!(forms[2].is_affine());
    }
    set_closed_forms(layout, to - from, &mut forms);
    forms
}

/// Gives the three displacement forms over `segments` segments their closed forms.
pub(crate) fn set_closed_forms(layout: Layout, segments: usize, forms: &mut [LocalQuadratic; 3]) {
    for (axis, form) in forms.iter_mut().enumerate() {
        let part = SegmentPart::Displacement(axis);
        form.set_closed_form(ClosedForm::segments(layout.mode, part, segments));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constraints::test_support::{layouts, random_x};
    use crate::quadrature::GaussLegendre;
    use crate::spline::PhSpline;
    use nalgebra::Vector3;

    #[test]
    fn matches_quadrature_of_the_hodograph() {
        let rule = GaussLegendre::new(6);
        for (n, layout) in layouts().into_iter().enumerate() {
            let x = random_x(layout, 200 + n as u64);
            let (a, b) = layout.coefficients(&x, 1.0);
            let spline = PhSpline::from_coefficients(a, b, Vector3::zeros());
            for i in 1..=layout.num_segments {
                let segment = &spline.segments()[i - 1];
                let quadrature = rule.integrate_vector(0.0, 1.0, |t| segment.hodograph(t));
                let forms = segment_displacement(layout, i);
                let closed =
                    Vector3::new(forms[0].value(&x), forms[1].value(&x), forms[2].value(&x));
                assert!(
                    (closed - quadrature).norm() <= 1e-12 * quadrature.norm().max(1.0),
                    "{closed:?} vs {quadrature:?}"
                );
            }
        }
    }

    #[test]
    fn sums_over_runs_of_segments() {
        for layout in layouts().into_iter().filter(|l| l.num_segments >= 3) {
            let x = random_x(layout, 300);
            let (a, b) = layout.coefficients(&x, 1.0);
            let spline = PhSpline::from_coefficients(a, b, Vector3::zeros());
            let forms = displacement_between_knots(layout, 1, 4);
            let closed = Vector3::new(forms[0].value(&x), forms[1].value(&x), forms[2].value(&x));
            let exact = spline.knot_position_mm(4) - spline.knot_position_mm(1);
            assert!((closed - exact).norm() <= 1e-12 * exact.norm());
        }
    }
}
