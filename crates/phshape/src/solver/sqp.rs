//! The Newton/SQP loop: regularized KKT step, l1-merit line search, second-order correction.

use super::kkt::KktSystem;
use super::{Problem, SolverOptions, SolverReport, Termination};
use nalgebra::{DMatrix, DVector};

/// Smallest curvature accepted along the tangential part of a step, relative to `|u|^2`.
const CURVATURE_THRESHOLD: f64 = 1e-8;
/// First Hessian shift tried when the curvature test fails.
const FIRST_HESSIAN_SHIFT: f64 = 1e-8;
/// Largest Hessian shift before the solve gives up.
const MAX_HESSIAN_SHIFT: f64 = 1e20;
/// Constraint-block shift used when the Jacobian is rank deficient.
const CONSTRAINT_SHIFT: f64 = 1e-10;
/// Armijo sufficient-decrease constant.
const ARMIJO: f64 = 1e-4;
/// Iterations without a 0.1 % drop of the violation before an infeasibility verdict.
const STALL_ITERATIONS: usize = 10;
/// Relative size of `J^T c` under which the violation is stationary.
const INFEASIBLE_STATIONARITY: f64 = 1e-4;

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
    rhs: DVector<f64>,
    kkt: KktSystem,
    last_hessian_shift: f64,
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
            rhs: DVector::zeros(n + m + g),
            kkt: KktSystem::new(n, m, g),
            last_hessian_shift: 0.0,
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
}

fn l1(v: &DVector<f64>) -> f64 {
    v.iter().map(|c| c.abs()).sum()
}

