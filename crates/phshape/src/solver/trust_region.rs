//! Byrd-Omojokun trust-region SQP (Nocedal and Wright, section 18.5), dense.
//!
//! Each iteration splits the step `d = v + t`:
//!
//! * **normal step** `v`: reduces the linearized violation, `min |c + J v|` within `0.8 Delta`,
//!   by a dogleg between the Cauchy step and the minimum-norm Gauss-Newton step
//!   `-J^T (J J^T + eps I)^{-1} c` (well defined for rank-deficient or over-determined `J`);
//! * **tangential step** `t`: `min (g + W v)^T t + t^T W t / 2` on the null space of `[J; G]`
//!   (constraints and gauge rows) within the rest of the radius, by Steihaug's projected
//!   conjugate gradients, which follows negative curvature to the boundary instead of
//!   needing a positive-definite `W`.
//!
//! The step is judged on the merit `f + nu |c|_2` by the ratio of actual to predicted
//! reduction, with a second-order correction against the Maratos effect; multipliers are the
//! least-squares ones at each iterate. With the radius inactive the step is the Newton-KKT
//! step, so convergence is quadratic near a regular solution.

use super::{IterationRecord, Problem, SolverOptions, SolverReport, Termination};
use nalgebra::{Cholesky, DMatrix, DVector, Dyn};

/// Share of the radius the normal step may use.
const NORMAL_SHARE: f64 = 0.8;
/// Smallest acceptable ratio of actual to predicted merit reduction.
const ACCEPT_RATIO: f64 = 1e-8;
/// Radius below which (relative to `1 + |x|`) no further progress is possible.
const MIN_RADIUS: f64 = 1e-14;
/// Relative regularization of `A A^T` (rank-deficient constraint Jacobians).
const PROJECTION_REGULARIZATION: f64 = 1e-13;
/// `|J^T c| <= this * |J| |c|`: the violation is (nearly) stationary.
const STATIONARY_VIOLATION: f64 = 1e-3;
/// How far above the optimality tolerance a feasible point may stop when the trust region
/// collapses at the floor of floating point (ill-conditioned constraints).
const FLOOR_FACTOR: f64 = 1e3;
/// Iterations without a 0.1 % drop of the violation, at a stationary point of the violation,
/// before an infeasibility verdict.
const STALL_ITERATIONS: usize = 12;

/// All buffers of a solve, sized once for a problem shape and reused across solves.
pub struct SolverWorkspace {
    x: DVector<f64>,
    multipliers: DVector<f64>,
    gradient: DVector<f64>,
    constraints: DVector<f64>,
    jacobian: DMatrix<f64>,
    hessian: DMatrix<f64>,
    gauge_rows: DMatrix<f64>,
    trial_x: DVector<f64>,
    trial_constraints: DVector<f64>,
    history: Vec<IterationRecord>,
}

impl SolverWorkspace {
    /// Buffers for `problem`'s dimensions.
    pub fn new(problem: &impl Problem) -> Self {
        let (n, m, g) = (
            problem.num_variables(),
            problem.num_constraints(),
            problem.num_gauge_rows(),
        );
        Self {
            x: DVector::zeros(n),
            multipliers: DVector::zeros(m),
            gradient: DVector::zeros(n),
            constraints: DVector::zeros(m),
            jacobian: DMatrix::zeros(m, n),
            hessian: DMatrix::zeros(n, n),
            gauge_rows: DMatrix::zeros(g, n),
            trial_x: DVector::zeros(n),
            trial_constraints: DVector::zeros(m),
            history: Vec::new(),
        }
    }

    /// Whether the buffers fit `problem`.
    pub fn fits(&self, problem: &impl Problem) -> bool {
        self.x.len() == problem.num_variables()
            && self.constraints.len() == problem.num_constraints()
            && self.gauge_rows.nrows() == problem.num_gauge_rows()
    }

    /// The final iterate of the last solve.
    pub fn solution(&self) -> &[f64] {
        self.x.as_slice()
    }

    /// The Lagrange multipliers of the last solve.
    pub fn multipliers(&self) -> &[f64] {
        self.multipliers.as_slice()
    }

    /// The iterations of the last solve, when [`SolverOptions::record_history`] was set.
    pub fn history(&self) -> &[IterationRecord] {
        &self.history
    }
}

