//! The cost and constraint terms of the reconstruction as quadratic forms of the coefficient
//! vector, one kind per file.
//!
//! Every quantity of the PH model is a quadratic (or linear) form in the real unknowns: the
//! segment displacement and length (integrals of products of the quadratic control values),
//! the direction form of a knot tangent (linear), and the bending energy of eq. 13. They are
//! built here once per problem from complex linear functionals of the coefficients.

mod closed_form;
mod curve_energy;
mod displacement;
mod elastic_energy;
mod energy;
mod length;
mod tangent;
mod twist;

pub(crate) use closed_form::{displacement_and_gradients, ClosedForm, SegmentPart};
pub use curve_energy::curve_energy_terms;
pub(crate) use displacement::set_closed_forms;
pub use displacement::{displacement_between_knots, segment_displacement};
pub use elastic_energy::{elastic_energy_nodes, ElasticNode, ELASTIC_NODES};
pub use energy::bending_energy;
pub use length::segment_length;
pub(crate) use tangent::direction_coefficients;
pub use tangent::{knot_direction, knot_hodograph};
pub use twist::pair_twist;
pub(crate) use twist::TwistPrior;

use crate::layout::{Component, Layout};
use crate::quadratic::LocalQuadratic;
use nalgebra::Complex;

/// `integral_0^1 B_j B_k dt` for the quadratic Bernstein basis: the Gram matrix that turns
/// products of quadratic control values into the segment integrals of eqs. 7, 8 and 11.
pub(crate) const BERNSTEIN2_GRAM: [[f64; 3]; 3] = [
    [6.0 / 30.0, 3.0 / 30.0, 1.0 / 30.0],
    [3.0 / 30.0, 4.0 / 30.0, 3.0 / 30.0],
    [1.0 / 30.0, 3.0 / 30.0, 6.0 / 30.0],
];

/// A run of consecutive coefficient pairs `first..first + count` and the window of `x`
/// they occupy.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Window {
    layout: Layout,
    first: usize,
    count: usize,
}

/// A complex-valued linear functional of the window's real unknowns,
/// `u(w) = re . w + i im . w`.
#[derive(Clone, Debug)]
pub(crate) struct ComplexLinear {
    re: Vec<f64>,
    im: Vec<f64>,
}

impl ComplexLinear {
    /// `self + scale * other`, with a complex `scale`.
    pub fn plus(mut self, scale: Complex<f64>, other: &ComplexLinear) -> Self {
        for j in 0..self.re.len() {
            self.re[j] += scale.re * other.re[j] - scale.im * other.im[j];
            self.im[j] += scale.re * other.im[j] + scale.im * other.re[j];
        }
        self
    }

    /// `scale * self`.
    pub fn scaled(&self, scale: Complex<f64>) -> Self {
        let zero = Self {
            re: vec![0.0; self.re.len()],
            im: vec![0.0; self.re.len()],
        };
        zero.plus(scale, self)
    }
}

impl Window {
    /// Coefficient pairs `first..first + count`.
    pub fn new(layout: Layout, first: usize, count: usize) -> Self {
        debug_assert!(first + count <= layout.num_coefficients());
        Self {
            layout,
            first,
            count,
        }
    }

    fn len(&self) -> usize {
        self.count * self.layout.mode.block_size()
    }

    /// The zero quadratic form on this window.
    pub fn zero_form(&self) -> LocalQuadratic {
        LocalQuadratic::zeros(self.first * self.layout.mode.block_size(), self.len())
    }

    /// The zero functional.
    pub fn zero(&self) -> ComplexLinear {
        ComplexLinear {
            re: vec![0.0; self.len()],
            im: vec![0.0; self.len()],
        }
    }

    /// The functional `w -> a_k` (or `b_k`).
    pub fn coefficient(&self, k: usize, component: Component) -> ComplexLinear {
        let mut u = self.zero();
        let shift = self.first * self.layout.mode.block_size();
        let (re, im) = self.layout.indices(k, component);
        u.re[re - shift] = 1.0;
        if let Some(i) = im {
            u.im[i - shift] = 1.0;
        }
        u
    }

    /// Quadratic Bernstein control values of `alpha_i` (or `beta_i`) of segment `i`
    /// (`1..=N`): `(c_{i-1} + c_i)/2, c_i, (c_i + c_{i+1})/2`.
    pub fn control_values(&self, segment: usize, component: Component) -> [ComplexLinear; 3] {
        let half = Complex::new(0.5, 0.0);
        let prev = self.coefficient(segment - 1, component);
        let mid = self.coefficient(segment, component);
        let next = self.coefficient(segment + 1, component);
        [
            prev.scaled(half).plus(half, &mid),
            mid.clone(),
            mid.scaled(half).plus(half, &next),
        ]
    }

    /// `(alpha(t), alpha'(t), beta(t), beta'(t))` of segment `i` as functionals of the window.
    pub fn hopf_values_at(
        &self,
        segment: usize,
        t: f64,
    ) -> (ComplexLinear, ComplexLinear, ComplexLinear, ComplexLinear) {
        let combine = |values: &[ComplexLinear; 3], weights: [f64; 3]| {
            let mut out = self.zero();
            for (v, w) in values.iter().zip(weights) {
                out = out.plus(Complex::new(w, 0.0), v);
            }
            out
        };
        let basis = [(1.0 - t) * (1.0 - t), 2.0 * (1.0 - t) * t, t * t];
        let derivative = [-2.0 * (1.0 - t), 2.0 * (1.0 - 2.0 * t), 2.0 * t];
        let alpha = self.control_values(segment, Component::A);
        let beta = self.control_values(segment, Component::B);
        (
            combine(&alpha, basis),
            combine(&alpha, derivative),
            combine(&beta, basis),
            combine(&beta, derivative),
        )
    }
}

/// `form += scale * Re(u conj v)`.
pub(crate) fn add_re_product(
    form: &mut LocalQuadratic,
    scale: f64,
    u: &ComplexLinear,
    v: &ComplexLinear,
) {
    form.add_symmetric_product(scale, &u.re, &v.re);
    form.add_symmetric_product(scale, &u.im, &v.im);
}

/// `form += scale * Im(u conj v)`.
pub(crate) fn add_im_product(
    form: &mut LocalQuadratic,
    scale: f64,
    u: &ComplexLinear,
    v: &ComplexLinear,
) {
    form.add_symmetric_product(scale, &u.im, &v.re);
    form.add_symmetric_product(-scale, &u.re, &v.im);
}

/// `form += scale * Re(u)` (`imaginary = false`) or `scale * Im(u)`.
#[cfg(test)]
pub(crate) fn add_part(form: &mut LocalQuadratic, scale: f64, u: &ComplexLinear, imaginary: bool) {
    form.add_linear(scale, if imaginary { &u.im } else { &u.re });
}

#[cfg(test)]
pub(crate) mod test_support {
    use crate::layout::{Layout, Mode};
    use rand::{Rng, SeedableRng};

    /// A random unknown vector for `N` segments.
    pub fn random_x(layout: Layout, seed: u64) -> Vec<f64> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        (0..layout.num_variables())
            .map(|_| rng.gen_range(-2.0..2.0))
            .collect()
    }

    pub fn layouts() -> [Layout; 4] {
        [
            Layout {
                mode: Mode::Spatial,
                num_segments: 1,
            },
            Layout {
                mode: Mode::Spatial,
                num_segments: 4,
            },
            Layout {
                mode: Mode::Planar,
                num_segments: 1,
            },
            Layout {
                mode: Mode::Planar,
                num_segments: 4,
            },
        ]
    }
}
