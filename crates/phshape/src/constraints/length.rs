//! Segment arc length (eq. 11): `L_i = integral_0^1 |alpha_i|^2 + |beta_i|^2 dt`, exact.

use super::{add_re_product, ClosedForm, SegmentPart, Window, BERNSTEIN2_GRAM};
use crate::layout::{Component, Layout};
use crate::quadratic::LocalQuadratic;

/// The arc length `L_i` of segment `i` (`1..=N`) as a quadratic form: the closed form of
/// eq. 11, which is `Delta x_i` of eq. 7 with every minus turned into a plus.
pub fn segment_length(layout: Layout, segment: usize) -> LocalQuadratic {
    let window = Window::new(layout, segment - 1, 3);
    let mut form = window.zero_form();
    for component in [Component::A, Component::B] {
        let c = window.control_values(segment, component);
        for (j, row) in BERNSTEIN2_GRAM.iter().enumerate() {
            for (k, g) in row.iter().enumerate() {
                add_re_product(&mut form, *g, &c[j], &c[k]);
            }
        }
    }
    form.set_closed_form(ClosedForm::segments(layout.mode, SegmentPart::Length, 1));
    form
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constraints::test_support::{layouts, random_x};
    use crate::spline::PhSpline;
    use nalgebra::Vector3;

    #[test]
    fn matches_the_exact_length_of_the_spline() {
        for (n, layout) in layouts().into_iter().enumerate() {
            let x = random_x(layout, 100 + n as u64);
            let (a, b) = layout.coefficients(&x, 1.0);
            let spline = PhSpline::from_coefficients(a, b, Vector3::zeros());
            for i in 1..=layout.num_segments {
                let form = segment_length(layout, i);
                let exact = spline.segments()[i - 1].length();
                assert!((form.value(&x) - exact).abs() <= 1e-13 * exact);
            }
        }
    }
}
