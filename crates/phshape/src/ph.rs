//! One quintic Pythagorean-hodograph segment in Hopf form.
//!
//! The segment is given by two complex quadratics in Bernstein form on `t in [0, 1]`,
//!
//! ```text
//! alpha(t) = alpha_0 (1-t)^2 + alpha_1 2(1-t)t + alpha_2 t^2     (beta likewise),
//! r'(t)    = h(alpha(t), beta(t))                                 (the Hopf map),
//! sigma(t) = |r'(t)| = |alpha(t)|^2 + |beta(t)|^2                 (parametric speed).
//! ```
//!
//! The hodograph and the speed are quartics whose Bernstein coefficients are products of the
//! quadratic control values; integrating them gives the quintic's control points and the
//! arc length as a quintic polynomial in `t`, both exactly (no quadrature anywhere).

use crate::hopf::hopf_map;
use nalgebra::{Complex, Vector3};

/// Bernstein coefficients of the product of two quadratics given by their Bernstein
/// coefficients: a quartic.
fn product_coefficients<T>(u: [T; 3], v: [T; 3]) -> [T; 5]
where
    T: Copy
        + std::ops::Mul<Output = T>
        + std::ops::Add<Output = T>
        + std::ops::Mul<f64, Output = T>,
{
    [
        u[0] * v[0],
        (u[0] * v[1] + u[1] * v[0]) * 0.5,
        (u[0] * v[2] + u[1] * v[1] * 4.0 + u[2] * v[0]) * (1.0 / 6.0),
        (u[1] * v[2] + u[2] * v[1]) * 0.5,
        u[2] * v[2],
    ]
}

/// De Casteljau evaluation of a Bernstein polynomial with `K` coefficients at `t`.
pub(crate) fn de_casteljau<T, const K: usize>(coefficients: &[T; K], t: f64) -> T
where
    T: Copy + std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>,
{
    let mut work = *coefficients;
    for level in 1..K {
        for j in 0..K - level {
            work[j] = work[j] * (1.0 - t) + work[j + 1] * t;
        }
    }
    work[0]
}

/// A quintic PH segment: its Hopf control values and the exact polynomial data derived
/// from them.
#[derive(Clone, Debug, PartialEq)]
pub struct PhQuintic {
    alpha: [Complex<f64>; 3],
    beta: [Complex<f64>; 3],
    /// Bernstein coefficients of the hodograph `r'(t)` (quartic).
    hodograph: [Vector3<f64>; 5],
    /// Bernstein control points of `r(t)` (quintic).
    control_points: [Vector3<f64>; 6],
    /// Bernstein coefficients of the speed `sigma(t)` (quartic).
    speed: [f64; 5],
    /// Bernstein coefficients of the arc length `s(t) = integral_0^t sigma` (quintic).
    arc_length: [f64; 6],
}

impl PhQuintic {
    /// The segment with Hopf control values `alpha`, `beta` starting at `start`.
    pub fn new(alpha: [Complex<f64>; 3], beta: [Complex<f64>; 3], start: Vector3<f64>) -> Self {
        let conj = |z: [Complex<f64>; 3]| z.map(|c| c.conj());
        let aa = product_coefficients(alpha, conj(alpha));
        let bb = product_coefficients(beta, conj(beta));
        let ab = product_coefficients(alpha, conj(beta));
        let mut hodograph = [Vector3::zeros(); 5];
        let mut speed = [0.0; 5];
        for k in 0..5 {
            hodograph[k] = Vector3::new(aa[k].re - bb[k].re, 2.0 * ab[k].re, 2.0 * ab[k].im);
            speed[k] = aa[k].re + bb[k].re;
        }
        let mut control_points = [start; 6];
        let mut arc_length = [0.0; 6];
        for k in 0..5 {
            control_points[k + 1] = control_points[k] + hodograph[k] / 5.0;
            arc_length[k + 1] = arc_length[k] + speed[k] / 5.0;
        }
        Self {
            alpha,
            beta,
            hodograph,
            control_points,
            speed,
            arc_length,
        }
    }

    /// The same segment moved by `offset`.
    pub fn translated(&self, offset: Vector3<f64>) -> Self {
        Self {
            control_points: self.control_points.map(|p| p + offset),
            ..*self
        }
    }

    /// The Hopf control values `(alpha_0, alpha_1, alpha_2)`.
    pub fn alpha(&self) -> [Complex<f64>; 3] {
        self.alpha
    }

    /// The Hopf control values `(beta_0, beta_1, beta_2)`.
    pub fn beta(&self) -> [Complex<f64>; 3] {
        self.beta
    }

    /// The six Bernstein control points of the quintic `r(t)`.
    pub fn control_points(&self) -> &[Vector3<f64>; 6] {
        &self.control_points
    }

    /// Start point `r(0)`.
    pub fn start(&self) -> Vector3<f64> {
        self.control_points[0]
    }

    /// End point `r(1)`.
    pub fn end(&self) -> Vector3<f64> {
        self.control_points[5]
    }

    /// Exact arc length `integral_0^1 sigma(t) dt` (the PH closed form).
    pub fn length(&self) -> f64 {
        self.arc_length[5]
    }

    /// Position `r(t)`.
    pub fn position(&self, t: f64) -> Vector3<f64> {
        de_casteljau(&self.control_points, t)
    }

