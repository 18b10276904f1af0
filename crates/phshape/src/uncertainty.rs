//! The Laplace (Gauss-Newton) uncertainty of the noise-aware estimate.
//!
//! The noise-aware objective is a negative log posterior,
//! `F(x) = w E(x) + sum_k (q_k(x) / sigma_k)^2 / 2`, minimized on the manifold of the hard
//! constraints `c(x) = 0` with the gauge fixed by rows `G` (method note, sections 3.2-3.3).
//! Near the estimate `x*` the posterior is approximately Gaussian on the tangent space of that
//! manifold: with `Z` an orthonormal basis of the null space of `[J; G]` and `H` the
//! Hessian of the Lagrangian `F + lambda^T c` at the estimate (the curvature of `F` along the
//! manifold; where it is not positive definite there, as away from a minimum, the
//! Gauss-Newton Hessian of `F` stands in),
//!
//! ```text
//! Sigma_x = Z (Z^T H Z)^{-1} Z^T.
//! ```
//!
//! Any derived quantity `p(x)` (knot positions, samples, segment lengths) then has the
//! covariance `D Sigma_x D^T` with `D = dp/dx`, taken here by central differences of the
//! spline itself, so that every quantity the spline computes propagates the same way.

use crate::layout::Layout;
use crate::problem::ReconstructionProblem;
use crate::solver::{constrained_covariance, constraint_and_gauge_rows};
use crate::spline::PhSpline;
use nalgebra::{DMatrix, Matrix3, SymmetricEigen, Vector3};

/// Eigenvalues of `A^T A` below this share of the largest span the null space of `A`.
const NULL_SPACE_TOLERANCE: f64 = 1e-10;
/// Eigenvalues of the reduced information below this share of the largest are floored to it:
/// directions neither the data nor the prior determine (none on well-posed problems).
const INFORMATION_FLOOR: f64 = 1e-12;
/// Central-difference step, relative to `1 + |x|_inf` (scaled units).
const DIFFERENCE_STEP: f64 = 1e-6;

/// An orthonormal basis of the null space of `a` (`rows x n`), as the columns of an
/// `n x (n - rank)` matrix.
///
/// The rank is decided on the eigenvalues of `a^T a` ([`NULL_SPACE_TOLERANCE`]). When `a`
/// has full row rank with room to spare, the basis comes from the Householder QR of `a^T`
/// instead (the last `n - rows` columns of its full `Q`), a fraction of the eigenvalue
/// decomposition's cost: `sigma_min >= 1 / |R^{-1}|_F` and `sigma_max <= |R|_F` certify that
/// every eigenvalue `sigma^2` of `a^T a` but the null ones exceeds the tolerance, so both
/// give the same space.
pub(crate) fn null_space_basis(a: &DMatrix<f64>) -> DMatrix<f64> {
    let (rows, n) = a.shape();
    if rows == 0 {
        return DMatrix::identity(n, n);
    }
    if rows < n {
        let qr = a.transpose().qr();
        let r = qr.r();
        let certified = r
            .clone()
            .try_inverse()
            .is_some_and(|inverse| 1.0 / inverse.norm() > NULL_SPACE_TOLERANCE.sqrt() * r.norm());
        if certified {
            let mut q_transpose = DMatrix::identity(n, n);
            qr.q_tr_mul(&mut q_transpose);
            return q_transpose.rows(rows, n - rows).transpose();
        }
    }
    let eigen = SymmetricEigen::new(a.tr_mul(a));
    let largest = eigen.eigenvalues.amax().max(f64::MIN_POSITIVE);
    let columns: Vec<usize> = (0..n)
        .filter(|&i| eigen.eigenvalues[i] <= NULL_SPACE_TOLERANCE * largest)
        .collect();
    DMatrix::from_fn(n, columns.len(), |r, c| eigen.eigenvectors[(r, columns[c])])
}

/// `M = Z^T H Z`, symmetrized: the Hessian on the tangent space of the constraints.
fn reduced_matrix(h: &DMatrix<f64>, z: &DMatrix<f64>) -> DMatrix<f64> {
    let reduced = z.tr_mul(&(h * z));
    (&reduced + reduced.transpose()) * 0.5
}

/// The eigenvalue decomposition of `M`, for [`positive_definite`] and [`floored_inverse`].
fn spectrum(reduced: &DMatrix<f64>) -> SymmetricEigen<f64, nalgebra::Dyn> {
    SymmetricEigen::new(reduced.clone())
}

/// Whether `M` is positive definite (its smallest eigenvalue above the floor).
fn positive_definite(eigen: &SymmetricEigen<f64, nalgebra::Dyn>) -> bool {
    let largest = eigen.eigenvalues.amax();
    eigen.eigenvalues.min() > INFORMATION_FLOOR * largest && largest.is_finite()
}

