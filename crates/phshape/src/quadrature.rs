//! Gauss-Legendre quadrature: the independent check of every closed form in the crate, and
//! the integrator of curve energies that have no closed form.

use nalgebra::Vector3;

/// An `n`-point Gauss-Legendre rule on `[-1, 1]`, exact for polynomials of degree `2n - 1`.
#[derive(Clone, Debug)]
pub struct GaussLegendre {
    nodes: Vec<f64>,
    weights: Vec<f64>,
}

impl GaussLegendre {
    /// The `n`-point rule, nodes found by Newton's method on the Legendre polynomial.
    ///
    /// # Panics
    /// If `n == 0`.
    pub fn new(n: usize) -> Self {
        assert!(n > 0, "a quadrature rule needs at least one node");
        let mut nodes = vec![0.0; n];
        let mut weights = vec![0.0; n];
        for i in 0..n {
            let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut derivative = 1.0;
            for _ in 0..100 {
                // Legendre recurrence for P_n(x) and P_{n-1}(x).
                let (mut p0, mut p1) = (1.0, x);
                for k in 2..=n {
                    let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                    p0 = p1;
                    p1 = p2;
                }
                let (pn, pn1) = if n == 1 { (x, 1.0) } else { (p1, p0) };
                derivative = n as f64 * (x * pn - pn1) / (x * x - 1.0);
                let step = pn / derivative;
                x -= step;
                if step.abs() < 1e-16 {
                    break;
                }
            }
            nodes[i] = x;
            weights[i] = 2.0 / ((1.0 - x * x) * derivative * derivative);
        }
        Self { nodes, weights }
    }

    /// The nodes and weights mapped to `[a, b]`.
    pub fn nodes_and_weights(&self, a: f64, b: f64) -> impl Iterator<Item = (f64, f64)> + '_ {
        let (mid, half) = (0.5 * (a + b), 0.5 * (b - a));
        self.nodes
            .iter()
            .zip(&self.weights)
            .map(move |(x, w)| (mid + half * x, w * half))
    }

    /// `integral_a^b f`.
    pub fn integrate(&self, a: f64, b: f64, f: impl Fn(f64) -> f64) -> f64 {
        let (mid, half) = (0.5 * (a + b), 0.5 * (b - a));
        self.nodes
            .iter()
            .zip(&self.weights)
            .map(|(x, w)| w * f(mid + half * x))
            .sum::<f64>()
            * half
    }

    /// `integral_a^b f` for a vector-valued `f`.
    pub fn integrate_vector(
        &self,
        a: f64,
        b: f64,
        f: impl Fn(f64) -> Vector3<f64>,
    ) -> Vector3<f64> {
        let (mid, half) = (0.5 * (a + b), 0.5 * (b - a));
        self.nodes
            .iter()
            .zip(&self.weights)
            .map(|(x, w)| f(mid + half * x) * *w)
            .sum::<Vector3<f64>>()
            * half
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_for_polynomials_up_to_degree_2n_minus_1() {
        for n in 1..12 {
            let rule = GaussLegendre::new(n);
            for degree in 0..2 * n {
                let integral = rule.integrate(0.0, 2.0, |x| x.powi(degree as i32));
                let exact = 2f64.powi(degree as i32 + 1) / (degree as f64 + 1.0);
                assert!(
                    (integral - exact).abs() < 1e-13 * exact,
                    "n={n} degree={degree}"
                );
            }
        }
    }
}
