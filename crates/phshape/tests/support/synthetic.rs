//! Synthetic backbones for robustness tests and sweeps: smooth random curvature (and torsion)
//! profiles integrated along arc length with RK4 in the Frenet frame, sampled at knots of
//! unequal spacing, with optional noise (markers uniform in +-3 mm per coordinate, IMU tangents
//! rotated up to 5 degrees about a random perpendicular axis).

#![allow(dead_code)]

use nalgebra::{Rotation3, Unit, Vector3};
use phshape::Measurements;
use rand::Rng;

/// Stations `(arc length, position, unit tangent)` of a backbone from curvature `kappa(s)` and
/// torsion `tau(s)`, starting at the origin along +x.
pub fn integrate(
    kappa: &dyn Fn(f64) -> f64,
    tau: &dyn Fn(f64) -> f64,
    length: f64,
    steps: usize,
) -> Vec<(f64, Vector3<f64>, Vector3<f64>)> {
    let h = length / steps as f64;
    let (mut p, mut t, mut n, mut b) = (Vector3::zeros(), Vector3::x(), Vector3::y(), Vector3::z());
    let mut out = vec![(0.0, p, t)];
    let derivative = |s: f64, t: Vector3<f64>, n: Vector3<f64>, b: Vector3<f64>| {
        let (k, w) = (kappa(s), tau(s));
        (t, n * k, -t * k + b * w, -n * w)
    };
    for i in 0..steps {
        let s = i as f64 * h;
        let k1 = derivative(s, t, n, b);
        let k2 = derivative(
            s + h / 2.0,
            t + k1.1 * (h / 2.0),
            n + k1.2 * (h / 2.0),
            b + k1.3 * (h / 2.0),
        );
        let k3 = derivative(
            s + h / 2.0,
            t + k2.1 * (h / 2.0),
            n + k2.2 * (h / 2.0),
            b + k2.3 * (h / 2.0),
        );
        let k4 = derivative(s + h, t + k3.1 * h, n + k3.2 * h, b + k3.3 * h);
        p += (k1.0 + k2.0 * 2.0 + k3.0 * 2.0 + k4.0) * (h / 6.0);
        t += (k1.1 + k2.1 * 2.0 + k3.1 * 2.0 + k4.1) * (h / 6.0);
        n += (k1.2 + k2.2 * 2.0 + k3.2 * 2.0 + k4.2) * (h / 6.0);
        b += (k1.3 + k2.3 * 2.0 + k3.3 * 2.0 + k4.3) * (h / 6.0);
        t = t.normalize();
        n = (n - t * t.dot(&n)).normalize();
        b = t.cross(&n);
        out.push(((i + 1) as f64 * h, p, t));
    }
    out
}

/// A random synthetic backbone.
pub struct Backbone {
    /// Segment lengths, mm.
    pub lengths: Vec<f64>,
    /// Dense stations `(arc length, position, tangent)`.
    pub stations: Vec<(f64, Vector3<f64>, Vector3<f64>)>,
    /// Whether the backbone lies in the x-y plane.
    pub planar: bool,
}

const STEPS: usize = 4000;

impl Backbone {
    /// `n` segments of 60-200 mm, a smooth curvature profile scaled so that its peak times the
    /// length is at most 0.5-3 (bends up to ~170 degrees), torsion for spatial backbones.
    pub fn random(n: usize, planar: bool, rng: &mut impl Rng) -> Self {
        let lengths: Vec<f64> = (0..n).map(|_| rng.gen_range(60.0..200.0)).collect();
        let total: f64 = lengths.iter().sum();
        let (mut a0, mut a1, mut a2) = (
            rng.gen_range(-3.0..3.0),
            rng.gen_range(-4.0..4.0),
            rng.gen_range(-2.0..2.0),
        );
        let profile = |a0: f64, a1: f64, a2: f64, u: f64| a0 + a1 * u + a2 * (6.0 * u).sin();
        let peak = (0..=100)
            .map(|i| profile(a0, a1, a2, i as f64 / 100.0).abs())
            .fold(0.0, f64::max);
        let bend = rng.gen_range(0.5..3.0);
        if peak > bend {
            let scale = bend / peak;
            (a0, a1, a2) = (a0 * scale, a1 * scale, a2 * scale);
        }
        let torsion = if planar {
            0.0
        } else {
            rng.gen_range(-2.0..2.0) / total
        };
        let kappa = move |s: f64| profile(a0, a1, a2, s / total) / total;
        let stations = integrate(&kappa, &move |_| torsion, total, STEPS);
        Self {
            lengths,
            stations,
            planar,
        }
    }

