//! The elastic bending energy of the curve, `integral kappa^2 ds`, as a smooth function of the
//! coefficients with exact gradient and Hessian.
//!
//! At a parameter `t` of a segment, the hodograph `u = r'(t)`, the second derivative
//! `v = r''(t)` and the parametric speed `sigma(t) = |alpha|^2 + |beta|^2` are each quadratic
//! forms in the coefficients (Hopf form; see [`super::curve_energy`]). With
//! `kappa = |u x v| / sigma^3` and `ds = sigma dt`,
//!
//! ```text
//! kappa^2 ds = F(u, v, sigma) dt,   F = C / sigma^5,   C = |u x v|^2 = |u|^2 |v|^2 - (u.v)^2,
//! ```
//!
//! a rational function, integrated by Gauss-Legendre quadrature in `t` (accurate, not exact).
//! The chain rule over the seven forms `q = (u, v, sigma)` gives
//! `grad E = sum_j F_j grad q_j` and `hess E = sum_jk F_jk grad q_j grad q_k^T + sum_j F_j hess q_j`.

use super::{add_im_product, add_re_product, Window};
use crate::layout::Layout;
use crate::quadratic::LocalQuadratic;
use crate::quadrature::GaussLegendre;
use crate::solver::SymmetricSink;
use nalgebra::{SMatrix, SVector};

/// Quadrature nodes per segment.
pub const ELASTIC_NODES: usize = 8;

/// One quadrature node of one segment: `weight * F(q(x))`.
#[derive(Clone, Debug, PartialEq)]
pub struct ElasticNode {
    /// `u_x, u_y, u_z, v_x, v_y, v_z, sigma`, on the segment's window.
    forms: [LocalQuadratic; 7],
    weight: f64,
}

/// The quadrature nodes of segment `i` (`1..=N`).
pub fn elastic_energy_nodes(layout: Layout, segment: usize) -> Vec<ElasticNode> {
    let window = Window::new(layout, segment - 1, 3);
    GaussLegendre::new(ELASTIC_NODES)
        .nodes_and_weights(0.0, 1.0)
        .map(|(t, weight)| {
            let (a, da, b, db) = window.hopf_values_at(segment, t);
            let mut forms: [LocalQuadratic; 7] = std::array::from_fn(|_| window.zero_form());
            // u = r' = (|a|^2 - |b|^2, 2 Re(a conj b), 2 Im(a conj b)).
            add_re_product(&mut forms[0], 1.0, &a, &a);
            add_re_product(&mut forms[0], -1.0, &b, &b);
            add_re_product(&mut forms[1], 2.0, &a, &b);
            add_im_product(&mut forms[2], 2.0, &a, &b);
            // v = r'' (its derivative in t).
            add_re_product(&mut forms[3], 2.0, &da, &a);
            add_re_product(&mut forms[3], -2.0, &db, &b);
            add_re_product(&mut forms[4], 2.0, &da, &b);
            add_re_product(&mut forms[4], 2.0, &a, &db);
            add_im_product(&mut forms[5], 2.0, &da, &b);
            add_im_product(&mut forms[5], 2.0, &a, &db);
            // sigma = |a|^2 + |b|^2.
            add_re_product(&mut forms[6], 1.0, &a, &a);
            add_re_product(&mut forms[6], 1.0, &b, &b);
            ElasticNode { forms, weight }
        })
        .collect()
}

/// Unknowns of a segment's window: three coefficient pairs of at most four reals.
const WINDOW: usize = 12;

/// Smallest speed the energy is evaluated at (a cusp has `sigma = 0` and infinite energy).
const SPEED_FLOOR: f64 = 1e-12;

/// `F = C / sigma^5` with its gradient and Hessian in `z = (u, v, sigma)`.
fn integrand(z: &SVector<f64, 7>) -> (f64, SVector<f64, 7>, SMatrix<f64, 7, 7>) {
    let u = z.fixed_rows::<3>(0).into_owned();
    let v = z.fixed_rows::<3>(3).into_owned();
    let sigma = z[6].max(SPEED_FLOOR);
    let (uu, vv, uv) = (u.dot(&u), v.dot(&v), u.dot(&v));
    let c = uu * vv - uv * uv;
    let dc_du = u * (2.0 * vv) - v * (2.0 * uv);
    let dc_dv = v * (2.0 * uu) - u * (2.0 * uv);
    let identity = nalgebra::Matrix3::<f64>::identity();
    let d2c_uu = identity * (2.0 * vv) - v * v.transpose() * 2.0;
    let d2c_vv = identity * (2.0 * uu) - u * u.transpose() * 2.0;
    let d2c_uv = u * v.transpose() * 4.0 - v * u.transpose() * 2.0 - identity * (2.0 * uv);
    let s5 = sigma.powi(5);
    let (f_c, f_s, f_cs, f_ss) = (
        1.0 / s5,
        -5.0 * c / (s5 * sigma),
        -5.0 / (s5 * sigma),
        30.0 * c / (s5 * sigma * sigma),
    );
    let mut gradient = SVector::<f64, 7>::zeros();
    gradient.fixed_rows_mut::<3>(0).copy_from(&(dc_du * f_c));
    gradient.fixed_rows_mut::<3>(3).copy_from(&(dc_dv * f_c));
    gradient[6] = f_s;
    let mut hessian = SMatrix::<f64, 7, 7>::zeros();
    hessian
        .fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(d2c_uu * f_c));
    hessian
        .fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(d2c_vv * f_c));
    hessian
        .fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(d2c_uv * f_c));
    hessian
        .fixed_view_mut::<3, 3>(3, 0)
        .copy_from(&(d2c_uv.transpose() * f_c));
    for i in 0..3 {
        hessian[(i, 6)] = dc_du[i] * f_cs;
        hessian[(6, i)] = dc_du[i] * f_cs;
        hessian[(3 + i, 6)] = dc_dv[i] * f_cs;
        hessian[(6, 3 + i)] = dc_dv[i] * f_cs;
    }
    hessian[(6, 6)] = f_ss;
    (c / s5, gradient, hessian)
}