fn max_abs(v: &DVector<f64>) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// Projection onto the null space of `A = [J; G]` and minimum-norm solves with `A`, from one
/// Cholesky factorization of `A A^T + eps I`.
struct NullSpace {
    a: DMatrix<f64>,
    factor: Option<Cholesky<f64, Dyn>>,
}

impl NullSpace {
    fn new(jacobian: &DMatrix<f64>, gauge_rows: &DMatrix<f64>) -> Self {
        let (m, g, n) = (jacobian.nrows(), gauge_rows.nrows(), jacobian.ncols());
        let mut a = DMatrix::zeros(m + g, n);
        a.view_mut((0, 0), (m, n)).copy_from(jacobian);
        if g > 0 {
            a.view_mut((m, 0), (g, n)).copy_from(gauge_rows);
        }
        let factor = if m + g == 0 {
            None
        } else {
            let mut normal = &a * a.transpose();
            let shift = PROJECTION_REGULARIZATION * normal.diagonal().amax().max(1e-300);
            for i in 0..m + g {
                normal[(i, i)] += shift;
            }
            normal.cholesky()
        };
        Self { a, factor }
    }

    /// `(A A^T)^{-1} rhs`, with two steps of iterative refinement that remove the bias of
    /// the regularization wherever `A A^T` is nonsingular.
    fn solve_normal(&self, rhs: &DVector<f64>) -> Option<DVector<f64>> {
        let f = self.factor.as_ref()?;
        let mut y = f.solve(rhs);
        for _ in 0..2 {
            let residual = rhs - &self.a * self.a.tr_mul(&y);
            y += f.solve(&residual);
        }
        Some(y)
    }

    /// `r - A^T (A A^T)^{-1} A r`.
    fn project(&self, r: &DVector<f64>) -> DVector<f64> {
        match self.solve_normal(&(&self.a * r)) {
            Some(y) => r - self.a.tr_mul(&y),
            None => r.clone(),
        }
    }

    /// The minimum-norm `y` with `A y = -rhs` (rhs given for the constraint rows only).
    fn min_norm_correction(&self, constraint_rhs: &DVector<f64>) -> DVector<f64> {
        let mut full = DVector::zeros(self.a.nrows());
        full.rows_mut(0, constraint_rhs.len())
            .copy_from(constraint_rhs);
        match self.solve_normal(&full) {
            Some(y) => -self.a.tr_mul(&y),
            None => DVector::zeros(self.a.ncols()),
        }
    }

    /// Least-squares multipliers of the rows of `A`: `argmin |g + A^T y|`.
    fn multipliers(&self, gradient: &DVector<f64>) -> Option<DVector<f64>> {
        self.solve_normal(&-(&self.a * gradient))
    }
}

/// The dogleg normal step for `min |c + J v|` within `radius`.
fn normal_step(
    jacobian: &DMatrix<f64>,
    constraints: &DVector<f64>,
    null_space: &NullSpace,
    radius: f64,
) -> DVector<f64> {
    let n = jacobian.ncols();
    if constraints.is_empty() || max_abs(constraints) == 0.0 {
        return DVector::zeros(n);
    }
    let newton = null_space.min_norm_correction(constraints);
    if newton.norm() <= radius {
        return newton;
    }
    let steepest = jacobian.tr_mul(constraints);
    let j_steepest = jacobian * &steepest;
    let denominator = j_steepest.norm_squared();
    if denominator == 0.0 {
        return DVector::zeros(n);
    }
    let cauchy = &steepest * (-steepest.norm_squared() / denominator);
    let cauchy_norm = cauchy.norm();
    if cauchy_norm >= radius {
        return cauchy * (radius / cauchy_norm);
    }
    // Point on cauchy + s (newton - cauchy) at the boundary.
    let diff = &newton - &cauchy;
    let (a, b, c) = (
        diff.norm_squared(),
        2.0 * cauchy.dot(&diff),
        cauchy_norm * cauchy_norm - radius * radius,
    );
    let s = (-b + (b * b - 4.0 * a * c).max(0.0).sqrt()) / (2.0 * a);
    cauchy + diff * s
}

