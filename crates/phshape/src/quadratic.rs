//! Quadratic forms on a window of the unknown vector: the one shape every cost term and every
//! constraint of the PH reconstruction takes.
//!
//! `q(x) = w^T M w + g^T w + c` with `w = x[offset .. offset + len]` and `M` symmetric, so
//! `grad q = 2 M w + g` and `hess q = 2 M` exactly. A constraint of the PH model touches
//! three consecutive coefficient pairs (or the run of segments between two seen knots), so
//! windows are short and the assembled Jacobians and Hessians are banded.
//!
//! The model's segment forms (lengths, displacements, the terms of eq. 13) also carry their
//! closed form (`constraints::closed_form`), by which their values and gradients are
//! evaluated; the matrix still gives their Hessians.

use crate::constraints::ClosedForm;
use crate::solver::SymmetricSink;
use std::sync::OnceLock;

/// A quadratic form on a window of `x`.
///
/// Built densely; evaluated through its nonzeros (a compressed copy made on first use and
/// dropped by every builder method), since the forms of the PH model are block-sparse:
/// displacements pair only the coefficients of one segment, directions only `a` with `b`.
#[derive(Clone, Debug)]
pub struct LocalQuadratic {
    offset: usize,
    len: usize,
    /// Row-major symmetric `len x len` matrix.
    matrix: Vec<f64>,
    linear: Vec<f64>,
    constant: f64,
    sparse: OnceLock<Nonzeros>,
    /// The form's quadratic part in closed form, for its value and gradient; dropped by
    /// every builder method but [`Self::add_constant`].
    closed: Option<ClosedForm>,
}

impl PartialEq for LocalQuadratic {
    fn eq(&self, other: &Self) -> bool {
        (self.offset, self.len, self.constant) == (other.offset, other.len, other.constant)
            && self.matrix == other.matrix
            && self.linear == other.linear
    }
}

/// The nonzeros of a form, window-local indices. `M` is symmetric, so only its upper
/// triangle is kept: every product and sum visits an off-diagonal pair once.
#[derive(Clone, Debug, Default)]
struct Nonzeros {
    /// `(i, M_ii)` for every nonzero of the diagonal.
    diagonal: Vec<(u32, f64)>,
    /// `(i, j, 2 M_ij)` for every nonzero above the diagonal (`i < j`): the pair's share of
    /// `w^T M w`.
    off_diagonal: Vec<(u32, u32, f64)>,
    /// `(i, g_i)` for every nonzero of `g`.
    linear: Vec<(u32, f64)>,
    /// Indices where the gradient can be nonzero (rows of `M` or `g` with a nonzero), sorted.
    active: Vec<u32>,
    /// Whether each row of `M` has a nonzero (for [`LocalQuadratic::set_linear`]).
    quadratic_rows: Vec<bool>,
    /// `M = 0`: the form is `g . w + c`, evaluated with the dense `g` (the IMU direction
    /// forms, whose `g` is mostly nonzero: one pass instead of the index lists).
    affine: bool,
}

/// Gradient buffers of at most this length live on the stack.
const STACK_WINDOW: usize = 64;

impl LocalQuadratic {
    /// The zero form on `x[offset .. offset + len]`.
    pub fn zeros(offset: usize, len: usize) -> Self {
        Self {
            offset,
            len,
            matrix: vec![0.0; len * len],
            linear: vec![0.0; len],
            constant: 0.0,
            sparse: OnceLock::new(),
            closed: None,
        }
    }

    /// Evaluates this form from now on by `closed` (which must be its quadratic part: a
    /// debug build checks it at a point). In place: a form is a few hundred bytes, and the
    /// moves of building by value were a visible share of a cold N = 3 solve.
    ///
    /// # Panics
    /// If `closed` is on a window of another length, or (debug builds) disagrees with the
    /// form.
    pub(crate) fn set_closed_form(&mut self, closed: ClosedForm) {
        assert_eq!(
            closed.window_len(),
            self.len,
            "closed form of another window"
        );
        debug_assert!(self.linear.iter().all(|&g| g == 0.0));
        self.closed = None;
        if cfg!(debug_assertions) {
            let x: Vec<f64> = (0..self.offset + self.len)
                .map(|i| ((i * 7919) % 13) as f64 / 13.0 - 0.4)
                .collect();
            let (mut general, mut closed_gradient) = (vec![0.0; self.len], vec![0.0; self.len]);
            self.add_window_gradient(self.window(&x), 1.0, &mut general);
            let value = self.value(&x) - self.constant;
            let closed_value = closed.evaluate(self.window(&x), Some((1.0, &mut closed_gradient)));
            let scale = 1e-12 * (1.0 + value.abs());
            assert!(
                (closed_value - value).abs() <= scale,
                "{closed_value} vs {value}"
            );
            for (c, g) in closed_gradient.iter().zip(&general) {
                assert!((c - g).abs() <= 1e-12 * (1.0 + g.abs()), "{c} vs {g}");
            }
        }
        self.closed = Some(closed);
        // The value and the gradients no longer make the compressed nonzeros, and the
        // Hessian still reads them: made now, so that a tracked frame whose model first
        // needs a form's curvature allocates nothing.
        self.nonzeros();
    }

