//! Equality-constrained nonlinear optimization with exact second derivatives.
//!
//! This module knows nothing about curves: it minimizes a smooth `f(x)` subject to
//! `c(x) = 0` for any [`Problem`] that supplies exact first and second derivatives, with
//! optional *gauge rows*: continuous symmetries of the problem (directions along which
//! neither `f` nor `c` change) that must be held fixed for the Newton systems to be
//! nonsingular (method note, section 3.2).
//!
//! The method is a Byrd-Omojokun trust-region SQP: see [`trust_region`](self) for the
//! normal and tangential steps. It needs no positive-definite Hessian (negative curvature is
//! followed to the trust-region boundary), copes with rank-deficient and over-determined
//! Jacobians (the normal step is a regularized minimum-norm least-squares step: a nearly
//! straight segment makes its length and chord rows almost equal), and takes full Newton-KKT
//! steps near a regular solution, so the final convergence is quadratic. A violation that
//! stops falling at a stationary point of `|c|^2` is reported as
//! [`Termination::Infeasible`].

mod covariance;
mod derivative_check;
mod hessian;
mod kkt;
mod sparse;
mod trust_region;

pub(crate) use covariance::constrained_covariance;
pub use derivative_check::{check_derivatives, DerivativeCheck};
pub use hessian::{Chain, Hessian};
pub(crate) use sparse::dot;
pub use sparse::{BandCholesky, BandLu, RowWindows, SymmetricBand, SymmetricSink};
pub use trust_region::{solve, SolverWorkspace};

