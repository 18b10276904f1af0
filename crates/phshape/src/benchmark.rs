//! Benchmark cases and a timer without a harness, shared by `phshape bench` and the divan
//! benchmarks (`cargo bench -p phshape`), so that both measure the same thing.
//!
//! The backbone is a 525 mm rod (the paper's length) bent as a helix arc (radius 250 mm,
//! pitch angle 20 degrees: about a third of a turn), cut into `N` equal segments, its knot
//! positions and tangents exact. A warm start is the solution of the same rod a frame
//! earlier, when the helix was 1 % less curved (a small motion of the manipulator).

use crate::solver::Termination;
use crate::{reconstruct, reconstruct_from, Measurements, OutlierPolicy, PhSpline, Tracker};
use crate::{Error, ReconstructOptions};
use nalgebra::Vector3;
use std::time::{Duration, Instant};

/// Total length of the benchmark rod, mm.
pub const ROD_LENGTH_MM: f64 = 525.0;

/// Which sensors a case reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sensors {
    /// A marker at every knot.
    Vision,
    /// An IMU at every knot.
    Imu,
    /// Every marker and every IMU.
    Fusion,
    /// Every IMU and the markers at knots 2 and 3 (the paper's P23; for `N = 3`).
    P23,
}

impl Sensors {
    /// A short name for tables.
    pub fn name(self) -> &'static str {
        match self {
            Self::Vision => "vision",
            Self::Imu => "IMU",
            Self::Fusion => "fusion",
            Self::P23 => "P23 + IMUs",
        }
    }
}

impl std::str::FromStr for Sensors {
    type Err = String;

    /// `vision`, `imu`, `fusion` or `p23` (case-insensitive).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "vision" => Ok(Self::Vision),
            "imu" => Ok(Self::Imu),
            "fusion" => Ok(Self::Fusion),
            "p23" => Ok(Self::P23),
            _ => Err(format!(
                "'{s}' is not a sensor mix: vision, imu, fusion or p23"
            )),
        }
    }
}

