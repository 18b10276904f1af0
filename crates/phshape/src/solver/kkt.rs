//! Assembly and factorization of the regularized KKT matrix.

use nalgebra::{DMatrix, DVector, LU};

/// The KKT matrix of one Newton step and its LU factors.
pub(crate) struct KktSystem {
    n: usize,
    m: usize,
    gauge: usize,
    matrix: DMatrix<f64>,
    factors: Option<LU<f64, nalgebra::Dyn, nalgebra::Dyn>>,
}

impl KktSystem {
    pub fn new(n: usize, m: usize, gauge: usize) -> Self {
        let size = n + m + gauge;
        Self {
            n,
            m,
            gauge,
            matrix: DMatrix::zeros(size, size),
            factors: None,
        }
    }

    /// Builds `[[W + dw I, J^T, G^T], [J, -dc I, 0], [G, 0, 0]]` and factors it. Returns
    /// false when the factorization failed (an exactly zero pivot).
    pub fn assemble_and_factor(
        &mut self,
        hessian: &DMatrix<f64>,
        jacobian: &DMatrix<f64>,
        gauge_rows: &DMatrix<f64>,
        hessian_shift: f64,
        constraint_shift: f64,
    ) -> bool {
        let (n, m, g) = (self.n, self.m, self.gauge);
        let k = &mut self.matrix;
        k.fill(0.0);
        k.view_mut((0, 0), (n, n)).copy_from(hessian);
        for i in 0..n {
            k[(i, i)] += hessian_shift;
        }
        k.view_mut((n, 0), (m, n)).copy_from(jacobian);
        k.view_mut((0, n), (n, m)).copy_from(&jacobian.transpose());
        for i in 0..m {
            k[(n + i, n + i)] = -constraint_shift;
        }
        if g > 0 {
            k.view_mut((n + m, 0), (g, n)).copy_from(gauge_rows);
            k.view_mut((0, n + m), (n, g))
                .copy_from(&gauge_rows.transpose());
        }
        let lu = self.matrix.clone().lu();
        let ok = lu.is_invertible();
        self.factors = Some(lu);
        ok
    }

    /// Solves with the current factors. Returns `None` when the solution is not finite or its
    /// residual shows the matrix is numerically singular.
    pub fn solve(&self, rhs: &DVector<f64>) -> Option<DVector<f64>> {
        let lu = self.factors.as_ref()?;
        let solution = lu.solve(rhs)?;
        if !solution.iter().all(|v| v.is_finite()) {
            return None;
        }
        let residual = &self.matrix * &solution - rhs;
        let scale = rhs.amax() + self.matrix.amax() * solution.amax();
        if residual.amax() > 1e-9 * scale.max(f64::MIN_POSITIVE) {
            return None;
        }
        Some(solution)
    }
}
