//! Per-sensor residual tests of the noise-aware estimate: which sensor disagrees with the
//! others more than its noise allows.
//!
//! Linearized at the estimate, the whitened residuals of all sensors are `r = M e` with
//! `e ~ N(0, I)` the whitened noise, `K = J Sigma_x J^T` (the "hat" matrix of the whitened
//! sensor Jacobian `J` and the posterior covariance `Sigma_x`, [`crate::uncertainty`]) and
//! `M = I - K P`, `P` selecting the sensors the estimate uses. A sensor's block `r_s` thus has
//! the covariance `C_s = (M M^T)_ss`: less than `I` for a used sensor (the estimate follows
//! it: its redundancy `tr C_s / d_s` is the share of its noise its residual still shows),
//! more than `I` for a rejected one (its prediction carries the estimate's uncertainty).
//! Its statistic `T_s = r_s^T C_s^+ r_s` is chi-square with `rank C_s` degrees of freedom
//! when the sensor is as good as its sigma says (Baarda's data snooping, per sensor block);
//! a p-value below the significance flags it.
//!
//! The bias of the prior (the bending energy pulls the shape) is not modelled: with the
//! default weight it is far below the noise of real sensors.

use crate::problem::{ReconstructionProblem, Sensor};
use nalgebra::{DMatrix, SymmetricEigen};

/// Eigenvalues of `C_s` below this (whitened units) carry no test: the estimate follows the
/// sensor entirely along them.
const TESTABLE_VARIANCE: f64 = 1e-3;

/// The test of one sensor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorCheck {
    /// The sensor.
    pub sensor: Sensor,
    /// Components of its residual that are tested (the rank of its residual covariance;
    /// 0 when the other sensors cannot check it, as with IMUs alone).
    pub dof: usize,
    /// `T = r^T C^+ r`, chi-square with `dof` degrees of freedom for a sound sensor.
    pub statistic: f64,
    /// Probability of a statistic at least this large from a sound sensor.
    pub p_value: f64,
    /// Length of the whitened residual, `|r|` (in sigmas).
    pub normalized_residual: f64,
    /// `tr C / d`: the share of the sensor's noise visible in its residual (0: the estimate
    /// follows it entirely, 1: the others determine it); above 1 for a rejected sensor.
    pub redundancy: f64,
    /// `p_value` below the significance: the sensor disagrees with the rest.
    pub outlier: bool,
    /// Taken out of the estimate.
    pub rejected: bool,
}

/// What to do about sensors that disagree with the rest.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum OutlierPolicy {
    /// No test.
    Ignore,
    /// Test every sensor at this significance (per sensor) and report; keep them all.
    Flag {
        /// Per-sensor false-alarm probability, e.g. `1e-3`.
        significance: f64,
    },
    /// Test, then take the worst outlier out and solve again, while one is left (at most a
    /// third of the sensors); report every test.
    Reject {
        /// Per-sensor false-alarm probability, e.g. `1e-3`.
        significance: f64,
    },
}

impl Default for OutlierPolicy {
    /// Flag at significance 1e-3: reports faulty sensors and never changes the estimate,
    /// since the test is only as right as the sigmas (rejection is opt-in).
    fn default() -> Self {
        OutlierPolicy::Flag {
            significance: DEFAULT_SIGNIFICANCE,
        }
    }
}

/// Default per-sensor significance of the outlier test.
pub const DEFAULT_SIGNIFICANCE: f64 = 1e-3;

impl OutlierPolicy {
    /// The significance, when sensors are tested.
    pub fn significance(&self) -> Option<f64> {
        match *self {
            OutlierPolicy::Ignore => None,
            OutlierPolicy::Flag { significance } | OutlierPolicy::Reject { significance } => {
                Some(significance)
            }
        }
    }
}

/// Tests every sensor of `problem` at the estimate `x`, whose posterior covariance (scaled
/// units) is `covariance`; `rejected` lists sensors taken out of the estimate.
pub(crate) fn check_sensors(
    problem: &ReconstructionProblem,
    x: &[f64],
    covariance: &DMatrix<f64>,
    rejected: &[Sensor],
    significance: f64,
) -> Vec<SensorCheck> {
    let mut jacobian = DMatrix::zeros(0, 0);
    let rows = problem.whitened_sensor_residuals(x, &mut jacobian);
    let r = rows.len();
    if r == 0 {
        return Vec::new();
    }
    let m = residual_map(&jacobian, covariance, |j| !rejected.contains(&rows[j].0));
    let mut checks = Vec::new();
    let mut start = 0;
    while start < r {
        let sensor = rows[start].0;
        let end = start
            + rows[start..]
                .iter()
                .take_while(|(s, _)| *s == sensor)
                .count();
        let d = end - start;
        // `C_s = (M M^T)_ss`, the block alone.
        let rows_s = m.rows(start, d);
        let block = rows_s * rows_s.transpose();
        let values: Vec<f64> = rows[start..end].iter().map(|(_, v)| *v).collect();
        let eigen = SymmetricEigen::new((&block + block.transpose()) * 0.5);
        let mut statistic = 0.0;
        let mut dof = 0;
        for (k, &lambda) in eigen.eigenvalues.iter().enumerate() {
            if lambda > TESTABLE_VARIANCE {
                let projection: f64 = (0..d).map(|i| eigen.eigenvectors[(i, k)] * values[i]).sum();
                statistic += projection * projection / lambda;
                dof += 1;
            }
        }
        let p_value = chi_square_survival(statistic, dof);
        checks.push(SensorCheck {
            sensor,
            dof,
            statistic,
            p_value,
            normalized_residual: values.iter().map(|v| v * v).sum::<f64>().sqrt(),
            redundancy: block.trace() / d as f64,
            outlier: dof > 0 && p_value < significance,
            rejected: rejected.contains(&sensor),
        });
        start = end;
    }
    checks
}

