//! Quadratic forms on a window of the unknown vector: the one shape every cost term and every
//! constraint of the PH reconstruction takes.
//!
//! `q(x) = w^T M w + g^T w + c` with `w = x[offset .. offset + len]` and `M` symmetric, so
//! `grad q = 2 M w + g` and `hess q = 2 M` exactly. A constraint of the PH model touches
//! three consecutive coefficient pairs (or the run of segments between two seen knots), so
//! windows are short and the assembled Jacobians and Hessians are banded.

use nalgebra::DMatrix;

/// A quadratic form on a window of `x`.
#[derive(Clone, Debug, PartialEq)]
pub struct LocalQuadratic {
    offset: usize,
    len: usize,
    /// Row-major symmetric `len x len` matrix.
    matrix: Vec<f64>,
    linear: Vec<f64>,
    constant: f64,
}

impl LocalQuadratic {
    /// The zero form on `x[offset .. offset + len]`.
    pub fn zeros(offset: usize, len: usize) -> Self {
        Self {
            offset,
            len,
            matrix: vec![0.0; len * len],
            linear: vec![0.0; len],
            constant: 0.0,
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
        self.matrix.iter().all(|&v| v == 0.0)
    }

    /// Adds `scale * (p q^T + q p^T) / 2` to `M` for window-local vectors `p`, `q`.
    pub fn add_symmetric_product(&mut self, scale: f64, p: &[f64], q: &[f64]) {
        debug_assert_eq!(p.len(), self.len);
        debug_assert_eq!(q.len(), self.len);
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
        for (g, v) in self.linear.iter_mut().zip(p) {
            *g += scale * v;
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
        let n = self.len;
        let mut total = self.constant;
        for i in 0..n {
            let row = &self.matrix[i * n..(i + 1) * n];
            let mw: f64 = row.iter().zip(w).map(|(m, v)| m * v).sum();
            total += w[i] * mw + self.linear[i] * w[i];
        }
        total
    }

    /// `out[offset + i] += scale * (grad q)_i`, the gradient written into a full-length vector.
    pub fn add_gradient(&self, x: &[f64], scale: f64, out: &mut [f64]) {
        let w = self.window(x);
        let n = self.len;
        for i in 0..n {
            let row = &self.matrix[i * n..(i + 1) * n];
            let mw: f64 = row.iter().zip(w).map(|(m, v)| m * v).sum();
            out[self.offset + i] += scale * (2.0 * mw + self.linear[i]);
        }
    }

    /// `jacobian[(row, offset + i)] += scale * (grad q)_i`: the gradient as a Jacobian row.
    pub fn add_gradient_to_row(
        &self,
        x: &[f64],
        scale: f64,
        jacobian: &mut DMatrix<f64>,
        row: usize,
    ) {
        let w = self.window(x);
        let n = self.len;
        for i in 0..n {
            let m_row = &self.matrix[i * n..(i + 1) * n];
            let mw: f64 = m_row.iter().zip(w).map(|(m, v)| m * v).sum();
            jacobian[(row, self.offset + i)] += scale * (2.0 * mw + self.linear[i]);
        }
    }

    /// `hess += scale * grad q grad q^T` on the window (the Gauss-Newton part of the Hessian
    /// of `q^2 / 2`).
    pub fn add_gradient_outer_product(&self, x: &[f64], scale: f64, hess: &mut DMatrix<f64>) {
        let w = self.window(x);
        let n = self.len;
        let gradient: Vec<f64> = (0..n)
            .map(|i| {
                let row = &self.matrix[i * n..(i + 1) * n];
                2.0 * row.iter().zip(w).map(|(m, v)| m * v).sum::<f64>() + self.linear[i]
            })
            .collect();
        for i in 0..n {
            if gradient[i] == 0.0 {
                continue;
            }
            for j in 0..n {
                hess[(self.offset + i, self.offset + j)] += scale * gradient[i] * gradient[j];
            }
        }
    }

    /// `hess[offset.., offset..] += scale * 2 M`.
    pub fn add_hessian(&self, scale: f64, hess: &mut DMatrix<f64>) {
        let n = self.len;
        for i in 0..n {
            for j in 0..n {
                let m = self.matrix[i * n + j];
                if m != 0.0 {
                    hess[(self.offset + i, self.offset + j)] += 2.0 * scale * m;
                }
            }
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
        let mut hess = DMatrix::zeros(5, 5);
        q.add_hessian(1.0, &mut hess);
        assert_eq!(hess, hess.transpose());
    }
}
