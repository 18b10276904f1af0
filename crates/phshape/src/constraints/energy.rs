//! The bending energy of eq. 13, a discrete energy of the coefficients:
//! `f = sum_i |a_{i-1} - 2 a_i + a_{i+1}|^2 + |b_{i-1} - 2 b_i + b_{i+1}|^2`.

use super::{add_re_product, ClosedForm, Window};
use crate::layout::{Component, Layout};
use crate::quadratic::LocalQuadratic;
use nalgebra::Complex;

/// The term of segment `i` (`1..=N`) of eq. 13.
pub fn bending_energy(layout: Layout, segment: usize) -> LocalQuadratic {
    let window = Window::new(layout, segment - 1, 3);
    let mut form = window.zero_form();
    for component in [Component::A, Component::B] {
        let second_difference = window
            .coefficient(segment - 1, component)
            .plus(
                Complex::new(-2.0, 0.0),
                &window.coefficient(segment, component),
            )
            .plus(
                Complex::new(1.0, 0.0),
                &window.coefficient(segment + 1, component),
            );
        add_re_product(&mut form, 1.0, &second_difference, &second_difference);
    }
    form.set_closed_form(ClosedForm::second_difference(layout.mode));
    form
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constraints::test_support::{layouts, random_x};

    #[test]
    fn matches_eq_13() {
        for (n, layout) in layouts().into_iter().enumerate() {
            let x = random_x(layout, 600 + n as u64);
            let (a, b) = layout.coefficients(&x, 1.0);
            for i in 1..=layout.num_segments {
                let expected = (a[i - 1] - a[i] * 2.0 + a[i + 1]).norm_sqr()
                    + (b[i - 1] - b[i] * 2.0 + b[i + 1]).norm_sqr();
                assert!((bending_energy(layout, i).value(&x) - expected).abs() < 1e-12);
            }
        }
    }
}