    /// Total length, mm.
    pub fn total(&self) -> f64 {
        self.lengths.iter().sum()
    }

    /// The station nearest to arc length `s`.
    pub fn at(&self, s: f64) -> (f64, Vector3<f64>, Vector3<f64>) {
        let i = ((s / self.total()) * STEPS as f64).round() as usize;
        self.stations[i.min(STEPS)]
    }

    /// Ground truth `(arc length, position)` every tenth station.
    pub fn truth(&self) -> Vec<(f64, Vector3<f64>)> {
        self.stations
            .iter()
            .step_by(10)
            .map(|(s, p, _)| (*s, *p))
            .collect()
    }

    /// Measurements: markers at the knots where `seen(k)`, IMUs at every knot if `imus`, with
    /// noise if `noisy`.
    pub fn measure(
        &self,
        seen: impl Fn(usize) -> bool,
        imus: bool,
        noisy: bool,
        rng: &mut impl Rng,
    ) -> Measurements {
        let mut m = Measurements::new(self.lengths.clone()).unwrap();
        let mut s = 0.0f64;
        for k in 0..=self.lengths.len() {
            let (_, p, t) = self.at(s.min(self.total()));
            if seen(k) {
                let noise = if noisy && k > 0 {
                    Vector3::from_fn(|_, _| rng.gen_range(-3.0..3.0))
                } else {
                    Vector3::zeros()
                };
                m = m.with_position(k, p + noise).unwrap();
            }
            if imus {
                let t = if noisy {
                    let axis = t.cross(&Vector3::from_fn(|_, _| rng.gen_range(-1.0..1.0)));
                    Rotation3::from_axis_angle(
                        &Unit::new_normalize(axis),
                        rng.gen_range(0.0..5f64).to_radians(),
                    ) * t
                } else {
                    t
                };
                m = m.with_tangent(k, t).unwrap();
            }
            if k < self.lengths.len() {
                s += self.lengths[k];
            }
        }
        m
    }

    /// The eight sensor mixes of the robustness tests, in a fixed order (so a seeded `rng`
    /// gives the same cases everywhere): vision only, IMUs only, fusion, and fusion with each
    /// marker past the base occluded with probability 1/2, each exact and noisy.
    pub fn cases(&self, rng: &mut impl Rng) -> Vec<Case> {
        let n = self.lengths.len();
        let mut cases = Vec::with_capacity(8);
        for (label, markers, imus) in [
            ("vision", true, false),
            ("IMU", false, true),
            ("fusion", true, true),
            ("occluded", true, true),
        ] {
            for noisy in [false, true] {
                let occluded: Vec<bool> = (0..=n)
                    .map(|k| label == "occluded" && k > 0 && rng.gen_bool(0.5))
                    .collect();
                let measurements = self.measure(|k| markers && !occluded[k], imus, noisy, rng);
                cases.push(Case {
                    label,
                    noisy,
                    measurements,
                });
            }
        }
        cases
    }
}

/// One sensor mix of [`Backbone::cases`].
pub struct Case {
    /// `"vision"`, `"IMU"`, `"fusion"` or `"occluded"`.
    pub label: &'static str,
    /// Whether noise was added.
    pub noisy: bool,
    /// The measurements.
    pub measurements: Measurements,
}