/// `M^{-1}` from a Cholesky factorization, when it certifies what the eigenvalue path
/// ([`positive_definite`], [`floored_inverse`]) would find: `M` positive definite with
/// `lambda_min >= 1 / |M^{-1}|_F` above [`INFORMATION_FLOOR`] times `|M|_F >= lambda_max`,
/// so that no eigenvalue is floored and the two give the same inverse. `None` otherwise.
fn certified_inverse(reduced: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let inverse = reduced.clone().cholesky()?.inverse();
    (1.0 / inverse.norm() > INFORMATION_FLOOR * reduced.norm()).then_some(inverse)
}

/// `M^{-1}` with the eigenvalues of `M` floored at [`INFORMATION_FLOOR`] times the largest,
/// from its decomposition ([`spectrum`]).
fn floored_inverse(eigen: &SymmetricEigen<f64, nalgebra::Dyn>) -> DMatrix<f64> {
    let floor = INFORMATION_FLOOR * eigen.eigenvalues.amax().max(f64::MIN_POSITIVE);
    let inverse_values = eigen.eigenvalues.map(|v| 1.0 / v.max(floor));
    let v = &eigen.eigenvectors;
    let scaled = DMatrix::from_fn(v.nrows(), v.ncols(), |r, c| v[(r, c)] * inverse_values[c]);
    scaled * v.transpose()
}

/// `Sigma_x` by the null-space basis of `[J; G]` at `x` and the dense reduced Hessian:
/// `hessian` (the Lagrangian's) where it is positive definite on the tangent space, else
/// the Gauss-Newton Hessian (written into `hessian`), eigenvalues floored at
/// [`INFORMATION_FLOOR`]. `O(n^3)`: for what the band route cannot certify.
fn dense_covariance(
    problem: &ReconstructionProblem,
    x: &[f64],
    hessian: &mut crate::solver::Hessian,
) -> DMatrix<f64> {
    let z = null_space_basis(&constraint_and_gauge_rows(problem, x).to_dense());
    let reduced = reduced_matrix(&hessian.to_dense(), &z);
    let inverse = certified_inverse(&reduced).unwrap_or_else(|| {
        // One decomposition for the test and the inverse.
        let eigen = spectrum(&reduced);
        if positive_definite(&eigen) {
            floored_inverse(&eigen)
        } else {
            problem.gauss_newton_hessian(x, hessian);
            floored_inverse(&spectrum(&reduced_matrix(&hessian.to_dense(), &z)))
        }
    });
    &z * inverse * z.transpose()
}

/// The Gaussian (Laplace) approximation of the posterior of a noise-aware estimate.
#[derive(Clone, Debug, PartialEq)]
pub struct Posterior {
    layout: Layout,
    unit_mm: f64,
    base_mm: Vector3<f64>,
    x: Vec<f64>,
    /// Covariance of the unknowns, scaled units.
    covariance: DMatrix<f64>,
}

impl Posterior {
    /// The Laplace approximation at the estimate `x` with constraint multipliers
    /// `multipliers`.
    pub(crate) fn laplace(
        problem: &ReconstructionProblem,
        x: &[f64],
        multipliers: &[f64],
        unit_mm: f64,
        base_mm: Vector3<f64>,
    ) -> Self {
        use crate::solver::Problem;
        // The exact Hessian of the Lagrangian is the curvature of the log posterior on the
        // constraint manifold; at a saddle or an unconverged iterate it may be indefinite
        // there, and the Gauss-Newton information (always semidefinite) stands in.
        let mut structured = problem.hessian_pattern();
        problem.lagrangian_hessian(x, multipliers, &mut structured);
        // From the band factorization of the KKT matrix when it certifies the Hessian
        // positive definite on the constraints' tangent space; the dense route otherwise
        // (with the Gauss-Newton fallback, and the floor on directions nothing determines).
        let covariance = constrained_covariance(problem, x, &structured)
            .unwrap_or_else(|| dense_covariance(problem, x, &mut structured));
        Self {
            layout: problem.layout(),
            unit_mm,
            base_mm,
            x: x.to_vec(),
            covariance,
        }
    }

    /// Covariance of the unknowns (scaled units: coefficients over `sqrt(unit)`).
    pub(crate) fn covariance(&self) -> &DMatrix<f64> {
        &self.covariance
    }

    fn spline_at(&self, x: &[f64]) -> PhSpline {
        let (a, b) = self.layout.coefficients(x, self.unit_mm.sqrt());
        PhSpline::from_coefficients(a, b, self.base_mm)
    }