impl ElasticNode {
    fn inputs(&self, x: &[f64]) -> SVector<f64, 7> {
        SVector::from_fn(|j, _| self.forms[j].value(x))
    }

    /// Length of the window of unknowns the node reads.
    pub fn window_len(&self) -> usize {
        self.forms[0].len()
    }

    /// `weight * F` at `x`.
    pub fn value(&self, x: &[f64]) -> f64 {
        self.weight * integrand(&self.inputs(x)).0
    }

    /// `out += scale * grad`.
    pub fn add_gradient(&self, x: &[f64], scale: f64, out: &mut [f64]) {
        let (_, gradient, _) = integrand(&self.inputs(x));
        for (form, g) in self.forms.iter().zip(gradient.iter()) {
            form.add_gradient(x, scale * self.weight * g, out);
        }
    }

    /// `hess += scale * hess`.
    pub fn add_hessian(&self, x: &[f64], scale: f64, hess: &mut impl SymmetricSink) {
        let (_, gradient, second) = integrand(&self.inputs(x));
        let s = scale * self.weight;
        // The forms' gradients on the shared window (three coefficient pairs), on the stack.
        let (offset, len) = (self.forms[0].offset(), self.forms[0].len());
        debug_assert!(len <= WINDOW);
        let mut grads = SMatrix::<f64, WINDOW, 7>::zeros();
        let mut column = [0.0; WINDOW];
        for (j, form) in self.forms.iter().enumerate() {
            form.window_gradient_at(x, &mut column[..len]);
            grads
                .column_mut(j)
                .rows_mut(0, len)
                .copy_from_slice(&column[..len]);
        }
        let outer = grads * second * grads.transpose();
        for r in 0..len {
            for c in 0..len {
                hess.add_entry(offset + r, offset + c, s * outer[(r, c)]);
            }
        }
        for (form, g) in self.forms.iter().zip(gradient.iter()) {
            form.add_hessian(s * g, hess);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constraints::test_support::{layouts, random_x};
    use crate::spline::PhSpline;
    use nalgebra::Vector3;

    fn energy(layout: Layout, x: &[f64]) -> f64 {
        (1..=layout.num_segments)
            .flat_map(|i| elastic_energy_nodes(layout, i))
            .map(|node| node.value(x))
            .sum()
    }

    #[test]
    fn matches_the_spline_elastic_energy() {
        for (n, layout) in layouts().into_iter().enumerate() {
            let x = random_x(layout, 900 + n as u64);
            let (a, b) = layout.coefficients(&x, 1.0);
            let reference = PhSpline::from_coefficients(a, b, Vector3::zeros()).elastic_energy();
            let ours = energy(layout, &x);
            // 8 against 16 Gauss nodes of a rational integrand.
            assert!(
                (ours - reference).abs() <= 1e-3 * reference,
                "{ours} vs {reference}"
            );
        }
    }

    #[test]
    fn gradient_and_hessian_match_finite_differences() {
        for (n, layout) in layouts().into_iter().enumerate() {
            let x = random_x(layout, 950 + n as u64);
            let nodes: Vec<ElasticNode> = (1..=layout.num_segments)
                .flat_map(|i| elastic_energy_nodes(layout, i))
                .collect();
            let dim = x.len();
            let gradient_at = |x: &[f64]| {
                let mut g = vec![0.0; dim];
                for node in &nodes {
                    node.add_gradient(x, 1.0, &mut g);
                }
                g
            };
            let g = gradient_at(&x);
            let mut h = nalgebra::DMatrix::zeros(dim, dim);
            for node in &nodes {
                node.add_hessian(&x, 1.0, &mut h);
            }
            let step = 1e-6;
            let scale = g.iter().fold(1e-12f64, |m, v| m.max(v.abs()));
            for i in 0..dim {
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[i] += step;
                xm[i] -= step;
                let fd = (energy(layout, &xp) - energy(layout, &xm)) / (2.0 * step);
                assert!(
                    (fd - g[i]).abs() <= 1e-5 * scale,
                    "gradient {i}: {fd} vs {}",
                    g[i]
                );
                let (gp, gm) = (gradient_at(&xp), gradient_at(&xm));
                let h_scale = h.amax().max(1e-12);
                for j in 0..dim {
                    let fd = (gp[j] - gm[j]) / (2.0 * step);
                    assert!(
                        (fd - h[(j, i)]).abs() <= 1e-5 * h_scale,
                        "hessian ({j}, {i}): {fd} vs {}",
                        h[(j, i)]
                    );
                }
            }
        }
    }
}
