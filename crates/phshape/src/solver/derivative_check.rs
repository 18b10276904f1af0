//! A finite-difference check of a [`Problem`]'s analytic derivatives, shipped with the solver
//! so that every problem implementation can be tested the same way.

use super::Problem;
use nalgebra::DVector;

/// Largest relative disagreement between analytic derivatives and central differences.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DerivativeCheck {
    /// `grad f` against differences of `f`.
    pub gradient_error: f64,
    /// The constraint Jacobian against differences of `c`.
    pub jacobian_error: f64,
    /// The Lagrangian Hessian against differences of `grad f + J^T lambda`.
    pub hessian_error: f64,
}

impl DerivativeCheck {
    /// The largest of the three errors.
    pub fn max_error(&self) -> f64 {
        self.gradient_error
            .max(self.jacobian_error)
            .max(self.hessian_error)
    }
}

fn relative(a: f64, b: f64, scale: f64) -> f64 {
    (a - b).abs() / (a.abs().max(b.abs()).max(scale))
}

/// Compares the derivatives of `problem` at `x` (with multipliers `lambda`) with central
/// differences of step `h`. Errors are relative, with values below `scale` compared in
/// absolute terms.
///
/// # Panics
/// If `x` or `lambda` have the wrong lengths.
pub fn check_derivatives<P: Problem>(
    problem: &P,
    x: &[f64],
    lambda: &[f64],
    h: f64,
    scale: f64,
) -> DerivativeCheck {
    let (n, m) = (problem.num_variables(), problem.num_constraints());
    assert_eq!(x.len(), n, "x has the wrong length");
    assert_eq!(lambda.len(), m, "lambda has the wrong length");
    let mut gradient = vec![0.0; n];
    problem.objective_gradient(x, &mut gradient);
    let mut windows = problem.jacobian_pattern();
    problem.constraint_jacobian(x, &mut windows);
    let jacobian = windows.to_dense();
    let mut structured = problem.hessian_pattern();
    problem.lagrangian_hessian(x, lambda, &mut structured);
    let hessian = structured.to_dense();
    let lambda = DVector::from_column_slice(lambda);
    let lagrangian_gradient = |x: &[f64]| {
        let mut g = vec![0.0; n];
        problem.objective_gradient(x, &mut g);
        let mut j = problem.jacobian_pattern();
        problem.constraint_jacobian(x, &mut j);
        DVector::from_vec(g) + j.to_dense().tr_mul(&lambda)
    };
    let mut check = DerivativeCheck {
        gradient_error: 0.0,
        jacobian_error: 0.0,
        hessian_error: 0.0,
    };
    let (mut plus, mut minus) = (x.to_vec(), x.to_vec());
    let (mut c_plus, mut c_minus) = (vec![0.0; m], vec![0.0; m]);
    for i in 0..n {
        plus[i] = x[i] + h;
        minus[i] = x[i] - h;
        let df = (problem.objective(&plus) - problem.objective(&minus)) / (2.0 * h);
        check.gradient_error = check.gradient_error.max(relative(df, gradient[i], scale));
        problem.constraints(&plus, &mut c_plus);
        problem.constraints(&minus, &mut c_minus);
        for r in 0..m {
            let dc = (c_plus[r] - c_minus[r]) / (2.0 * h);
            check.jacobian_error = check
                .jacobian_error
                .max(relative(dc, jacobian[(r, i)], scale));
        }
        let dg = (lagrangian_gradient(&plus) - lagrangian_gradient(&minus)) / (2.0 * h);
        for r in 0..n {
            check.hessian_error = check
                .hessian_error
                .max(relative(dg[r], hessian[(r, i)], scale));
        }
        plus[i] = x[i];
        minus[i] = x[i];
    }
    check
}