/// The rows `[J; G]` of `problem` at `x`: its constraints' Jacobian, then its gauge rows
/// (the local ones), each on its window.
pub(crate) fn constraint_and_gauge_rows(problem: &impl Problem, x: &[f64]) -> RowWindows {
    let mut jacobian = problem.jacobian_pattern();
    problem.constraint_jacobian(x, &mut jacobian);
    let mut gauge = problem.gauge_pattern();
    problem.gauge_rows(x, &mut gauge);
    let window = |rows: &RowWindows, i: usize| (rows.window(i).0, rows.window(i).1.len());
    let windows = (0..jacobian.nrows())
        .map(|i| window(&jacobian, i))
        .chain((0..gauge.nrows()).map(|i| window(&gauge, i)));
    let mut rows = RowWindows::new(problem.num_variables(), windows.collect::<Vec<_>>());
    rows.copy_rows_from(&jacobian, 0);
    rows.copy_rows_from(&gauge, jacobian.nrows());
    rows
}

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
    /// The windows of the Jacobian's rows (values zero). Default: dense rows.
    fn jacobian_pattern(&self) -> RowWindows {
        let n = self.num_variables();
        RowWindows::new(n, (0..self.num_constraints()).map(|_| (0, n)))
    }
    /// Writes the `m x n` Jacobian of `c` at `x` into the windows of
    /// [`Problem::jacobian_pattern`].
    fn constraint_jacobian(&self, x: &[f64], jacobian: &mut RowWindows);
    /// Sub-diagonals of the band part of the Hessian. Default: dense.
    fn hessian_bandwidth(&self) -> usize {
        self.num_variables().saturating_sub(1)
    }
    /// Rows of the Hessian's chain (see [`Hessian`]). Default: none.
    fn num_chain_rows(&self) -> usize {
        0
    }
    /// The zero Hessian of this problem's shape. Default: a band of
    /// [`Problem::hessian_bandwidth`] and no chain.
    fn hessian_pattern(&self) -> Hessian {
        let n = self.num_variables();
        Hessian {
            band: SymmetricBand::zeros(n, self.hessian_bandwidth()),
            chain: Chain::empty(n),
            diagonal: Vec::new(),
        }
    }
    /// Writes the Hessian of the Lagrangian `f + lambda^T c` at `x` into a Hessian of the
    /// shape of [`Problem::hessian_pattern`].
    fn lagrangian_hessian(&self, x: &[f64], multipliers: &[f64], hessian: &mut Hessian);
    /// The Hessian of a solve's first model, at its start `x`; `warm` when `x` solved a
    /// nearby problem ([`SolverOptions::warm_start`]). A problem whose Hessian weighs
    /// curvature by residuals or multipliers may leave out, or estimate, the solution's
    /// there: at a start that did not see the data (a seed, the previous frame's solution)
    /// the residuals, and the least-squares multipliers fitted to them, are mostly what the
    /// solve will remove. Default: [`Problem::lagrangian_hessian`].
    fn start_lagrangian_hessian(
        &self,
        x: &[f64],
        multipliers: &[f64],
        _warm: bool,
        hessian: &mut Hessian,
    ) {
        self.lagrangian_hessian(x, multipliers, hessian);
    }
    /// Number of gauge rows (continuous symmetries fixed during the step). Default: none.
    fn num_gauge_rows(&self) -> usize {
        0
    }
    /// The windows of the gauge rows (their lengths fixed; [`Problem::gauge_rows`] may move
    /// them). Default: dense rows.
    fn gauge_pattern(&self) -> RowWindows {
        let n = self.num_variables();
        RowWindows::new(n, (0..self.num_gauge_rows()).map(|_| (0, n)))
    }
    /// Writes the gauge rows at `x` (`num_gauge_rows() x n`): each row `g` constrains the step
    /// to `g . d = 0`. It must not be orthogonal to the symmetry's orbit direction.
    fn gauge_rows(&self, _x: &[f64], _rows: &mut RowWindows) {}
    /// Whether the (single) gauge row stands in for a whole orbit ([`Problem::gauge_orbit`]):
    /// the step is then kept orthogonal to the orbit, and the gauge row only anchors the
    /// banded factorization. Default: no.
    fn has_gauge_orbit(&self) -> bool {
        false
    }
    /// The whole orbit direction of the gauge symmetry at `x` into `orbit` (length `n`), for
    /// problems with [`Problem::has_gauge_orbit`].
    fn gauge_orbit(&self, _x: &[f64], _orbit: &mut [f64]) {}
    /// How far the step `d` at `x` moves what the solution is used for (for a curve: its
    /// knots), to first order, in the problem's units; `None` (the default) when the problem
    /// has no such measure. Used by [`SolverOptions::shape_tolerance`].
    fn shape_change(&self, _x: &[f64], _d: &[f64]) -> Option<f64> {
        None
    }
    /// The trial point of the step `d` at `x` into `out`: `x + d` (the default), or a point
    /// that agrees with it to first order and follows the problem's geometry. Returns the
    /// largest angle (radians) by which the curve turns a part of `x` (0 for a straight
    /// line): the solver cuts a step that turns by more than a radian, where the quadratic
    /// model of a rotation no longer holds.
    fn retract(&self, x: &[f64], d: &[f64], out: &mut [f64]) -> f64 {
        for ((o, x), d) in out.iter_mut().zip(x).zip(d) {
            *o = x + d;
        }
        0.0
    }
    /// The size of each unknown's unit in the problem's natural units, into `units`
    /// (length `n`, filled with ones before the call; the default leaves them), for a
    /// problem that scales some unknowns so that its trust region weighs them apart. The
    /// solver reads its tests in natural units: the stationarity and the gradient of the
    /// convergence test are divided by the units, the steps whose Newton constants decide
    /// the chord steps multiplied by them. A scaling then changes the steps only where the
    /// trust region bounds them (the Newton step does not depend on the unknowns' units).
    fn unknown_units(&self, _units: &mut [f64]) {}
    /// Carries `v`, a direction at `x` (a correction solved with `x`'s Jacobian), to the
    /// trial point of the step `d` ([`Problem::retract`]), in place: where the retraction
    /// rotates parts of `x`, the same rotations of `v`'s parts. Default: unchanged (for
    /// `x + d`).
    fn transport(&self, _x: &[f64], _d: &[f64], _v: &mut [f64]) {}
    /// Adds to `hessian` the second-order term that [`Problem::retract`]'s curve adds to the
    /// Lagrangian, given its gradient `G` at `x`: for `R(x, d) = x + d + e(d)` with
    /// `e = O(|d|^2)`, `L(R(x, d)) = L(x + d) + G . e(d) + O(|d|^3)`, the term `G . e(d)`
    /// as a quadratic form in `d` (a Riemannian Hessian). Default: none (`R = x + d`).
    fn add_retraction_curvature(
        &self,
        _x: &[f64],
        _lagrangian_gradient: &[f64],
        _hessian: &mut Hessian,
    ) {
    }
    /// Whether the solver takes its faster steps (default: no; see [`solve`]): where the
    /// Hessian has negative curvature on the constraints' null space, the Newton step of
    /// `W + delta I` before Steihaug's method; the trust radius doubled from a ratio of 0.5
    /// instead of 0.75; second-order corrections repeated on rejected steps and tried on
    /// poor ones. A problem whose solution branch the path decides may prefer the default.
    fn shifted_newton(&self) -> bool {
        false
    }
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
    /// Keep one [`IterationRecord`] per iteration in the workspace (for diagnostics).
    pub record_history: bool,
    /// Before the SQP iterations, restore feasibility by Levenberg-Marquardt on `|c|^2`
    /// (useful from starts far from the constraints, such as restarts).
    pub restore_first: bool,
    /// Also converged when a full Newton step, accepted, moved the solution by at most this
    /// much ([`Problem::shape_change`]) and the new iterate meets `constraint_tolerance`: for
    /// problems whose unknowns can still travel far along directions the solution barely
    /// depends on. `0` (the default) keeps only the KKT test.
    pub shape_tolerance: f64,
    /// `x0` is the solution of a nearby problem (the previous frame's): its first gradient
    /// comes from the change of the data, so the first model leaves out
    /// [`Problem::add_retraction_curvature`] (with it, warm N = 3 fusion frames took 7
    /// iterations instead of 4-5) and tells [`Problem::start_lagrangian_hessian`] the start
    /// is warm; and the trust radius starts at most where the last solve of the same
    /// workspace ended, at least a thousandth of the cold radius. Set by `Tracker` and
    /// `reconstruct_from`.
    pub warm_start: bool,
    /// Reuse the last Hessian and KKT factorization for one step when the Newton steps so
    /// far predict that this chord step (nearly) meets the tolerances too (the default; see
    /// `CHORD_PREDICTION` in `solver/trust_region.rs`). `false` takes a Newton step at every
    /// iterate.
    pub chord_steps: bool,
    /// Try the full-space Newton step (one solve of the KKT system for `[-grad f; -c]`; for
    /// a chord step, of the last one for `[-grad L; -c]`) before the composite one, at the
    /// start and after each accepted full Newton step; it is taken when the KKT system's
    /// inertia shows the Hessian positive definite on the constraints' null space and it
    /// fits the radius: then it is the composite step itself, for one KKT solve instead of
    /// the normal step's two normal-equation solves and the tangential step's KKT solve (the
    /// default). `false` always takes the composite step.
    pub full_space_steps: bool,
}