impl std::fmt::Display for Sensors {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The benchmark rod at arc length `s`, with curvature scaled by `bend` (1 at the measured
/// frame): position and unit tangent.
fn helix(s: f64, bend: f64) -> (Vector3<f64>, Vector3<f64>) {
    let radius = 250.0 / bend;
    let (cos, sin) = (20f64.to_radians().cos(), 20f64.to_radians().sin());
    let phi = s * cos / radius;
    let position = Vector3::new(radius * phi.sin(), radius * (1.0 - phi.cos()), s * sin);
    let tangent = Vector3::new(cos * phi.cos(), cos * phi.sin(), sin);
    (position, tangent)
}

/// The measurements of the benchmark rod in `n` segments, curvature scaled by `bend`.
pub fn rod(n: usize, sensors: Sensors, bend: f64) -> Result<Measurements, Error> {
    let l = ROD_LENGTH_MM / n as f64;
    let mut m = Measurements::new(vec![l; n])?;
    for k in 0..=n {
        let (p, t) = helix(k as f64 * l, bend);
        let marker = match sensors {
            Sensors::Vision | Sensors::Fusion => true,
            Sensors::Imu => k == 0,
            Sensors::P23 => k <= 2,
        };
        if marker {
            m = m.with_position(k, p)?;
        }
        if sensors != Sensors::Vision {
            m = m.with_tangent(k, t)?;
        }
    }
    Ok(m)
}

/// One benchmark case: the measurements and, for warm starts, the previous frame's shape.
#[derive(Clone, Debug)]
pub struct Case {
    /// Segments.
    pub segments: usize,
    /// Sensors read.
    pub sensors: Sensors,
    /// The frame to reconstruct.
    pub measurements: Measurements,
    /// The previous frame's solution (warm start), or `None` for a cold start.
    pub previous: Option<PhSpline>,
}

impl Case {
    /// The case of `n` segments, cold or warm started, solved with `options`.
    pub fn new(
        n: usize,
        sensors: Sensors,
        warm: bool,
        options: &ReconstructOptions,
    ) -> Result<Self, Error> {
        let previous = if warm {
            Some(reconstruct(&rod(n, sensors, 0.99)?, options)?.spline)
        } else {
            None
        };
        Ok(Self {
            segments: n,
            sensors,
            measurements: rod(n, sensors, 1.0)?,
            previous,
        })
    }

    /// One reconstruction of the case.
    pub fn solve(&self, options: &ReconstructOptions) -> Result<crate::Reconstruction, Error> {
        match &self.previous {
            Some(previous) => reconstruct_from(&self.measurements, options, previous),
            None => reconstruct(&self.measurements, options),
        }
    }
}

/// The estimate alone: the noise-aware default without the sensor tests and posterior
/// (those are measured separately: they are not part of the solve).
pub fn estimate_only() -> ReconstructOptions {
    ReconstructOptions {
        outliers: OutlierPolicy::Ignore,
        uncertainty: false,
        ..ReconstructOptions::default()
    }
}

/// Timings of repeated solves of one case.
#[derive(Clone, Debug, PartialEq)]
pub struct Timing {
    /// Median wall time of one solve.
    pub median: Duration,
    /// 90th percentile.
    pub p90: Duration,
    /// Solver iterations of one solve.
    pub iterations: usize,
    /// Solves timed.
    pub repetitions: usize,
    /// Whether the solve converged.
    pub converged: bool,
}

/// Times `case` until `budget` is spent (at least `min_repetitions` solves), after one
/// untimed solve that warms caches.
pub fn time_case(
    case: &Case,
    options: &ReconstructOptions,
    min_repetitions: usize,
    budget: Duration,
) -> Result<Timing, Error> {
    let first = case.solve(options)?;
    let converged = first.report.status == crate::Status::Converged;
    repeat(
        min_repetitions,
        budget,
        first.report.iterations,
        converged,
        || {
            std::hint::black_box(case.solve(options)?);
            Ok(true)
        },
    )
}

/// Runs `solve` until `budget` is spent (at least `min_repetitions` times, at most 100 000)
/// and summarizes the times; `converged` stays true while every solve says it converged.
fn repeat(
    min_repetitions: usize,
    budget: Duration,
    iterations: usize,
    mut converged: bool,
    mut solve: impl FnMut() -> Result<bool, Error>,
) -> Result<Timing, Error> {
    let mut times = Vec::new();
    let started = Instant::now();
    while times.len() < min_repetitions.max(1) || started.elapsed() < budget {
        let t = Instant::now();
        converged &= solve()?;
        times.push(t.elapsed());
        if times.len() >= 100_000 {
            break;
        }
    }
    times.sort();
    let at = |q: f64| times[((times.len() - 1) as f64 * q).round() as usize];
    Ok(Timing {
        median: at(0.5),
        p90: at(0.9),
        iterations,
        repetitions: times.len(),
        converged,
    })
}

/// Times [`Tracker::update`] on the benchmark rod of `n` segments: frames alternating
/// between the measured bend and the previous one (each a warm solve after a small motion,
/// as [`Case`]'s warm start), until `budget` is spent (at least `min_repetitions` frames).
/// The tracker is built and warmed before timing.
pub fn time_tracking(
    n: usize,
    sensors: Sensors,
    options: &ReconstructOptions,
    min_repetitions: usize,
    budget: Duration,
) -> Result<Timing, Error> {
    let frames = [rod(n, sensors, 1.0)?, rod(n, sensors, 0.99)?];
    let mut tracker = Tracker::new(&frames[1], options)?;
    let first = tracker.update(&frames[0])?;
    let (iterations, converged) = (
        first.iterations,
        first.termination == Termination::Converged,
    );
    let mut next = 0;
    repeat(min_repetitions, budget, iterations, converged, || {
        next = 1 - next;
        let report = tracker.update(&frames[next])?;
        Ok(report.termination == Termination::Converged)
    })
}

/// Frames of [`time_noisy_tracking`]: the rod bending from 0.99 to 1.01 of its curvature
/// and back.
const NOISY_FRAMES: usize = 64;

/// 64 noisy frames of the benchmark rod of `n` segments: the rod bends by 1 % and back, each
/// frame with its own draw of `noise` (seeded by `n`, so that runs agree).
pub fn noisy_frames(
    n: usize,
    sensors: Sensors,
    noise: &crate::study::noise::SensorNoise,
) -> Result<Vec<Measurements>, Error> {
    use rand::SeedableRng;
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x5eed + n as u64);
    (0..NOISY_FRAMES)
        .map(|i| {
            let phase = (i as f64 / NOISY_FRAMES as f64 * std::f64::consts::TAU).cos();
            let bend = 1.0 - 0.01 * phase;
            Ok(crate::study::noise::perturbed(
                &rod(n, sensors, bend)?,
                noise,
                &mut rng,
            ))
        })
        .collect()
}

/// Times [`Tracker::update`] on the [`noisy_frames`] of the benchmark rod, cycled until
/// `budget` is spent (at least `min_repetitions` frames). With noise every frame moves the
/// estimate by about the noise, not by the motion alone: this is what a camera and IMUs
/// deliver. The iterations reported are the median over the timed frames.
pub fn time_noisy_tracking(
    n: usize,
    sensors: Sensors,
    options: &ReconstructOptions,
    noise: &crate::study::noise::SensorNoise,
    min_repetitions: usize,
    budget: Duration,
) -> Result<Timing, Error> {
    let frames = noisy_frames(n, sensors, noise)?;
    let mut tracker = Tracker::new(&frames[0], options)?;
    // One untimed pass: the tracker follows the sequence from its start.
    for frame in &frames {
        tracker.update(frame)?;
    }
    let mut iterations = Vec::new();
    let mut next = 0;
    let mut timing = repeat(min_repetitions, budget, 0, true, || {
        next = (next + 1) % NOISY_FRAMES;
        let report = tracker.update(&frames[next])?;
        iterations.push(report.iterations);
        Ok(report.termination == Termination::Converged)
    })?;
    iterations.sort_unstable();
    timing.iterations = iterations[iterations.len() / 2];
    Ok(timing)
}

/// The exponent `p` of `time ~ N^p`, by least squares on `(log N, log time)`.
pub fn growth_exponent(points: &[(usize, Duration)]) -> Option<f64> {
    if points.len() < 2 {
        return None;
    }
    let xy: Vec<(f64, f64)> = points
        .iter()
        .map(|(n, t)| ((*n as f64).ln(), t.as_secs_f64().max(1e-12).ln()))
        .collect();
    let k = xy.len() as f64;
    let (mx, my) = (
        xy.iter().map(|p| p.0).sum::<f64>() / k,
        xy.iter().map(|p| p.1).sum::<f64>() / k,
    );
    let sxx: f64 = xy.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = xy.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rod_is_a_unit_speed_helix() {
        // Consecutive knots 1 mm apart along the arc are 1 mm apart in space (to curvature
        // order), and the tangent is the derivative of the position.
        let h = 1e-4;
        for s in [0.0, 100.0, 400.0] {
            let (p0, t) = helix(s, 1.0);
            let (p1, _) = helix(s + h, 1.0);
            assert!(((p1 - p0) / h - t).norm() < 1e-6);
            assert!((t.norm() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn every_case_reconstructs_its_rod() {
        for sensors in [Sensors::Vision, Sensors::Imu, Sensors::Fusion, Sensors::P23] {
            for warm in [false, true] {
                let case = Case::new(3, sensors, warm, &estimate_only()).unwrap();
                let r = case.solve(&estimate_only()).unwrap();
                assert_eq!(r.report.status, crate::Status::Converged, "{sensors:?}");
                let (tip, _) = helix(ROD_LENGTH_MM, 1.0);
                assert!(
                    (r.spline.knot_position_mm(3) - tip).norm() < 1.0,
                    "{sensors:?}"
                );
            }
        }
    }

    #[test]
    fn tracking_times_converged_frames() {
        let t = time_tracking(3, Sensors::Fusion, &estimate_only(), 4, Duration::ZERO).unwrap();
        assert!(
            t.converged && t.repetitions >= 4 && t.iterations > 0,
            "{t:?}"
        );
        assert!(t.median <= t.p90);
    }

    #[test]
    fn noisy_tracking_times_converged_frames() {
        let noise = crate::study::noise::SensorNoise::gaussian(1.0, 2.5);
        let t = time_noisy_tracking(
            6,
            Sensors::Vision,
            &estimate_only(),
            &noise,
            NOISY_FRAMES,
            Duration::ZERO,
        )
        .unwrap();
        assert!(
            t.converged && t.repetitions >= NOISY_FRAMES && t.iterations > 0,
            "{t:?}"
        );
    }

    #[test]
    fn sensor_mixes_parse_from_their_names() {
        for sensors in [Sensors::Vision, Sensors::Imu, Sensors::Fusion, Sensors::P23] {
            let name = format!("{sensors:?}");
            assert_eq!(name.parse::<Sensors>(), Ok(sensors));
        }
        assert!("camera"
            .parse::<Sensors>()
            .unwrap_err()
            .contains("'camera'"));
    }

    #[test]
    fn the_growth_exponent_of_a_power_law_is_its_power() {
        let points: Vec<(usize, Duration)> = [3usize, 6, 12, 25]
            .iter()
            .map(|&n| (n, Duration::from_secs_f64(2e-6 * (n as f64).powf(1.5))))
            .collect();
        assert!((growth_exponent(&points).unwrap() - 1.5).abs() < 1e-3);
        assert_eq!(growth_exponent(&points[..1]), None);
    }
}