    /// `d quantity / dx` at the estimate by central differences of the spline in the
    /// unknowns (outputs x unknowns). A shifted unknown changes one coefficient pair, so
    /// each shifted spline is the estimate's with that pair replaced
    /// ([`PhSpline::with_pair`]).
    fn derivative_of(&self, quantity: impl Fn(&PhSpline) -> Vec<f64>) -> DMatrix<f64> {
        let n = self.x.len();
        let step = DIFFERENCE_STEP * (1.0 + self.x.iter().fold(0.0f64, |m, v| m.max(v.abs())));
        let estimate = self.spline_at(&self.x);
        let outputs = quantity(&estimate).len();
        let mut derivative = DMatrix::zeros(outputs, n);
        let mut shifted = self.x.clone();
        let (block, scale) = (self.layout.mode.block_size(), self.unit_mm.sqrt());
        let shifted_spline = |x: &[f64], k: usize| {
            let (a, b) = self.layout.coefficient(x, k);
            estimate.with_pair(k, a * scale, b * scale)
        };
        for j in 0..n {
            shifted[j] = self.x[j] + step;
            let plus = quantity(&shifted_spline(&shifted, j / block));
            shifted[j] = self.x[j] - step;
            let minus = quantity(&shifted_spline(&shifted, j / block));
            shifted[j] = self.x[j];
            for (i, (p, q)) in plus.iter().zip(&minus).enumerate() {
                derivative[(i, j)] = (p - q) / (2.0 * step);
            }
        }
        derivative
    }

    /// Covariance of `quantity(spline)` (any vector the spline determines), by central
    /// differences of the spline in the unknowns.
    pub fn covariance_of(&self, quantity: impl Fn(&PhSpline) -> Vec<f64>) -> DMatrix<f64> {
        let derivative = self.derivative_of(quantity);
        &derivative * &self.covariance * derivative.transpose()
    }

    /// The 3x3 diagonal blocks of the covariance of `quantity(spline)` (`3 count`
    /// values): each block from its rows of `D Sigma` alone, where the whole `D Sigma D^T`
    /// took another product of order `3 count` (a third of the knot covariances' time at
    /// N = 100).
    fn block_covariances(&self, quantity: impl Fn(&PhSpline) -> Vec<f64>) -> Vec<Matrix3<f64>> {
        let derivative = self.derivative_of(quantity);
        let spread = &derivative * &self.covariance;
        (0..derivative.nrows() / 3)
            .map(|i| {
                let block = spread.rows(3 * i, 3) * derivative.rows(3 * i, 3).transpose();
                Matrix3::from_fn(|r, c| 0.5 * (block[(r, c)] + block[(c, r)]))
            })
            .collect()
    }

    /// The 3x3 covariance of every knot position, mm^2 (zero at the anchored base).
    pub fn knot_covariances_mm2(&self) -> Vec<Matrix3<f64>> {
        let knots = self.layout.num_segments + 1;
        self.block_covariances(|s| {
            (0..knots)
                .flat_map(|k| {
                    let p = s.knot_position_mm(k);
                    [p.x, p.y, p.z]
                })
                .collect()
        })
    }

    /// The 3x3 covariance of each of `count` points uniform in arc length (those of
    /// [`PhSpline::sample_uniform`]), mm^2.
    pub fn sample_covariances_mm2(&self, count: usize) -> Vec<Matrix3<f64>> {
        self.block_covariances(|s| {
            s.sample_uniform(count)
                .iter()
                .flat_map(|p| [p.position_mm.x, p.position_mm.y, p.position_mm.z])
                .collect()
        })
    }

    /// One standard deviation of each segment's length, mm (zero for hard lengths).
    pub fn segment_length_std_mm(&self) -> Vec<f64> {
        let full = self.covariance_of(|s| s.segment_lengths_mm());
        full.diagonal().iter().map(|v| v.max(0.0).sqrt()).collect()
    }
}

