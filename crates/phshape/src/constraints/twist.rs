//! The twist between neighbouring coefficient pairs, the form the noise-aware estimate's
//! twist prior squares ([`crate::NoiseModel::twist_weight`]):
//! `tau_k = Im(conj(a_k) a_{k+1} + conj(b_k) b_{k+1})` for `k = 0..=N`.
//!
//! Turning one pair `(a_k, b_k)` by a phase `e^{i phi_k}` leaves its own Hopf image alone,
//! and a whole spline turned by one phase is the gauge (method section 3.2). A *ramp*
//! `phi_k = k omega` is nearly a gauge too: on a fine chain neighbouring pairs are nearly
//! equal, so it changes the curve only to second order in `omega` and eq. 13 (second
//! differences) only to fourth. The coefficients of a noisy estimate then carry a phase
//! field that the data decide through those weak terms: between two noisy frames it moved by
//! up to 3 radians, and the solver spent most of its iterations turning the pairs after the
//! shape had settled (`docs/performance-history.md`, stop 28). For pairs of norm `r`,
//! `tau_k = r^2 sin(phi_{k+1} - phi_k)` to first order: its square pins the ramp at first
//! order, and it vanishes on real coefficients (every planar curve), so it leaves a planar
//! shape's estimate alone.

use super::Window;
use crate::layout::{Component, Layout};
use crate::quadratic::LocalQuadratic;

/// `tau_k` of pairs `k` and `k + 1` (`k = 0..=N`), on their window.
///
/// # Panics
/// If `k + 1` is not a coefficient pair of `layout`.
pub fn pair_twist(layout: Layout, k: usize) -> LocalQuadratic {
    assert!(
        k + 1 < layout.num_coefficients(),
        "pair {k} has no successor"
    );
    let window = Window::new(layout, k, 2);
    let mut form = window.zero_form();
    for component in [Component::A, Component::B] {
        // Im(c_{k+1} conj c_k) = Im(conj(c_k) c_{k+1}).
        super::add_im_product(
            &mut form,
            1.0,
            &window.coefficient(k + 1, component),
            &window.coefficient(k, component),
        );
    }
    form
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constraints::test_support::{layouts, random_x};
    use crate::layout::Mode;
    use nalgebra::Complex;

    #[test]
    fn matches_the_imaginary_part_of_the_pairs_hermitian_product() {
        for (n, layout) in layouts().into_iter().enumerate() {
            let x = random_x(layout, 900 + n as u64);
            let (a, b) = layout.coefficients(&x, 1.0);
            for k in 0..=layout.num_segments {
                let expected = (a[k].conj() * a[k + 1] + b[k].conj() * b[k + 1]).im;
                let value = pair_twist(layout, k).value(&x);
                assert!(
                    (value - expected).abs() < 1e-12,
                    "k = {k}: {value} vs {expected}"
                );
                if layout.mode == Mode::Planar {
                    assert_eq!(value, 0.0);
                }
            }
        }
    }

    #[test]
    fn is_invariant_under_the_gauge_and_turns_with_a_ramp() {
        let layout = layouts()
            .into_iter()
            .find(|l| l.mode == Mode::Spatial)
            .expect("a spatial layout");
        let x = random_x(layout, 77);
        let turned = |phase: &dyn Fn(usize) -> f64| {
            let mut y = x.clone();
            for k in 0..layout.num_coefficients() {
                let (a, b) = layout.coefficient(&x, k);
                let e = Complex::from_polar(1.0, phase(k));
                layout.set_coefficient(&mut y, k, a * e, b * e);
            }
            y
        };
        let gauge = turned(&|_| 0.9);
        let ramp = turned(&|k| 0.3 * k as f64);
        let (a, b) = layout.coefficients(&x, 1.0);
        for k in 0..=layout.num_segments {
            let form = pair_twist(layout, k);
            assert!((form.value(&gauge) - form.value(&x)).abs() < 1e-12);
            // A ramp turns each Hermitian product by the ramp's step.
            let product = a[k].conj() * a[k + 1] + b[k].conj() * b[k + 1];
            let expected = (product * Complex::from_polar(1.0, 0.3)).im;
            assert!((form.value(&ramp) - expected).abs() < 1e-12);
        }
    }
}
