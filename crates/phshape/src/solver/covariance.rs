//! The covariance of a constrained Gaussian from the band factorization of its KKT matrix.
//!
//! A Gaussian with precision `H` restricted to the null space of the rows `A` (the
//! constraints' Jacobian and the gauge rows) has the covariance
//!
//! ```text
//! Sigma = Z (Z^T H Z)^{-1} Z^T,   Z an orthonormal basis of null(A),
//! ```
//!
//! which is the primal block of the inverse of the KKT matrix: `K [s; y] = [b; 0]`, with
//! `K = [[H, A^T], [A, 0]]`, gives `s = Sigma b` whenever `H` is positive definite on
//! `null(A)` (then `A s = 0`, and `H s - b` lies in the row space of `A`). The solver's
//! band `L D L^T` of `K` ([`LiftedKkt`], the markers' chain lifted into the system) makes
//! each column `O(n)`; the dense route (a null-space basis and two products of order `n`)
//! is `O(n^3)`, and it was 87 % of a default N = 100 reconstruction (42 ms).

use super::kkt::LiftedKkt;
use super::{constraint_and_gauge_rows, Hessian, Problem};
use nalgebra::DMatrix;

/// Columns of the covariance solved together ([`LiftedKkt::solve_unit_columns`]): 16
/// right-hand sides share each pass over `L`, 128 bytes per row.
const COLUMN_BLOCK: usize = 16;

/// `Sigma` for the Hessian `hessian` (of `problem`'s shape, [`Problem::hessian_pattern`])
/// and the rows `[J; G]` of `problem` at `x` (its local gauge rows), column by column from
/// the factored KKT matrix. `None` when `hessian` is not positive definite on the null space
/// of the rows as the factorization's inertia tells (or the inertia is unknown: the band
/// factorization fell back to its LU), or a column is not finite.
pub(crate) fn constrained_covariance(
    problem: &impl Problem,
    x: &[f64],
    hessian: &Hessian,
) -> Option<DMatrix<f64>> {
    let n = problem.num_variables();
    let rows = constraint_and_gauge_rows(problem, x);
    // (A factorization orders and sizes the system itself.)
    let mut kkt = LiftedKkt::default();
    if !kkt.factor(hessian, &rows, None) {
        return None;
    }
    let mut covariance = DMatrix::zeros(n, n);
    let (mut unit, mut column) = (vec![0.0; n], vec![0.0; n]);
    let mut j = 0;
    while j < n {
        // After the first, checked solve (whose pivots give the inertia), the columns go
        // in blocks through one pass of the factorization each where it allows.
        let block = j..(j + COLUMN_BLOCK).min(n);
        if j > 0 && kkt.solve_unit_columns(n, block.clone(), &mut covariance) {
            j = block.end;
            continue;
        }
        unit[j] = 1.0;
        let solved = kkt.solve(&unit, &mut column);
        unit[j] = 0.0;
        if !solved || (j == 0 && !kkt.minimizes_on_null_space()) {
            return None;
        }
        covariance.column_mut(j).copy_from_slice(&column);
        j += 1;
    }
    if covariance.iter().any(|v| !v.is_finite()) {
        return None;
    }
    Some((&covariance + covariance.transpose()) * 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::{RowWindows, SymmetricSink};

    /// `n` unknowns with a tridiagonal precision (`2 + 0.1 i` on the diagonal, 0.5 beside
    /// it) and the constraint `x_0 + x_1 = 0`; no gauge, no chain.
    struct Toy {
        n: usize,
    }

    impl Problem for Toy {
        fn num_variables(&self) -> usize {
            self.n
        }
        fn num_constraints(&self) -> usize {
            1
        }
        fn objective(&self, _: &[f64]) -> f64 {
            0.0
        }
        fn objective_gradient(&self, _: &[f64], gradient: &mut [f64]) {
            gradient.fill(0.0);
        }
        fn constraints(&self, x: &[f64], values: &mut [f64]) {
            values[0] = x[0] + x[1];
        }
        fn jacobian_pattern(&self) -> RowWindows {
            RowWindows::new(self.n, [(0, 2)])
        }
        fn constraint_jacobian(&self, _: &[f64], jacobian: &mut RowWindows) {
            jacobian.window_mut(0).1.copy_from_slice(&[1.0, 1.0]);
        }
        fn hessian_bandwidth(&self) -> usize {
            1
        }
        fn lagrangian_hessian(&self, _: &[f64], _: &[f64], hessian: &mut Hessian) {
            hessian.clear();
            for i in 0..self.n {
                hessian.band.add_entry(i, i, 2.0 + 0.1 * i as f64);
                if i > 0 {
                    hessian.band.add_entry(i, i - 1, 0.5);
                }
            }
        }
    }

    /// The columns solved from the band KKT factorization are the null-space formula's.
    #[test]
    fn the_kkt_columns_are_the_null_space_covariance() {
        let problem = Toy { n: 9 };
        let x = vec![0.0; 9];
        let mut hessian = problem.hessian_pattern();
        problem.lagrangian_hessian(&x, &[0.0], &mut hessian);
        let sigma = constrained_covariance(&problem, &x, &hessian).expect("positive definite");
        let h = hessian.to_dense();
        let a = DMatrix::from_fn(1, 9, |_, j| if j < 2 { 1.0 } else { 0.0 });
        let z = crate::uncertainty::null_space_basis(&a);
        let reduced = z.tr_mul(&(&h * &z));
        let expected = &z * reduced.try_inverse().expect("regular") * z.transpose();
        assert!(
            (&sigma - &expected).amax() < 1e-12 * expected.amax(),
            "{sigma} vs {expected}"
        );
        assert!((&a * &sigma).amax() < 1e-12);
        // Negative curvature on the null space: no covariance.
        let mut indefinite = problem.hessian_pattern();
        problem.lagrangian_hessian(&x, &[0.0], &mut indefinite);
        indefinite.band.add_entry(5, 5, -10.0);
        assert!(constrained_covariance(&problem, &x, &indefinite).is_none());
    }
}
