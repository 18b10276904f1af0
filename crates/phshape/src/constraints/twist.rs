//! The twist between neighbouring coefficient pairs, the form the noise-aware estimate's
//! twist prior squares ([`crate::NoiseModel::twist_weight`]):
//! `tau_k = Im(conj(a_k) a_{k+1} + conj(b_k) b_{k+1})` for `k = 0..=N`.
//!
//! Turning one pair `(a_k, b_k)` by a phase `e^{i phi_k}` leaves its own Hopf image alone,
//! and a whole spline turned by one phase is the gauge (method section 3.2). A *ramp*
//! `phi_k = k omega` is nearly a gauge too: on a fine chain neighbouring pairs are nearly
//! equal, so it changes the curve only to second order in `omega` and eq. 13 (second
//! differences) only to fourth. The coefficients of a noisy estimate then carry a phase
//! field that the data decide through those weak terms: from one noisy frame's solution to
//! the next it moved by up to 2.3 radians, and the solver spent most of its iterations
//! turning the pairs after the shape had settled (`docs/performance-history.md`, stop 28). For pairs of norm `r`,
//! `tau_k = r^2 sin(phi_{k+1} - phi_k)` to first order: its square pins the ramp at first
//! order, and it vanishes on real coefficients (every planar curve), so it leaves a planar
//! shape's estimate alone.

use super::Window;
use crate::layout::{Component, Layout};
use crate::quadratic::LocalQuadratic;
use crate::solver::SymmetricSink;

/// The twist prior `(weight / 2) sum_{k=0..N} tau_k(x)^2` of a spatial layout, in closed form:
/// on the window `(v, w)` of pairs `k` and `k + 1` (each `(Re a, Im a, Re b, Im b)`),
/// `tau_k = v_0 w_1 - v_1 w_0 + v_2 w_3 - v_3 w_2` (the form [`pair_twist`] builds), its
/// gradient `(w_1, -w_0, w_3, -w_2, -v_1, v_0, -v_3, v_2)`, and its constant Hessian `T`,
/// `+-1` at `(v_0, w_1)`, `(v_1, w_0)`, `(v_2, w_3)`, `(v_3, w_2)`. The prior's Hessian is
/// `weight sum_k (grad tau_k grad tau_k^T + tau_k T)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct TwistPrior {
    /// The weight of the sum (`mu N` of [`crate::NoiseModel::twist_weight`]).
    weight: f64,
    /// Coefficient pairs, `N + 2`.
    pairs: usize,
}

impl TwistPrior {
    /// The prior of a spatial layout (`None` for the planar model, whose coefficients are
    /// real) with `weight`.
    pub fn new(layout: Layout, weight: f64) -> Option<Self> {
        (layout.mode == crate::layout::Mode::Spatial).then_some(Self {
            weight,
            pairs: layout.num_coefficients(),
        })
    }

    /// `(offset, tau_k, grad tau_k)` of every pair with the next.
    fn terms<'a>(&self, x: &'a [f64]) -> impl Iterator<Item = (usize, f64, [f64; 8])> + 'a {
        (0..self.pairs - 1).map(move |k| {
            let base = 4 * k;
            let (v, w) = (&x[base..base + 4], &x[base + 4..base + 8]);
            let tau = v[0] * w[1] - v[1] * w[0] + v[2] * w[3] - v[3] * w[2];
            let gradient = [w[1], -w[0], w[3], -w[2], -v[1], v[0], -v[3], v[2]];
            (base, tau, gradient)
        })
    }

    /// The prior's value at `x`.
    pub fn value(&self, x: &[f64]) -> f64 {
        0.5 * self.weight * self.terms(x).map(|(_, tau, _)| tau * tau).sum::<f64>()
    }

    /// Adds the prior's gradient at `x` to `gradient`.
    pub fn add_gradient(&self, x: &[f64], gradient: &mut [f64]) {
        for (base, tau, g) in self.terms(x) {
            for (out, g) in gradient[base..base + 8].iter_mut().zip(g) {
                *out += self.weight * tau * g;
            }
        }
    }

    /// Adds the prior's Gauss-Newton Hessian `weight sum_k grad tau_k grad tau_k^T` to
    /// `sink`, and with `curvature` the forms' own term `weight sum_k tau_k T`.
    pub fn add_hessian(&self, x: &[f64], sink: &mut impl SymmetricSink, curvature: bool) {
        for (base, tau, g) in self.terms(x) {
            for i in 0..8 {
                sink.add_entry(base + i, base + i, self.weight * g[i] * g[i]);
                for j in 0..i {
                    sink.add_pair(base + i, base + j, self.weight * g[i] * g[j]);
                }
            }
            if curvature {
                let t = self.weight * tau;
                for (i, j, sign) in [(5, 0, 1.0), (4, 1, -1.0), (7, 2, 1.0), (6, 3, -1.0)] {
                    sink.add_pair(base + i, base + j, sign * t);
                }
            }
        }
    }
}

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

    /// The first test layout of `mode`.
    fn layout_of(mode: Mode) -> Layout {
        layouts()
            .into_iter()
            .find(|l| l.mode == mode)
            .expect("a test layout of each mode")
    }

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

    /// The closed form's value, gradient and Hessian are those of the squared forms.
    #[test]
    fn the_closed_form_prior_matches_its_squared_forms() {
        use crate::solver::SymmetricBand;
        let layout = layout_of(Mode::Spatial);
        let n = layout.num_variables();
        let x = random_x(layout, 31);
        let weight = 2.7;
        let prior = TwistPrior::new(layout, weight).expect("spatial");
        let forms: Vec<LocalQuadratic> = (0..=layout.num_segments)
            .map(|k| pair_twist(layout, k))
            .collect();
        let value: f64 = forms
            .iter()
            .map(|q| 0.5 * weight * q.value(&x).powi(2))
            .sum();
        assert!((prior.value(&x) - value).abs() < 1e-12 * value.max(1.0));
        let (mut closed, mut expected) = (vec![0.0; n], vec![0.0; n]);
        prior.add_gradient(&x, &mut closed);
        for q in &forms {
            q.add_gradient(&x, weight * q.value(&x), &mut expected);
        }
        for (c, e) in closed.iter().zip(&expected) {
            assert!((c - e).abs() < 1e-12, "{c} vs {e}");
        }
        for curvature in [false, true] {
            let mut closed = SymmetricBand::zeros(n, 7);
            let mut expected = SymmetricBand::zeros(n, 7);
            prior.add_hessian(&x, &mut closed, curvature);
            for q in &forms {
                q.add_gradient_outer_product(&x, weight, &mut expected);
                if curvature {
                    q.add_hessian(weight * q.value(&x), &mut expected);
                }
            }
            for (c, e) in closed.values().iter().zip(expected.values()) {
                assert!((c - e).abs() < 1e-12, "{c} vs {e}");
            }
        }
        let planar = layout_of(Mode::Planar);
        assert!(
            TwistPrior::new(planar, weight).is_none(),
            "real coefficients have no twist"
        );
    }

    #[test]
    fn is_invariant_under_the_gauge_and_turns_with_a_ramp() {
        let layout = layout_of(Mode::Spatial);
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