    /// This form without its closed form (evaluated through its nonzeros), for tests.
    #[cfg(test)]
    pub(crate) fn without_closed_form(&self) -> Self {
        let mut form = self.clone();
        form.closed = None;
        form
    }

    /// Drops the closed form (a builder changed the form).
    fn changed(&mut self) {
        self.sparse.take();
        self.closed = None;
    }

    fn nonzeros(&self) -> &Nonzeros {
        self.sparse.get_or_init(|| {
            let n = self.len;
            // Sized once (a cold start compresses every form of two problems): the upper
            // triangle's count first, and room for every index, so that `set_linear` never
            // reallocates.
            let above = (0..n)
                .map(|i| {
                    let row = &self.matrix[i * n + i + 1..(i + 1) * n];
                    row.iter().filter(|&&m| m != 0.0).count()
                })
                .sum();
            let mut out = Nonzeros {
                diagonal: Vec::with_capacity(n),
                off_diagonal: Vec::with_capacity(above),
                linear: Vec::with_capacity(n),
                active: Vec::with_capacity(n),
                quadratic_rows: Vec::with_capacity(n),
                affine: true,
            };
            if n == 0 {
                return out;
            }
            for (i, row) in self.matrix.chunks_exact(n).enumerate() {
                let g = self.linear[i];
                if g != 0.0 {
                    out.linear.push((i as u32, g));
                }
                if row[i] != 0.0 {
                    out.diagonal.push((i as u32, row[i]));
                }
                for (j, &m) in row.iter().enumerate().skip(i + 1) {
                    if m != 0.0 {
                        out.off_diagonal.push((i as u32, j as u32, 2.0 * m));
                    }
                }
                let quadratic = row.iter().any(|&m| m != 0.0);
                out.affine &= !quadratic;
                out.quadratic_rows.push(quadratic);
                if g != 0.0 || quadratic {
                    out.active.push(i as u32);
                }
            }
            out
        })
    }

    /// The gradient on the window (`2 M w + g`) into `out` (window length, zeroed here).
    fn window_gradient(&self, w: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        self.add_window_gradient(w, 1.0, out);
    }

    /// `out += scale (2 M w + g)` on the window (`out` of the window's length).
    fn add_window_gradient(&self, w: &[f64], scale: f64, out: &mut [f64]) {
        if let Some(closed) = &self.closed {
            closed.evaluate(w, Some((scale, out)));
            return;
        }
        let nz = self.nonzeros();
        if nz.affine {
            for (o, g) in out.iter_mut().zip(&self.linear) {
                *o += scale * g;
            }
            return;
        }
        for &(i, m) in &nz.diagonal {
            out[i as usize] += 2.0 * scale * m * w[i as usize];
        }
        for &(i, j, m) in &nz.off_diagonal {
            let (i, j) = (i as usize, j as usize);
            out[i] += scale * m * w[j];
            out[j] += scale * m * w[i];
        }
        for &(i, g) in &nz.linear {
            out[i as usize] += scale * g;
        }
    }

    /// The gradient on the window at `x` (`2 M w + g`, window-local indices) into `out`
    /// (window length).
    pub(crate) fn window_gradient_at(&self, x: &[f64], out: &mut [f64]) {
        self.window_gradient(self.window(x), out);
    }

    /// Calls `f` with the window gradient, from a stack buffer for short windows.
    fn with_window_gradient<R>(&self, x: &[f64], f: impl FnOnce(&[f64]) -> R) -> R {
        let w = self.window(x);
        if self.len <= STACK_WINDOW {
            let mut buffer = [0.0; STACK_WINDOW];
            let gradient = &mut buffer[..self.len];
            self.window_gradient(w, gradient);
            f(gradient)
        } else {
            let mut gradient = vec![0.0; self.len];
            self.window_gradient(w, &mut gradient);
            f(&gradient)
        }
    }