/// One iteration of a solve, kept when [`SolverOptions::record_history`] is set.
#[derive(Clone, Debug, PartialEq)]
pub struct IterationRecord {
    /// `f` at the iterate.
    pub objective: f64,
    /// `|c|_inf` at the iterate.
    pub violation: f64,
    /// `|grad f + J^T lambda|_inf` at the iterate.
    pub optimality: f64,
    /// Trust radius after the step.
    pub radius: f64,
    /// Merit penalty `nu`.
    pub penalty: f64,
    /// `|d|_2` of the trial step.
    pub step_norm: f64,
    /// Actual over predicted merit reduction.
    pub ratio: f64,
    /// Whether the step was taken.
    pub accepted: bool,
    /// Whether the second-order correction was used.
    pub second_order_correction: bool,
    /// Whether the step reused the previous iterate's Hessian and KKT factorization
    /// ([`SolverOptions::chord_steps`]).
    pub chord: bool,
    /// Whether the step was the full-space Newton step ([`SolverOptions::full_space_steps`]).
    pub full_space: bool,
}

impl Default for SolverOptions {
    fn default() -> Self {
        Self {
            max_iterations: 500,
            constraint_tolerance: 1e-12,
            optimality_tolerance: 1e-9,
            record_history: false,
            restore_first: false,
            shape_tolerance: 0.0,
            warm_start: false,
            chord_steps: true,
            full_space_steps: true,
        }
    }
}

/// Why the solver stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Termination {
    /// The KKT conditions hold to tolerance (or, with [`SolverOptions::shape_tolerance`], the
    /// constraints do and the last full Newton step moved the solution by less than it).
    Converged,
    /// The constraints cannot be met: the iterates stopped reducing the constraint violation
    /// (a local minimizer of the violation) with the violation above tolerance.
    Infeasible,
    /// The iteration cap was reached.
    IterationLimit,
    /// The trust region collapsed: no step improves the merit function, away from a
    /// stationary point of the violation.
    Stalled,
    /// A value became NaN or infinite.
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