/// The Newton step of `min r0^T t + t^T W t / 2` on the null space of `A`, from one LU of
/// `[[W, A^T], [A, 0]]`, when it lies within `radius` and the curvature along it is positive
/// (the common case near a solution); `None` otherwise, for Steihaug's method to take over.
fn newton_tangential_step(
    hessian: &DMatrix<f64>,
    linear: &DVector<f64>,
    null_space: &NullSpace,
    radius: f64,
) -> Option<DVector<f64>> {
    let n = linear.len();
    let rows = null_space.a.nrows();
    let mut kkt = DMatrix::zeros(n + rows, n + rows);
    kkt.view_mut((0, 0), (n, n)).copy_from(hessian);
    kkt.view_mut((n, 0), (rows, n)).copy_from(&null_space.a);
    kkt.view_mut((0, n), (n, rows))
        .copy_from(&null_space.a.transpose());
    let mut rhs = DVector::zeros(n + rows);
    rhs.rows_mut(0, n).copy_from(&-linear);
    let solution = kkt.lu().solve(&rhs)?;
    let t = solution.rows(0, n).into_owned();
    let curvature = t.dot(&(hessian * &t));
    let finite = t.iter().all(|v| v.is_finite());
    // With positive curvature the solve gives `linear . t = -t^T W t < 0`; at a step too short
    // to matter (near convergence) the sign is roundoff, and Steihaug would find the same.
    let negligible = t.norm() <= 1e-9 * (1.0 + radius);
    let descent = linear.dot(&t) < 0.0 || negligible;
    (finite && descent && curvature > 0.0 && t.norm() <= radius).then_some(t)
}

/// Steihaug's projected CG for `min r0^T t + t^T W t / 2` on the null space within `radius`.
fn tangential_step(
    hessian: &DMatrix<f64>,
    linear: &DVector<f64>,
    null_space: &NullSpace,
    radius: f64,
) -> DVector<f64> {
    let n = linear.len();
    let mut t = DVector::zeros(n);
    if radius <= 0.0 {
        return t;
    }
    // The residual is kept projected (Gould, Hribar and Nocedal's residual update): its
    // range-space part is irrelevant to a null-space step and would otherwise swamp the
    // projected residual in roundoff.
    let mut r = null_space.project(linear);
    let mut rz = r.norm_squared();
    if rz == 0.0 {
        return t;
    }
    let tolerance = 1e-24 * rz;
    let mut p = -&r;
    let to_boundary = |t: &DVector<f64>, p: &DVector<f64>| {
        let (a, b, c) = (
            p.norm_squared(),
            2.0 * t.dot(p),
            t.norm_squared() - radius * radius,
        );
        if a == 0.0 {
            return 0.0;
        }
        (-b + (b * b - 4.0 * a * c).max(0.0).sqrt()) / (2.0 * a)
    };
    let curvature_floor = 1e-14 * hessian.amax().max(1e-300);
    for _ in 0..2 * n + 10 {
        let wp = hessian * &p;
        let curvature = p.dot(&wp);
        if curvature <= curvature_floor * p.norm_squared() {
            let s = to_boundary(&t, &p);
            return t + p * s;
        }
        let alpha = rz / curvature;
        let next = &t + &p * alpha;
        if next.norm() >= radius {
            let s = to_boundary(&t, &p);
            return t + p * s;
        }
        t = next;
        r.axpy(alpha, &wp, 1.0);
        r = null_space.project(&r);
        let rz_next = r.norm_squared();
        if rz_next <= tolerance {
            break;
        }
        p = -&r + p * (rz_next / rz);
        rz = rz_next;
    }
    t
}

/// Evaluates `f`, `grad f`, `c`, `J`, the gauge rows and the least-squares multipliers at
/// `ws.x`; returns `(f, |c|_inf, |grad f + J^T lambda + G^T mu|_inf)` and the null-space
/// factorization for the step.
fn evaluate<P: Problem>(problem: &P, ws: &mut SolverWorkspace) -> (f64, f64, f64, NullSpace) {
    let x = ws.x.as_slice();
    let f = problem.objective(x);
    problem.objective_gradient(x, ws.gradient.as_mut_slice());
    problem.constraints(x, ws.constraints.as_mut_slice());
    problem.constraint_jacobian(x, &mut ws.jacobian);
    problem.gauge_rows(x, &mut ws.gauge_rows);
    let null_space = NullSpace::new(&ws.jacobian, &ws.gauge_rows);
    let m = ws.multipliers.len();
    let mut stationarity = ws.gradient.clone();
    if let Some(y) = null_space.multipliers(&ws.gradient) {
        if y.iter().all(|v| v.is_finite()) {
            ws.multipliers.copy_from(&y.rows(0, m));
            stationarity += null_space.a.tr_mul(&y);
        }
    }
    (
        f,
        max_abs(&ws.constraints),
        max_abs(&stationarity),
        null_space,
    )
}