    /// First index of the window.
    pub fn offset(&self) -> usize {
        self.offset
    }

    /// Length of the window.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the window is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// True when the form has no quadratic part (a linear or affine constraint).
    pub fn is_affine(&self) -> bool {
        self.nonzeros().affine
    }

    /// Adds `scale * (p q^T + q p^T) / 2` to `M` for window-local vectors `p`, `q`.
    pub fn add_symmetric_product(&mut self, scale: f64, p: &[f64], q: &[f64]) {
        debug_assert_eq!(p.len(), self.len);
        debug_assert_eq!(q.len(), self.len);
        self.changed();
        let n = self.len;
        for i in 0..n {
            if p[i] == 0.0 && q[i] == 0.0 {
                continue;
            }
            for j in 0..n {
                self.matrix[i * n + j] += 0.5 * scale * (p[i] * q[j] + q[i] * p[j]);
            }
        }
    }

    /// Adds `scale * p^T w` to the linear part.
    pub fn add_linear(&mut self, scale: f64, p: &[f64]) {
        self.changed();
        for (g, v) in self.linear.iter_mut().zip(p) {
            *g += scale * v;
        }
    }

    /// Replaces the linear part by `values` (window length), keeping the cached nonzeros
    /// without reallocating: a measurement's form updated in place for a new frame.
    ///
    /// # Panics
    /// If `values` is not of the window's length.
    pub fn set_linear(&mut self, values: &[f64]) {
        assert_eq!(values.len(), self.len, "linear part of the window's length");
        self.closed = None;
        self.linear.copy_from_slice(values);
        if let Some(nz) = self.sparse.get_mut() {
            nz.linear.clear();
            nz.active.clear();
            for (i, &g) in values.iter().enumerate() {
                if g != 0.0 {
                    nz.linear.push((i as u32, g));
                }
                if g != 0.0 || nz.quadratic_rows[i] {
                    nz.active.push(i as u32);
                }
            }
        }
    }

    /// Adds a constant.
    pub fn add_constant(&mut self, value: f64) {
        self.constant += value;
    }

    /// Adds `scale * other`, whose window must lie inside this one.
    ///
    /// # Panics
    /// If `other`'s window is not inside this form's window.
    pub fn add_scaled(&mut self, scale: f64, other: &LocalQuadratic) {
        assert!(
            other.offset >= self.offset && other.offset + other.len <= self.offset + self.len,
            "window of the added form must lie inside this one"
        );
        self.changed();
        let shift = other.offset - self.offset;
        let (n, m) = (self.len, other.len);
        for i in 0..m {
            for j in 0..m {
                self.matrix[(shift + i) * n + shift + j] += scale * other.matrix[i * m + j];
            }
            self.linear[shift + i] += scale * other.linear[i];
        }
        self.constant += scale * other.constant;
    }

