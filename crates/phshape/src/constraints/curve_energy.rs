//! The parametric bending energy of the curve itself, `integral_0^1 |r''(t)|^2 dt` per
//! segment, as a sum of squares of quadratic forms.
//!
//! `r'(t) = h(alpha(t), beta(t))`, so
//!
//! ```text
//! x''       = 2 Re(alpha' conj alpha) - 2 Re(beta' conj beta)
//! y'' + iz'' = 2 (alpha' conj beta + alpha conj beta')
//! ```
//!
//! each a quadratic form in the coefficients at any fixed `t`. `r''` is a cubic in `t`, so its
//! squared norm (degree 6) is integrated exactly by 4-point Gauss-Legendre:
//! `integral |r''|^2 = sum_q w_q (x''(t_q)^2 + y''(t_q)^2 + z''(t_q)^2)`. Unlike eq. 13 it is an
//! energy of the curve, not of its coefficients: it does not change under the sign branches of
//! the Hopf form, and with the parametric speed near the segment length it is `l^4` times
//! `integral kappa^2` plus a penalty on speed variation.

use super::{add_im_product, add_re_product, Window};
use crate::layout::Layout;
use crate::quadratic::LocalQuadratic;
use crate::quadrature::GaussLegendre;

/// The terms of segment `i` (`1..=N`): `(form, weight)` pairs with
/// `integral_0^1 |r''|^2 dt = sum weight * form(x)^2`.
pub fn curve_energy_terms(layout: Layout, segment: usize) -> Vec<(LocalQuadratic, f64)> {
    let window = Window::new(layout, segment - 1, 3);
    let rule = GaussLegendre::new(4);
    let mut terms = Vec::with_capacity(12);
    for (t, w) in rule.nodes_and_weights(0.0, 1.0) {
        let (a, da, b, db) = window.hopf_values_at(segment, t);
        let mut x = window.zero_form();
        add_re_product(&mut x, 2.0, &da, &a);
        add_re_product(&mut x, -2.0, &db, &b);
        let mut y = window.zero_form();
        add_re_product(&mut y, 2.0, &da, &b);
        add_re_product(&mut y, 2.0, &a, &db);
        let mut z = window.zero_form();
        add_im_product(&mut z, 2.0, &da, &b);
        add_im_product(&mut z, 2.0, &a, &db);
        terms.extend([x, y, z].into_iter().map(|f| (f, w)));
    }
    terms
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constraints::test_support::{layouts, random_x};
    use crate::spline::PhSpline;
    use nalgebra::Vector3;

    #[test]
    fn matches_quadrature_of_the_second_derivative() {
        let rule = GaussLegendre::new(12);
        for (n, layout) in layouts().into_iter().enumerate() {
            let x = random_x(layout, 700 + n as u64);
            let (a, b) = layout.coefficients(&x, 1.0);
            let spline = PhSpline::from_coefficients(a, b, Vector3::zeros());
            for i in 1..=layout.num_segments {
                let segment = &spline.segments()[i - 1];
                let reference =
                    rule.integrate(0.0, 1.0, |t| segment.second_derivative(t).norm_squared());
                let closed: f64 = curve_energy_terms(layout, i)
                    .iter()
                    .map(|(f, w)| w * f.value(&x).powi(2))
                    .sum();
                assert!(
                    (closed - reference).abs() <= 1e-12 * reference.max(1.0),
                    "{closed} vs {reference}"
                );
            }
        }
    }
}