/// Per-axis standard deviations (square roots of the diagonal) of a covariance.
pub fn axis_std(covariance: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::from_fn(|i, _| covariance[(i, i)].max(0.0).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_null_space_basis_is_orthonormal_and_annihilated() {
        let a = DMatrix::from_row_slice(2, 4, &[1.0, 2.0, 0.0, -1.0, 0.0, 1.0, 1.0, 3.0]);
        let z = null_space_basis(&a);
        assert_eq!(z.ncols(), 2);
        assert!((&a * &z).amax() < 1e-12);
        assert!((z.tr_mul(&z) - DMatrix::identity(2, 2)).amax() < 1e-12);
        // Rows that are (nearly) equal: the rank is decided on the eigenvalues.
        for gap in [0.0, 1e-7] {
            let mut twice =
                DMatrix::from_row_slice(2, 4, &[1.0, 2.0, 0.0, -1.0, 1.0, 2.0, 0.0, -1.0]);
            twice[(1, 2)] = gap;
            let z = null_space_basis(&twice);
            assert_eq!(z.ncols(), 3, "gap {gap}");
            assert!((z.tr_mul(&z) - DMatrix::identity(3, 3)).amax() < 1e-12);
            assert!((&twice * &z).amax() < 1e-6, "gap {gap}");
        }
    }

    /// On solved reconstructions (coefficient form, markers in the chain; hard lengths, or
    /// extensible ones with no constraint rows but the gauge) the band route certifies the
    /// Hessian and gives the dense route's covariance.
    #[test]
    fn the_band_covariance_is_the_dense_one_on_reconstructions() {
        use crate::benchmark::{estimate_only, rod, Sensors};
        use crate::layout::Mode;
        use crate::problem::{Formulation, Selection};
        use crate::solver::{Problem, SolverOptions, Termination};
        let extensible = crate::NoiseModel {
            sigma_length_mm: Some(0.5),
            ..crate::NoiseModel::default()
        };
        for (n, sensors, noise) in [
            (3, Sensors::Vision, crate::NoiseModel::default()),
            (3, Sensors::P23, crate::NoiseModel::default()),
            (6, Sensors::Fusion, crate::NoiseModel::default()),
            (12, Sensors::Vision, crate::NoiseModel::default()),
            (12, Sensors::Imu, crate::NoiseModel::default()),
            (6, Sensors::Fusion, extensible),
            (12, Sensors::Vision, extensible),
        ] {
            let m = rod(n, sensors, 1.0).unwrap();
            let layout = Layout {
                mode: Mode::Spatial,
                num_segments: n,
            };
            let unit = m.total_length_mm() / n as f64;
            let selection = Selection {
                positions: sensors != Sensors::Imu,
                tangents: sensors != Sensors::Vision,
            };
            let problem = ReconstructionProblem::map(layout, &m, unit, selection, &noise);
            let previous = crate::reconstruct(&rod(n, sensors, 0.99).unwrap(), &estimate_only());
            let start = crate::reconstruct::warm_start(layout, &previous.unwrap().spline, unit)
                .expect("same layout");
            let mut formulation = Formulation::new(problem);
            let report = formulation.solve(&start, &SolverOptions::default());
            assert_eq!(
                report.termination,
                Termination::Converged,
                "N = {n}, {sensors}"
            );
            let (x, y) = (
                formulation.solution().to_vec(),
                formulation.multipliers().to_vec(),
            );
            let problem = formulation.into_problem();
            let mut hessian = problem.hessian_pattern();
            problem.lagrangian_hessian(&x, &y, &mut hessian);
            let band = constrained_covariance(&problem, &x, &hessian)
                .unwrap_or_else(|| panic!("N = {n}, {sensors}: not certified"));
            let dense = dense_covariance(&problem, &x, &mut hessian);
            let error = (&band - &dense).amax();
            assert!(
                error < 1e-9 * dense.amax(),
                "N = {n}, {sensors}: {error} of {}",
                dense.amax()
            );
        }
    }

    #[test]
    fn the_reduced_inverse_is_the_constrained_covariance() {
        // Gaussian with precision H on the plane x0 + x1 + x2 = 0: the covariance is the
        // top-left block of the inverse of the KKT matrix [[H, a^T], [a, 0]].
        let h = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, 0.0, 1.0, 3.0, 0.5, 0.0, 0.5, 2.0]);
        let a = DMatrix::from_row_slice(1, 3, &[1.0, 1.0, 1.0]);
        let z = null_space_basis(&a);
        let sigma = &z * floored_inverse(&spectrum(&reduced_matrix(&h, &z))) * z.transpose();
        let mut kkt = DMatrix::zeros(4, 4);
        kkt.view_mut((0, 0), (3, 3)).copy_from(&h);
        kkt.view_mut((3, 0), (1, 3)).copy_from(&a);
        kkt.view_mut((0, 3), (3, 1)).copy_from(&a.transpose());
        let block = kkt.try_inverse().unwrap().view((0, 0), (3, 3)).into_owned();
        assert!((&sigma - &block).amax() < 1e-12, "{sigma} vs {block}");
        assert!((&a * &sigma).amax() < 1e-12);
        // The Cholesky path certifies this well-posed case and agrees.
        let certified = certified_inverse(&reduced_matrix(&h, &z)).expect("well conditioned");
        let certified = &z * certified * z.transpose();
        assert!(
            (&certified - &block).amax() < 1e-12,
            "{certified} vs {block}"
        );
        // Indefinite on the plane, or nearly singular there: left to the eigenvalue path.
        let indefinite = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, -2.0, 1.0]));
        assert!(certified_inverse(&reduced_matrix(&indefinite, &z)).is_none());
        let v = nalgebra::DVector::from_vec(vec![1.0, -1.0, 0.0]);
        let flat = &v * v.transpose() + DMatrix::identity(3, 3) * 1e-14;
        assert!(certified_inverse(&reduced_matrix(&flat, &z)).is_none());
    }
}