    fn window<'a>(&self, x: &'a [f64]) -> &'a [f64] {
        &x[self.offset..self.offset + self.len]
    }

    /// `q(x)`.
    pub fn value(&self, x: &[f64]) -> f64 {
        let w = self.window(x);
        if let Some(closed) = &self.closed {
            return self.constant + closed.evaluate(w, None);
        }
        let nz = self.nonzeros();
        if nz.affine {
            return self.constant + crate::solver::dot(&self.linear, w);
        }
        // Four interleaved partial sums: one running sum would be a chain of dependent
        // additions (the objective and the constraints are evaluated at every trial point).
        let mut sums = [0.0; 4];
        let terms = nz.off_diagonal.chunks_exact(4);
        let rest: f64 = terms
            .remainder()
            .iter()
            .map(|&(i, j, m)| m * w[i as usize] * w[j as usize])
            .sum();
        for chunk in terms {
            for (sum, &(i, j, m)) in sums.iter_mut().zip(chunk) {
                *sum += m * w[i as usize] * w[j as usize];
            }
        }
        let diagonal: f64 = nz
            .diagonal
            .iter()
            .map(|&(i, m)| m * w[i as usize] * w[i as usize])
            .sum();
        let linear: f64 = nz.linear.iter().map(|&(i, g)| g * w[i as usize]).sum();
        self.constant + ((sums[0] + sums[2]) + (sums[1] + sums[3])) + rest + diagonal + linear
    }

    /// `grad q(x) . d`, the first-order change of `q` along `d` (full-length vectors).
    pub fn directional_derivative(&self, x: &[f64], d: &[f64]) -> f64 {
        let (w, dw) = (self.window(x), self.window(d));
        let nz = self.nonzeros();
        let mut total = 0.0;
        for &(i, m) in &nz.diagonal {
            total += 2.0 * m * w[i as usize] * dw[i as usize];
        }
        for &(i, j, m) in &nz.off_diagonal {
            let (i, j) = (i as usize, j as usize);
            total += m * (w[j] * dw[i] + w[i] * dw[j]);
        }
        for &(i, g) in &nz.linear {
            total += g * dw[i as usize];
        }
        total
    }

    /// `out[offset + i] += scale * (grad q)_i`, the gradient written into a full-length vector.
    pub fn add_gradient(&self, x: &[f64], scale: f64, out: &mut [f64]) {
        let w = self.window(x);
        self.add_window_gradient(w, scale, &mut out[self.offset..self.offset + self.len]);
    }

    /// `row[offset - start + i] += scale * (grad q)_i`: the gradient into a row window that
    /// begins at column `start` and contains this form's window.
    pub fn add_gradient_to_window(&self, x: &[f64], scale: f64, start: usize, row: &mut [f64]) {
        debug_assert!(self.offset >= start && self.offset + self.len <= start + row.len());
        let w = self.window(x);
        let row = &mut row[self.offset - start..self.offset - start + self.len];
        self.add_window_gradient(w, scale, row);
    }

    /// `hess += scale * grad q grad q^T` on the window (the Gauss-Newton part of the Hessian
    /// of `q^2 / 2`).
    pub fn add_gradient_outer_product(&self, x: &[f64], scale: f64, hess: &mut impl SymmetricSink) {
        let active = &self.nonzeros().active;
        self.with_window_gradient(x, |gradient| {
            // (`active` is sorted: each pair once, `j <= i`.)
            for (k, &i) in active.iter().enumerate() {
                let gi = scale * gradient[i as usize];
                if gi == 0.0 {
                    continue;
                }
                for &j in &active[..=k] {
                    hess.add_pair(
                        self.offset + i as usize,
                        self.offset + j as usize,
                        gi * gradient[j as usize],
                    );
                }
            }
        });
    }

    /// The nonzeros of the Hessian `2 M` on and below the diagonal, `(i, j, value)` with
    /// `i >= j` in whole-vector indices: what [`Self::add_hessian`] adds at scale one.
    pub(crate) fn hessian_entries(&self) -> impl Iterator<Item = (usize, usize, f64)> + '_ {
        let nz = self.nonzeros();
        let at = |i: u32| self.offset + i as usize;
        let diagonal = nz
            .diagonal
            .iter()
            .map(move |&(i, m)| (at(i), at(i), 2.0 * m));
        // (Above the diagonal `i < j`: the lower entry is `(j, i)`.)
        let off = nz
            .off_diagonal
            .iter()
            .map(move |&(i, j, m)| (at(j), at(i), m));
        diagonal.chain(off)
    }

    /// `hess[offset.., offset..] += scale * 2 M`.
    pub fn add_hessian(&self, scale: f64, hess: &mut impl SymmetricSink) {
        let nz = self.nonzeros();
        for &(i, m) in &nz.diagonal {
            let i = self.offset + i as usize;
            hess.add_entry(i, i, 2.0 * scale * m);
        }
        for &(i, j, m) in &nz.off_diagonal {
            let (i, j) = (self.offset + i as usize, self.offset + j as usize);
            hess.add_pair(j, i, scale * m);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn value_gradient_and_hessian_agree() {
        let mut q = LocalQuadratic::zeros(1, 3);
        q.add_symmetric_product(2.0, &[1.0, 0.0, -1.0], &[0.5, 2.0, 0.0]);
        q.add_linear(1.5, &[0.0, 1.0, 3.0]);
        q.add_constant(-4.0);
        let x = [9.0, 0.3, -0.7, 1.1, 9.0];
        let mut grad = vec![0.0; 5];
        q.add_gradient(&x, 1.0, &mut grad);
        let h = 1e-6;
        for i in 0..5 {
            let mut xp = x;
            let mut xm = x;
            xp[i] += h;
            xm[i] -= h;
            let fd = (q.value(&xp) - q.value(&xm)) / (2.0 * h);
            assert!(
                (fd - grad[i]).abs() < 1e-8,
                "component {i}: {fd} vs {}",
                grad[i]
            );
        }
        assert_eq!(grad[0], 0.0);
        assert_eq!(grad[4], 0.0);
        let mut hess = nalgebra::DMatrix::zeros(5, 5);
        q.add_hessian(1.0, &mut hess);
        assert_eq!(hess, hess.transpose());

        assert!(q.value(&x).abs() > 1.0, "a value that could be wrong");
    }
}
