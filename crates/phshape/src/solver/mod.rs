//! Equality-constrained nonlinear optimization by Newton/SQP on the KKT system.
//!
//! This module knows nothing about curves: it minimizes a smooth `f(x)` subject to
//! `c(x) = 0` for any [`Problem`] that supplies exact first and second derivatives, with
//! optional *gauge rows*: continuous symmetries of the problem (directions along which
//! neither `f` nor `c` change) along which the step is held fixed so the KKT matrix stays
//! nonsingular (method note, section 3.2).
//!
//! The step solves
//!
//! ```text
//! [ W + dw I   J^T     G^T ] [ d      ]   [ -grad f ]
//! [ J         -dc I    0   ] [ lambda ] = [ -c      ]
//! [ G          0       0   ] [ mu     ]   [  0      ]
//! ```
//!
//! with `W` the Hessian of the Lagrangian, `G` the gauge rows, `dw >= 0` an inertia-free
//! curvature regularization (the tangential part `u` of the step must have
//! `u^T (W + dw I) u >= kappa |u|^2`) and `dc >= 0` a regularization used only when `J` is
//! rank deficient. Globalization: a backtracking line search on the exact l1 merit function
//! `f + nu |c|_1` with a second-order correction against the Maratos effect (Nocedal and
//! Wright, Algorithm 18.3).

mod kkt;
mod sqp;

pub use sqp::{solve, SolverWorkspace};

use nalgebra::DMatrix;

/// A smooth equality-constrained minimization problem `min f(x) s.t. c(x) = 0`.
pub trait Problem {
    /// Number of unknowns `n`.
    fn num_variables(&self) -> usize;
    /// Number of equality constraints `m`.
    fn num_constraints(&self) -> usize;
    /// `f(x)`.
    fn objective(&self, x: &[f64]) -> f64;
    /// Writes `grad f(x)` into `gradient` (length `n`).
    fn objective_gradient(&self, x: &[f64], gradient: &mut [f64]);
    /// Writes `c(x)` into `values` (length `m`).
    fn constraints(&self, x: &[f64], values: &mut [f64]);
    /// Writes the `m x n` Jacobian of `c` at `x`.
    fn constraint_jacobian(&self, x: &[f64], jacobian: &mut DMatrix<f64>);
    /// Writes the `n x n` Hessian of the Lagrangian `f + lambda^T c` at `x`.
    fn lagrangian_hessian(&self, x: &[f64], multipliers: &[f64], hessian: &mut DMatrix<f64>);
    /// Number of gauge rows (continuous symmetries fixed during the step). Default: none.
    fn num_gauge_rows(&self) -> usize {
        0
    }
    /// Writes the gauge rows at `x` (`num_gauge_rows() x n`): each row `g` constrains the step
    /// to `g . d = 0`. It must not be orthogonal to the symmetry's orbit direction.
    fn gauge_rows(&self, _x: &[f64], _rows: &mut DMatrix<f64>) {}
}

/// Solver settings. Tolerances are in the problem's own units.
#[derive(Clone, Debug, PartialEq)]
pub struct SolverOptions {
    /// Iteration cap.
    pub max_iterations: usize,
    /// Converged when `|c(x)|_inf <= constraint_tolerance` ...
    pub constraint_tolerance: f64,
    /// ... and `|grad f + J^T lambda|_inf <= optimality_tolerance * max(1, |grad f|_inf)`.
    pub optimality_tolerance: f64,
}

impl Default for SolverOptions {
    fn default() -> Self {
        Self {
            max_iterations: 200,
            constraint_tolerance: 1e-12,
            optimality_tolerance: 1e-9,
        }
    }
}

/// Why the solver stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Termination {
    /// The KKT conditions hold to tolerance.
    Converged,
    /// The constraints cannot be met: the iterates stopped reducing the constraint violation
    /// (a local minimizer of the violation) with the violation above tolerance.
    Infeasible,
    /// The iteration cap was reached.
    IterationLimit,
    /// The line search found no acceptable step.
    LineSearchFailed,
    /// The KKT system could not be factored even with regularization, or a value was not finite.
    NumericalFailure,
}

/// What happened in a solve.
#[derive(Clone, Debug, PartialEq)]
pub struct SolverReport {
    /// Why the solver stopped.
    pub termination: Termination,
    /// Newton iterations taken.
    pub iterations: usize,
    /// `f` at the final iterate.
    pub objective: f64,
    /// `|c|_inf` at the final iterate.
    pub max_constraint_violation: f64,
    /// Index of the constraint with the largest violation.
    pub worst_constraint: Option<usize>,
    /// `|grad f + J^T lambda|_inf` at the final iterate.
    pub optimality_residual: f64,
}