/// `M = I - K P` with `K = J Sigma J^T` ([module docs](self)), `P` keeping the columns of
/// the sensor rows `used` says.
fn residual_map(
    jacobian: &DMatrix<f64>,
    covariance: &DMatrix<f64>,
    used: impl Fn(usize) -> bool,
) -> DMatrix<f64> {
    let hat = jacobian * covariance * jacobian.transpose();
    let r = hat.nrows();
    let mut m = DMatrix::identity(r, r);
    for j in (0..r).filter(|&j| used(j)) {
        m.column_mut(j).axpy(-1.0, &hat.column(j), 1.0);
    }
    m
}

/// `P(X >= t)` for `X` chi-square with `dof` degrees of freedom (1 for `dof = 0`), from
/// the closed forms of the regularized upper incomplete gamma function `Q(dof / 2, t / 2)`:
/// `e^-x sum_{k < dof/2} x^k / k!` for even `dof`, and
/// `erfc(sqrt x) + e^-x sum_{k=1}^{(dof-1)/2} x^{k-1/2} / Gamma(k + 1/2)` for odd `dof`.
pub fn chi_square_survival(t: f64, dof: usize) -> f64 {
    if dof == 0 || t <= 0.0 {
        return 1.0;
    }
    let x = 0.5 * t;
    let value = if dof % 2 == 0 {
        let mut term = 1.0;
        let mut sum = 0.0;
        for k in 0..dof / 2 {
            if k > 0 {
                term *= x / k as f64;
            }
            sum += term;
        }
        sum * (-x).exp()
    } else {
        let mut term = 2.0 * (x / std::f64::consts::PI).sqrt();
        let mut sum = 0.0;
        for k in 1..=(dof - 1) / 2 {
            if k > 1 {
                term *= x / (k as f64 - 0.5);
            }
            sum += term;
        }
        erfc(x.sqrt()) + sum * (-x).exp()
    };
    value.clamp(0.0, 1.0)
}

/// The complementary error function, to about 1e-7 relative (Numerical Recipes' Chebyshev
/// fit of `erfc`).
pub fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let value = t * poly.exp();
    if x >= 0.0 {
        value
    } else {
        2.0 - value
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quadrature::GaussLegendre;

    #[test]
    fn chi_square_tails_match_quadrature_of_the_density() {
        // Density of chi-square(d): t^{d/2-1} e^{-t/2} / (2^{d/2} Gamma(d/2)).
        let gamma_half = |d: usize| -> f64 {
            // Gamma(d / 2) for d = 1..6.
            [
                std::f64::consts::PI.sqrt(),
                1.0,
                0.5 * std::f64::consts::PI.sqrt(),
                1.0,
                0.75 * std::f64::consts::PI.sqrt(),
                2.0,
            ][d - 1]
        };
        let rule = GaussLegendre::new(40);
        for d in 1..=6 {
            for t in [0.5, 2.0, 7.8, 16.3] {
                // P(X >= t) = 1 - P(X < t); integrate on [t, t + 80] in pieces (u^2 substitution
                // removes the d = 1 singularity, not reached for t > 0 anyway).
                let density = |u: f64| {
                    u.powf(0.5 * d as f64 - 1.0) * (-0.5 * u).exp()
                        / (2f64.powf(0.5 * d as f64) * gamma_half(d))
                };
                let tail: f64 = (0..40)
                    .map(|i| rule.integrate(t + 2.0 * i as f64, t + 2.0 * (i + 1) as f64, density))
                    .sum();
                let closed = chi_square_survival(t, d);
                assert!(
                    (closed - tail).abs() < 1e-6 * tail.max(1e-3),
                    "d={d} t={t}: {closed} vs {tail}"
                );
            }
        }
        assert_eq!(chi_square_survival(3.0, 0), 1.0);
    }

    #[test]
    fn erfc_matches_known_values() {
        for (x, value) in [
            (0.0, 1.0),
            (0.5, 0.479_500_122),
            (1.0, 0.157_299_207),
            (2.5, 4.069_520_174e-4),
            (-1.0, 1.842_700_793),
        ] {
            assert!(
                (erfc(x) - value).abs() < 2e-7 * value,
                "erfc({x}) = {}",
                erfc(x)
            );
        }
    }
}