/// Levenberg-Marquardt on `|c(x)|^2 / 2` from `ws.x` (Gauss-Newton matrix `J^T J + G^T G`
/// with Nielsen's damping): the feasibility restoration of [`SolverOptions::restore_first`].
/// Returns the number of steps taken.
fn restore_feasibility<P: Problem>(
    problem: &P,
    ws: &mut SolverWorkspace,
    max_steps: usize,
    tolerance: f64,
) -> usize {
    let n = problem.num_variables();
    let mut damping = 1e-6;
    let mut growth = 2.0;
    problem.constraints(ws.x.as_slice(), ws.constraints.as_mut_slice());
    let mut violation_sq = ws.constraints.norm_squared();
    let mut steps = 0;
    while steps < max_steps && max_abs(&ws.constraints) > tolerance {
        steps += 1;
        problem.constraint_jacobian(ws.x.as_slice(), &mut ws.jacobian);
        problem.gauge_rows(ws.x.as_slice(), &mut ws.gauge_rows);
        let gradient = ws.jacobian.tr_mul(&ws.constraints);
        let mut normal = ws.jacobian.tr_mul(&ws.jacobian);
        normal.gemm_tr(1.0, &ws.gauge_rows, &ws.gauge_rows, 1.0);
        let scale = normal.diagonal().amax().max(1e-300);
        let mut accepted = false;
        for _ in 0..40 {
            let mut damped = normal.clone();
            for i in 0..n {
                damped[(i, i)] += damping * scale;
            }
            let Some(cholesky) = damped.cholesky() else {
                damping *= growth;
                growth *= 2.0;
                continue;
            };
            let step = -cholesky.solve(&gradient);
            let predicted = violation_sq - (&ws.constraints + &ws.jacobian * &step).norm_squared();
            ws.trial_x.copy_from(&ws.x);
            ws.trial_x += &step;
            problem.constraints(ws.trial_x.as_slice(), ws.trial_constraints.as_mut_slice());
            let trial_sq = ws.trial_constraints.norm_squared();
            let ratio = (violation_sq - trial_sq) / predicted;
            if trial_sq.is_finite() && predicted > 0.0 && ratio > 1e-4 {
                damping *= (1.0 - (2.0 * ratio - 1.0).powi(3)).max(1.0 / 3.0);
                growth = 2.0;
                std::mem::swap(&mut ws.x, &mut ws.trial_x);
                std::mem::swap(&mut ws.constraints, &mut ws.trial_constraints);
                violation_sq = trial_sq;
                accepted = true;
                break;
            }
            damping *= growth;
            growth *= 2.0;
        }
        if !accepted {
            break;
        }
    }
    steps
}