    /// Hodograph `r'(t) = h(alpha(t), beta(t))`.
    pub fn hodograph(&self, t: f64) -> Vector3<f64> {
        hopf_map(de_casteljau(&self.alpha, t), de_casteljau(&self.beta, t))
    }

    /// Second derivative `r''(t)`.
    pub fn second_derivative(&self, t: f64) -> Vector3<f64> {
        let mut diff = [Vector3::zeros(); 4];
        for (k, d) in diff.iter_mut().enumerate() {
            *d = (self.hodograph[k + 1] - self.hodograph[k]) * 4.0;
        }
        de_casteljau(&diff, t)
    }

    /// Parametric speed `sigma(t) = |r'(t)|`.
    pub fn speed(&self, t: f64) -> f64 {
        de_casteljau(&self.speed, t)
    }

    /// Arc length from the start of the segment to parameter `t`: a quintic in `t`.
    pub fn arc_length_at(&self, t: f64) -> f64 {
        de_casteljau(&self.arc_length, t)
    }

    /// Unit tangent at `t`. Where the speed vanishes (a cusp, never on a solution with
    /// positive segment lengths in practice) the limit from the hodograph's next
    /// non-vanishing derivative is not attempted and the chord direction of the control
    /// polygon is returned instead.
    pub fn unit_tangent(&self, t: f64) -> Vector3<f64> {
        let d = self.hodograph(t);
        let n = d.norm();
        if n > 0.0 {
            d / n
        } else {
            let chord = self.end() - self.start();
            chord.try_normalize(0.0).unwrap_or_else(Vector3::x)
        }
    }

    /// Curvature `kappa(t) = |r' x r''| / |r'|^3` (1/mm). Zero where the speed vanishes.
    pub fn curvature(&self, t: f64) -> f64 {
        let d1 = self.hodograph(t);
        let speed = d1.norm();
        if speed == 0.0 {
            return 0.0;
        }
        d1.cross(&self.second_derivative(t)).norm() / speed.powi(3)
    }

    /// The parameter `t` at which the arc length from the segment start equals `s`
    /// (clamped to `[0, length]`), to within `1e-14` of the segment length.
    ///
    /// The arc length is a non-decreasing quintic; Newton's method safeguarded by
    /// bisection inverts it.
    pub fn parameter_at_arc_length(&self, s: f64) -> f64 {
        let total = self.length();
        if s <= 0.0 || total <= 0.0 {
            return 0.0;
        }
        if s >= total {
            return 1.0;
        }
        let tolerance = 1e-14 * total;
        let (mut lo, mut hi) = (0.0, 1.0);
        let mut t = s / total;
        for _ in 0..100 {
            let residual = self.arc_length_at(t) - s;
            if residual.abs() <= tolerance {
                break;
            }
            if residual > 0.0 {
                hi = t;
            } else {
                lo = t;
            }
            let slope = self.speed(t);
            let newton = t - residual / slope;
            t = if slope > 0.0 && newton > lo && newton < hi {
                newton
            } else {
                0.5 * (lo + hi)
            };
            if hi - lo <= f64::EPSILON {
                break;
            }
        }
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quadrature::GaussLegendre;
    use rand::{Rng, SeedableRng};

    fn random_segment(rng: &mut impl Rng) -> PhQuintic {
        let mut c = || Complex::new(rng.gen_range(-2.0..2.0), rng.gen_range(-2.0..2.0));
        PhQuintic::new(
            [c(), c(), c()],
            [c(), c(), c()],
            Vector3::new(1.0, -2.0, 3.0),
        )
    }

    #[test]
    fn position_is_the_integral_of_the_hodograph() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let rule = GaussLegendre::new(8);
        for _ in 0..200 {
            let seg = random_segment(&mut rng);
            for &t in &[0.25, 0.5, 1.0] {
                let integral = rule.integrate_vector(0.0, t, |u| seg.hodograph(u));
                let exact = seg.position(t) - seg.start();
                assert!((integral - exact).norm() <= 1e-13 * (1.0 + exact.norm()));
            }
            let length = rule.integrate(0.0, 1.0, |u| seg.hodograph(u).norm());
            assert!((length - seg.length()).abs() <= 1e-13 * seg.length());
        }
    }

    #[test]
    fn speed_is_the_norm_of_the_hodograph() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(2);
        for _ in 0..100 {
            let seg = random_segment(&mut rng);
            let t = rng.gen_range(0.0..1.0);
            assert!((seg.speed(t) - seg.hodograph(t).norm()).abs() < 1e-12);
        }
    }

    #[test]
    fn second_derivative_matches_finite_differences() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let seg = random_segment(&mut rng);
        let h = 1e-6;
        for &t in &[0.1, 0.5, 0.9] {
            let fd = (seg.hodograph(t + h) - seg.hodograph(t - h)) / (2.0 * h);
            assert!((fd - seg.second_derivative(t)).norm() < 1e-6 * (1.0 + fd.norm()));
        }
    }

    #[test]
    fn arc_length_inverts() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(4);
        for _ in 0..100 {
            let seg = random_segment(&mut rng);
            for k in 0..=10 {
                let s = seg.length() * k as f64 / 10.0;
                let t = seg.parameter_at_arc_length(s);
                assert!((seg.arc_length_at(t) - s).abs() <= 1e-12 * seg.length());
            }
        }
    }
}