/// Whether `x` is (numerically) a stationary point of `|c|^2 / 2`: `J^T c` small against
/// `|J| |c|`.
fn violation_is_stationary(jacobian: &DMatrix<f64>, constraints: &DVector<f64>) -> bool {
    let gradient = jacobian.tr_mul(constraints);
    gradient.norm() <= INFEASIBLE_STATIONARITY * jacobian.norm() * constraints.norm()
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
    let (n, m) = (problem.num_variables(), problem.num_constraints());
    let ws = workspace;
    ws.x.as_mut_slice().copy_from_slice(x0);
    ws.multipliers.fill(0.0);
    let mut penalty = 0.0f64;
    let mut best_violation = f64::INFINITY;
    let mut best_violation_iteration = 0;

    let mut report = SolverReport {
        termination: Termination::IterationLimit,
        iterations: 0,
        objective: f64::NAN,
        max_constraint_violation: f64::NAN,
        worst_constraint: None,
        optimality_residual: f64::NAN,
    };

    for iteration in 0..=options.max_iterations {
        // Evaluate at the current iterate.
        let objective = problem.objective(ws.x.as_slice());
        problem.objective_gradient(ws.x.as_slice(), ws.gradient.as_mut_slice());
        problem.constraints(ws.x.as_slice(), ws.constraints.as_mut_slice());
        problem.constraint_jacobian(ws.x.as_slice(), &mut ws.jacobian);
        let violation = if m > 0 { ws.constraints.amax() } else { 0.0 };
        let optimality = (&ws.gradient + ws.jacobian.tr_mul(&ws.multipliers)).amax();
        report.iterations = iteration;
        report.objective = objective;
        report.max_constraint_violation = violation;
        report.worst_constraint = (m > 0).then(|| ws.constraints.iamax());
        report.optimality_residual = optimality;

        if !(objective.is_finite() && violation.is_finite() && optimality.is_finite()) {
            report.termination = Termination::NumericalFailure;
            return report;
        }
        if violation <= options.constraint_tolerance
            && optimality <= options.optimality_tolerance * ws.gradient.amax().max(1.0)
        {
            report.termination = Termination::Converged;
            return report;
        }
        if violation < 0.999 * best_violation {
            best_violation = violation;
            best_violation_iteration = iteration;
        } else if iteration - best_violation_iteration >= STALL_ITERATIONS
            && violation > options.constraint_tolerance
        {
            // No progress on the violation for a while: a (local) minimizer of the
            // violation that is not feasible.
            report.termination = Termination::Infeasible;
            return report;
        }
        if iteration == options.max_iterations {
            break;
        }

        problem.lagrangian_hessian(ws.x.as_slice(), ws.multipliers.as_slice(), &mut ws.hessian);
        problem.gauge_rows(ws.x.as_slice(), &mut ws.gauge_rows);

        // Newton step with inertia-free regularization.
        ws.rhs.fill(0.0);
        ws.rhs.rows_mut(0, n).copy_from(&(-&ws.gradient));
        ws.rhs.rows_mut(n, m).copy_from(&(-&ws.constraints));
        let mut hessian_shift = 0.0;
        let mut constraint_shift = 0.0;
        let step = loop {
            let factored = ws.kkt.assemble_and_factor(
                &ws.hessian,
                &ws.jacobian,
                &ws.gauge_rows,
                hessian_shift,
                constraint_shift,
            );
            let solution = if factored {
                ws.kkt.solve(&ws.rhs)
            } else {
                None
            };
            let acceptable = match &solution {
                None => {
                    if constraint_shift == 0.0 {
                        constraint_shift = CONSTRAINT_SHIFT;
                        continue;
                    }
                    false
                }
                Some(_) => {
                    // Curvature of the tangential step u: solve with rhs (-grad f, 0, 0).
                    let mut tangential_rhs = DVector::zeros(ws.rhs.len());
                    tangential_rhs.rows_mut(0, n).copy_from(&(-&ws.gradient));
                    match ws.kkt.solve(&tangential_rhs) {
                        None => false,
                        Some(t) => {
                            let u = t.rows(0, n);
                            let curvature =
                                u.dot(&(&ws.hessian * u)) + hessian_shift * u.norm_squared();
                            let tiny = u.amax() <= 1e-14 * (1.0 + ws.x.amax());
                            tiny || curvature >= CURVATURE_THRESHOLD * u.norm_squared()
                        }
                    }
                }
            };
            if acceptable {
                break solution.expect("checked above");
            }
            hessian_shift = if hessian_shift == 0.0 {
                if ws.last_hessian_shift == 0.0 {
                    FIRST_HESSIAN_SHIFT
                } else {
                    (ws.last_hessian_shift / 3.0).max(FIRST_HESSIAN_SHIFT)
                }
            } else {
                hessian_shift * 8.0
            };
            if hessian_shift > MAX_HESSIAN_SHIFT {
                report.termination = Termination::NumericalFailure;
                return report;
            }
        };
        ws.last_hessian_shift = hessian_shift;
        let direction = step.rows(0, n).into_owned();
        let new_multipliers = step.rows(n, m).into_owned();

        // l1 merit function and its directional derivative.
        let multiplier_max = if m > 0 { new_multipliers.amax() } else { 0.0 };
        penalty = penalty.max(1.2 * multiplier_max + 1e-6);
        let violation_l1 = l1(&ws.constraints);
        let merit = objective + penalty * violation_l1;
        let slope = ws.gradient.dot(&direction) - penalty * violation_l1;
        let roundoff = 1e-14 * (1.0 + merit.abs());

        let merit_at = |x: &DVector<f64>, c: &mut DVector<f64>| {
            problem.constraints(x.as_slice(), c.as_mut_slice());
            problem.objective(x.as_slice()) + penalty * l1(c)
        };

        let mut step_length = 1.0;
        let accepted = loop {
            ws.trial_x.copy_from(&ws.x);
            ws.trial_x.axpy(step_length, &direction, 1.0);
            let trial_merit = merit_at(&ws.trial_x, &mut ws.trial_constraints);
            if trial_merit.is_finite()
                && trial_merit <= merit + ARMIJO * step_length * slope.min(0.0) + roundoff
            {
                break true;
            }
            if step_length == 1.0 && m > 0 {
                // Second-order correction: pull the full step back onto the constraints.
                let mut soc_rhs = DVector::zeros(ws.rhs.len());
                soc_rhs.rows_mut(n, m).copy_from(&(-&ws.trial_constraints));
                if let Some(correction) = ws.kkt.solve(&soc_rhs) {
                    let corrected = &ws.trial_x + correction.rows(0, n);
                    let corrected_merit = merit_at(&corrected, &mut ws.trial_constraints);
                    if corrected_merit.is_finite()
                        && corrected_merit <= merit + ARMIJO * slope.min(0.0) + roundoff
                    {
                        ws.trial_x.copy_from(&corrected);
                        break true;
                    }
                }
            }
            step_length *= 0.5;
            if step_length < 1e-12 {
                break false;
            }
        };
        if !accepted {
            report.termination = if violation > options.constraint_tolerance
                && violation_is_stationary(&ws.jacobian, &ws.constraints)
            {
                Termination::Infeasible
            } else {
                Termination::LineSearchFailed
            };
            return report;
        }
        std::mem::swap(&mut ws.x, &mut ws.trial_x);
        ws.multipliers.copy_from(&new_multipliers);
    }

    report.termination = if report.max_constraint_violation > options.constraint_tolerance
        && violation_is_stationary(&ws.jacobian, &ws.constraints)
    {
        Termination::Infeasible
    } else {
        Termination::IterationLimit
    };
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
            c[0] = x[0] * x[0] + x[1] * x[1] - 1.0;
            if self.inconsistent {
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
    fn solves_a_nonconvex_equality_problem_from_a_far_start() {
        // Minimizers: x1 = -1/2, x0^2 = 1/2 (f = 3/4).
        let problem = Toy {
            inconsistent: false,
        };
        let mut ws = SolverWorkspace::new(&problem);
        for start in [[3.0, 4.0], [-5.0, 0.1], [0.01, -3.0]] {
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
        }
    }

    #[test]
    fn reports_inconsistent_constraints_as_infeasible() {
        let problem = Toy { inconsistent: true };
        let mut ws = SolverWorkspace::new(&problem);
        let report = solve(&problem, &[1.0, 1.0], &SolverOptions::default(), &mut ws);
        assert_eq!(report.termination, Termination::Infeasible, "{report:?}");
        assert!(report.max_constraint_violation > 1.0);
    }
}