/// Minimizes `problem` from `x0`. The solution and multipliers stay in `workspace`.
///
/// Never panics on numerical trouble: the report's termination says what happened.
///
/// # Panics
/// If `workspace` was built for a problem of another shape or `x0` has the wrong length.
pub fn solve<P: Problem>(
    problem: &P,
    x0: &[f64],
    options: &SolverOptions,
    workspace: &mut SolverWorkspace,
) -> SolverReport {
    assert!(
        workspace.fits(problem),
        "solver workspace built for another problem shape"
    );
    assert_eq!(x0.len(), problem.num_variables(), "x0 has the wrong length");
    let m = problem.num_constraints();
    let ws = workspace;
    ws.x.as_mut_slice().copy_from_slice(x0);
    ws.history.clear();
    ws.multipliers.fill(0.0);
    let restoration_steps = if options.restore_first && m > 0 {
        restore_feasibility(
            problem,
            ws,
            options.max_iterations / 2,
            0.1 * options.constraint_tolerance,
        )
    } else {
        0
    };

    let mut radius = 1.0 + max_abs(&ws.x);
    let mut penalty = 1.0f64;
    let mut best_violation = f64::INFINITY;
    let mut best_violation_iteration = restoration_steps;
    let mut report = SolverReport {
        termination: Termination::IterationLimit,
        iterations: 0,
        objective: f64::NAN,
        max_constraint_violation: f64::NAN,
        worst_constraint: None,
        optimality_residual: f64::NAN,
    };

    let (mut f, mut violation, mut optimality, mut null_space) = evaluate(problem, ws);
    for iteration in restoration_steps..=options.max_iterations {
        report.iterations = iteration;
        report.objective = f;
        report.max_constraint_violation = violation;
        report.worst_constraint = (m > 0).then(|| ws.constraints.iamax());
        report.optimality_residual = optimality;
        if !(f.is_finite() && violation.is_finite() && optimality.is_finite()) {
            report.termination = Termination::NumericalFailure;
            return report;
        }
        if violation <= options.constraint_tolerance
            && optimality <= options.optimality_tolerance * max_abs(&ws.gradient).max(1.0)
        {
            report.termination = Termination::Converged;
            return report;
        }
        if violation < 0.999 * best_violation {
            best_violation = violation;
            best_violation_iteration = iteration;
        }
        let stationary_violation = {
            let jtc = ws.jacobian.tr_mul(&ws.constraints);
            jtc.norm() <= STATIONARY_VIOLATION * ws.jacobian.norm() * ws.constraints.norm()
        };
        let infeasible = violation > options.constraint_tolerance;
        if infeasible
            && stationary_violation
            && iteration - best_violation_iteration >= STALL_ITERATIONS
        {
            report.termination = Termination::Infeasible;
            return report;
        }
        if radius < MIN_RADIUS * (1.0 + max_abs(&ws.x)) {
            // No step improves the merit any more.
            report.termination = if !infeasible
                && optimality
                    <= FLOOR_FACTOR * options.optimality_tolerance * max_abs(&ws.gradient).max(1.0)
            {
                // Feasible and stationary to what floating point resolves here.
                Termination::Converged
            } else if infeasible && stationary_violation {
                Termination::Infeasible
            } else {
                Termination::Stalled
            };
            return report;
        }
        if iteration == options.max_iterations {
            break;
        }

        let x = ws.x.as_slice();
        problem.lagrangian_hessian(x, ws.multipliers.as_slice(), &mut ws.hessian);
        let v = normal_step(
            &ws.jacobian,
            &ws.constraints,
            &null_space,
            NORMAL_SHARE * radius,
        );
        let linear = &ws.gradient + &ws.hessian * &v;
        let t_radius = (radius * radius - v.norm_squared()).max(0.0).sqrt();
        let t = newton_tangential_step(&ws.hessian, &linear, &null_space, t_radius)
            .unwrap_or_else(|| tangential_step(&ws.hessian, &linear, &null_space, t_radius));
        let d = &v + &t;

        // Merit f + nu |c| and the predicted reduction of its model.
        let norm_c = ws.constraints.norm();
        let linearized = (&ws.constraints + &ws.jacobian * &d).norm();
        let quadratic = ws.gradient.dot(&d) + 0.5 * d.dot(&(&ws.hessian * &d));
        let feasibility_gain = norm_c - linearized;
        if feasibility_gain > 1e-14 * norm_c.max(1e-300) {
            penalty = penalty.max(1.1 * quadratic / (0.9 * feasibility_gain));
        }
        let predicted = -quadratic + penalty * feasibility_gain;
        let merit = f + penalty * norm_c;
        let merit_at = |x: &DVector<f64>, c: &mut DVector<f64>| {
            problem.constraints(x.as_slice(), c.as_mut_slice());
            problem.objective(x.as_slice()) + penalty * c.norm()
        };

        ws.trial_x.copy_from(&ws.x);
        ws.trial_x += &d;
        let mut trial_merit = merit_at(&ws.trial_x, &mut ws.trial_constraints);
        let roundoff = 1e-15 * merit.abs().max(1e-300) * 10.0;
        let ratio_of = |trial: f64| {
            if predicted <= roundoff {
                // Nothing left to gain in floating point: accept steps that do not hurt.
                if trial <= merit + roundoff {
                    1.0
                } else {
                    -1.0
                }
            } else {
                (merit - trial) / predicted
            }
        };
        let mut ratio = if trial_merit.is_finite() {
            ratio_of(trial_merit)
        } else {
            -1.0
        };
        let mut corrected = false;
        if ratio < ACCEPT_RATIO && m > 0 && trial_merit.is_finite() {
            // Second-order correction: back onto the constraints along the range of J^T.
            let correction = null_space.min_norm_correction(&ws.trial_constraints);
            let soc_x = &ws.trial_x + &correction;
            let mut soc_c = ws.trial_constraints.clone();
            let soc_merit = merit_at(&soc_x, &mut soc_c);
            if soc_merit.is_finite() && ratio_of(soc_merit) >= ACCEPT_RATIO {
                ws.trial_x.copy_from(&soc_x);
                ws.trial_constraints.copy_from(&soc_c);
                trial_merit = soc_merit;
                ratio = ratio_of(soc_merit);
                corrected = true;
            }
        }
        let accepted = ratio >= ACCEPT_RATIO;
        let step_norm = d.norm();
        if ratio > 0.75 && step_norm >= 0.8 * radius {
            radius *= 2.0;
        } else if ratio < 0.25 {
            radius = 0.25 * step_norm.min(radius);
        }
        if options.record_history {
            ws.history.push(IterationRecord {
                objective: f,
                violation,
                optimality,
                radius,
                penalty,
                step_norm,
                ratio,
                accepted,
                second_order_correction: corrected,
            });
        }
        if accepted {
            let _ = trial_merit;
            std::mem::swap(&mut ws.x, &mut ws.trial_x);
            (f, violation, optimality, null_space) = evaluate(problem, ws);
        }
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    /// min x0^2 + x1^2 s.t. x0^2 - x1 = 1 (quadratic objective and constraint) or an
    /// inconsistent pair of constraints.
    struct Toy {
        inconsistent: bool,
    }

    impl Problem for Toy {
        fn num_variables(&self) -> usize {
            2
        }
        fn num_constraints(&self) -> usize {
            if self.inconsistent {
                2
            } else {
                1
            }
        }
        fn objective(&self, x: &[f64]) -> f64 {
            x[0] * x[0] + x[1] * x[1]
        }
        fn objective_gradient(&self, x: &[f64], g: &mut [f64]) {
            g[0] = 2.0 * x[0];
            g[1] = 2.0 * x[1];
        }
        fn constraints(&self, x: &[f64], c: &mut [f64]) {
            if self.inconsistent {
                c[0] = x[0] * x[0] + x[1] * x[1] - 1.0;
                c[1] = x[0] * x[0] + x[1] * x[1] - 4.0;
            } else {
                c[0] = x[0] * x[0] - x[1] - 1.0;
            }
        }
        fn constraint_jacobian(&self, x: &[f64], j: &mut DMatrix<f64>) {
            if self.inconsistent {
                for r in 0..2 {
                    j[(r, 0)] = 2.0 * x[0];
                    j[(r, 1)] = 2.0 * x[1];
                }
            } else {
                j[(0, 0)] = 2.0 * x[0];
                j[(0, 1)] = -1.0;
            }
        }
        fn lagrangian_hessian(&self, _x: &[f64], l: &[f64], h: &mut DMatrix<f64>) {
            h.fill(0.0);
            if self.inconsistent {
                h[(0, 0)] = 2.0 + 2.0 * (l[0] + l[1]);
                h[(1, 1)] = 2.0 + 2.0 * (l[0] + l[1]);
            } else {
                h[(0, 0)] = 2.0 + 2.0 * l[0];
                h[(1, 1)] = 2.0;
            }
        }
    }

    #[test]
    fn solves_a_nonconvex_equality_problem_from_far_starts() {
        // Minimizers: x1 = -1/2, x0^2 = 1/2 (f = 3/4), lambda = -1 (grad f + lambda grad c = 0).
        let problem = Toy {
            inconsistent: false,
        };
        let mut ws = SolverWorkspace::new(&problem);
        for start in [[3.0, 4.0], [-5.0, 0.1], [0.01, -3.0], [1e-9, 0.0]] {
            let report = solve(&problem, &start, &SolverOptions::default(), &mut ws);
            assert_eq!(
                report.termination,
                Termination::Converged,
                "{start:?}: {report:?}"
            );
            let x = ws.solution();
            assert!(
                (x[1] + 0.5).abs() < 1e-9 && (x[0].abs() - 0.5f64.sqrt()).abs() < 1e-9,
                "{x:?}"
            );
            assert!(
                (ws.multipliers()[0] + 1.0).abs() < 1e-8,
                "{:?}",
                ws.multipliers()
            );
            assert!(report.iterations < 30, "{report:?}");
        }
    }

    #[test]
    fn reports_inconsistent_constraints_as_infeasible() {
        let problem = Toy { inconsistent: true };
        let mut ws = SolverWorkspace::new(&problem);
        let report = solve(&problem, &[1.0, 1.0], &SolverOptions::default(), &mut ws);
        assert_eq!(report.termination, Termination::Infeasible, "{report:?}");
        // The least-squares compromise |x|^2 = 2.5 leaves 1.5 on each constraint.
        assert!(
            (report.max_constraint_violation - 1.5).abs() < 1e-3,
            "{report:?}"
        );
    }
}
