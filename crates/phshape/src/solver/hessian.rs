//! The Hessian of the Lagrangian in the shape the reconstruction gives it: a band plus a
//! *chain*, `W = B + G^T L^T D L G`.
//!
//! A marker residual is the position of its knot, the sum of the displacements of every
//! segment before it, so its gradient spans all earlier coefficients and its Gauss-Newton
//! term fills the Hessian. Written through the displacements `g_l(x)` between consecutive
//! seen knots (each local, the rows of `G`), the residuals are `r_j = sum_{l <= j} g_l - t_j`:
//! `L` is the block prefix sum over groups and `D` the residual weights. The chain is kept in
//! that factored form: products with `W` cost `O(nnz G)`, and Newton systems are solved in the
//! lifted form of [`super::kkt`], banded, instead of forming the dense `W`.

use super::sparse::{RowWindows, SymmetricBand};
use nalgebra::DMatrix;
use std::cell::RefCell;

/// `G^T L^T D L G`: the rows of `G` in consecutive groups of `group_size` (one group per
/// link of the chain, one row per coordinate), `(L G)_{j, a} = sum_{l <= j} G_{l, a}` and
/// `D = diag(weights)`, one weight per group.
#[derive(Clone, Debug)]
pub struct Chain {
    rows: RowWindows,
    group_size: usize,
    weights: Vec<f64>,
    scratch: RefCell<Vec<f64>>,
}

impl Chain {
    /// A chain of `windows.len() / group_size` groups on `ncols` unknowns, zero.
    ///
    /// # Panics
    /// If the rows do not split into whole groups.
    pub fn new(ncols: usize, windows: Vec<(usize, usize)>, group_size: usize) -> Self {
        let rows = RowWindows::new(ncols, windows);
        let groups = rows.nrows().checked_div(group_size).unwrap_or(0);
        assert_eq!(groups * group_size, rows.nrows(), "rows in whole groups");
        Self {
            scratch: RefCell::new(vec![0.0; rows.nrows()]),
            rows,
            group_size,
            weights: vec![0.0; groups],
        }
    }

    /// No chain.
    pub fn empty(ncols: usize) -> Self {
        Self::new(ncols, Vec::new(), 0)
    }

    /// The rows of `G` (to be filled by the problem).
    pub fn rows_mut(&mut self) -> &mut RowWindows {
        &mut self.rows
    }

    /// The rows of `G`.
    pub fn rows(&self) -> &RowWindows {
        &self.rows
    }

    /// Rows per group.
    pub fn group_size(&self) -> usize {
        self.group_size
    }

    /// Number of groups.
    pub fn num_groups(&self) -> usize {
        self.weights.len()
    }

    /// The weight of each group (to be set by the problem).
    pub fn weights_mut(&mut self) -> &mut [f64] {
        &mut self.weights
    }

    /// The weight of each group.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// `out += scale * G^T L^T D L G x`, by a prefix sum, the weights and a suffix sum.
    pub fn mul_vec_add(&self, x: &[f64], scale: f64, out: &mut [f64]) {
        if self.weights.is_empty() {
            return;
        }
        let mut q = self.scratch.borrow_mut();
        self.rows.mul_vec(x, &mut q);
        let s = self.group_size;
        // q <- L q (prefix sums per coordinate), then D, then L^T (suffix sums).
        for r in s..q.len() {
            q[r] += q[r - s];
        }
        for (group, w) in self.weights.iter().enumerate() {
            for v in &mut q[group * s..(group + 1) * s] {
                *v *= w;
            }
        }
        for r in (0..q.len().saturating_sub(s)).rev() {
            q[r] += q[r + s];
        }
        self.rows.tr_mul_vec_add(&q, scale, out);
    }

    /// A size of the chain's entries (largest weight times largest squared row norm times
    /// groups), for relative thresholds.
    pub fn scale(&self) -> f64 {
        let w = self.weights.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let row = (0..self.rows.nrows())
            .map(|r| {
                let (_, v) = self.rows.window(r);
                v.iter().map(|x| x * x).sum::<f64>()
            })
            .fold(0.0, f64::max);
        w * row * self.num_groups() as f64
    }

    /// The dense `G^T L^T D L G`.
    pub fn to_dense(&self) -> DMatrix<f64> {
        let g = self.rows.to_dense();
        let mut lg = g.clone();
        let s = self.group_size;
        for r in s..lg.nrows() {
            let previous = lg.row(r - s).into_owned();
            let mut row = lg.row_mut(r);
            row += previous;
        }
        let mut weighted = lg.clone();
        for (group, w) in self.weights.iter().enumerate() {
            for r in group * s..(group + 1) * s {
                weighted.row_mut(r).scale_mut(*w);
            }
        }
        lg.tr_mul(&weighted)
    }
}

/// `W = band + chain`.
#[derive(Clone, Debug)]
pub struct Hessian {
    /// The local part: energy, sensor terms, constraint curvature.
    pub band: SymmetricBand,
    /// The marker chain (empty without markers).
    pub chain: Chain,
    /// Unknowns whose rows of `W` are zero off the diagonal, with a positive diagonal,
    /// sorted (lifted marker positions): the Newton-KKT factorization eliminates them.
    pub diagonal: Vec<usize>,
}

impl Hessian {
    /// Dimension.
    pub fn dim(&self) -> usize {
        self.band.dim()
    }

    /// Sets the band and the chain's rows and weights to zero.
    pub fn clear(&mut self) {
        self.band.clear();
        self.chain.rows.fill(0.0);
        self.chain.weights.fill(0.0);
    }

    /// `out = W x`.
    pub fn mul_vec(&self, x: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        self.band.mul_vec_add(x, 1.0, out);
        self.chain.mul_vec_add(x, 1.0, out);
    }

    /// A size of the entries of `W`, for relative thresholds.
    pub fn scale(&self) -> f64 {
        self.band.amax().max(self.chain.scale())
    }

    /// The dense `W`.
    pub fn to_dense(&self) -> DMatrix<f64> {
        let mut out = self.band.to_dense();
        if self.chain.num_groups() > 0 {
            out += self.chain.to_dense();
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;
    use rand::{Rng, SeedableRng};

    #[test]
    fn chain_products_match_the_dense_chain() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let windows = vec![(0, 4), (0, 4), (3, 5), (3, 5), (6, 4), (6, 4)];
        let mut chain = Chain::new(10, windows, 2);
        for r in 0..chain.rows().nrows() {
            for v in chain.rows_mut().window_mut(r).1 {
                *v = rng.gen_range(-1.0..1.0);
            }
        }
        chain.weights_mut().copy_from_slice(&[2.0, 0.5, 3.0]);
        // The dense chain by its definition: residual rows sum the groups before them.
        let g = chain.rows().to_dense();
        let mut expected = DMatrix::zeros(10, 10);
        for j in 0..3 {
            for a in 0..2 {
                let mut row = DVector::zeros(10);
                for l in 0..=j {
                    row += g.row(2 * l + a).transpose();
                }
                expected += &row * row.transpose() * chain.weights()[j];
            }
        }
        assert!((chain.to_dense() - &expected).amax() < 1e-12);
        let x: Vec<f64> = (0..10).map(|i| (i as f64).sin()).collect();
        let mut out = vec![0.5; 10];
        chain.mul_vec_add(&x, 2.0, &mut out);
        let reference = &expected * DVector::from_column_slice(&x) * 2.0 + DVector::repeat(10, 0.5);
        assert!((DVector::from_vec(out) - reference).amax() < 1e-12);
    }
}
