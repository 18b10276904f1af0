//! `phshape bench`: the benchmark table of `docs/performance.md` on the user's machine, without
//! a harness: median and 90th-percentile time per solve, iterations, and the growth with the
//! number of segments (the cases of [`phshape::benchmark`], shared with `cargo bench`).

use phshape::benchmark::{
    estimate_only, growth_exponent, rod, time_case, time_noisy_tracking, time_tracking, Case,
    Sensors, Timing,
};
use phshape::study::noise::SensorNoise;
use phshape::study::{robustness_study, RobustnessConfig};
use phshape::ReconstructOptions;
use std::fmt::Write;
use std::time::Duration;

/// The shape tolerance of the tolerant noisy-tracking columns, mm.
const NOISY_SHAPE_TOLERANCE_MM: f64 = 0.01;

/// Settings of a benchmark run.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchSettings {
    /// Wall time spent timing each case (at least three solves are timed).
    pub budget: Duration,
    /// Segment counts of the growth table.
    pub segments: Vec<usize>,
}

impl Default for BenchSettings {
    fn default() -> Self {
        Self {
            budget: Duration::from_millis(300),
            segments: vec![3, 6, 12, 25, 50, 100, 200],
        }
    }
}

fn micros(d: Duration) -> String {
    let us = d.as_secs_f64() * 1e6;
    if us < 100.0 {
        format!("{us:.1}")
    } else {
        format!("{us:.0}")
    }
}

fn row(out: &mut String, label: &str, t: &Timing) {
    let _ = writeln!(
        out,
        "| {label} | {} | {} | {} | {}{} |",
        micros(t.median),
        micros(t.p90),
        t.iterations,
        t.repetitions,
        if t.converged { "" } else { " (not converged)" }
    );
}

/// Runs the benchmark and returns the markdown report; `progress` is told each case's name
/// before it runs.
pub fn run(settings: &BenchSettings, mut progress: impl FnMut(&str)) -> anyhow::Result<String> {
    let mut out = String::new();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let _ = writeln!(
        out,
        "phshape bench: one thread per solve, {} ms per case ({threads} threads available; the solve uses one)\n",
        settings.budget.as_millis()
    );
    let full = ReconstructOptions::default();
    let estimate = estimate_only();
    let _ = writeln!(
        out,
        "## N = 3 (525 mm helix arc, exact sensors)\n\n| case | median us | p90 us | iterations | solves timed |\n|---|---|---|---|---|"
    );
    for sensors in [Sensors::Vision, Sensors::Imu, Sensors::Fusion, Sensors::P23] {
        for (options, what) in [(&estimate, "estimate"), (&full, "with tests and posterior")] {
            for warm in [false, true] {
                let label = format!(
                    "{}, {}, {what}",
                    sensors.name(),
                    if warm { "warm" } else { "cold" }
                );
                progress(&label);
                let case = Case::new(3, sensors, warm, options)?;
                row(
                    &mut out,
                    &label,
                    &time_case(&case, options, 3, settings.budget)?,
                );
            }
        }
    }
    let _ = writeln!(
        out,
        "\n## Tracked frames, N = 3 (`Tracker::update`: warm, in place, no allocation)\n\n| case | median us | p90 us | iterations | frames timed |\n|---|---|---|---|---|"
    );
    for sensors in [Sensors::Vision, Sensors::Imu, Sensors::Fusion, Sensors::P23] {
        progress(&format!("tracking {}", sensors.name()));
        let timing = time_tracking(3, sensors, &estimate, 3, settings.budget)?;
        row(&mut out, sensors.name(), &timing);
    }
    for sensors in [Sensors::Vision, Sensors::Imu] {
        let _ = writeln!(
            out,
            "\n## Tracked frames, growth with N: {}\n\n| case | median us | p90 us | iterations | us per iteration | frames timed |\n|---|---|---|---|---|---|",
            sensors.name()
        );
        let (mut points, mut per_iteration_points) = (Vec::new(), Vec::new());
        for &n in &settings.segments {
            progress(&format!("tracking {}: N = {n}", sensors.name()));
            let t = time_tracking(n, sensors, &estimate, 3, settings.budget)?;
            let per_iteration = t.median / t.iterations.max(1) as u32;
            let _ = writeln!(
                out,
                "| N = {n} | {} | {} | {} | {} | {}{} |",
                micros(t.median),
                micros(t.p90),
                t.iterations,
                micros(per_iteration),
                t.repetitions,
                if t.converged { "" } else { " (not converged)" }
            );
            points.push((n, t.median));
            per_iteration_points.push((n, per_iteration));
        }
        if let (Some(p), Some(q)) = (
            growth_exponent(&points),
            growth_exponent(&per_iteration_points),
        ) {
            let _ = writeln!(
                out,
                "\nTime per frame ~ N^{p:.2}, per iteration ~ N^{q:.2} (least squares over N = {:?}).",
                settings.segments
            );
        }
    }
    // The noise of the default noise model: what the estimate is tuned for.
    let noise = SensorNoise::gaussian(1.0, 2.5);
    let tolerant = ReconstructOptions {
        shape_tolerance_mm: NOISY_SHAPE_TOLERANCE_MM,
        ..estimate.clone()
    };
    let _ = writeln!(
        out,
        "\n## Tracked noisy frames (Gaussian 1 mm / 2.5 deg, a new draw every frame, the rod bending 1 % and back over 64 frames)\n\nMedians over the frames timed; the last two columns stop at a shape tolerance of {NOISY_SHAPE_TOLERANCE_MM} mm (`--shape-tolerance-mm`).\n\n| case | median us | p90 us | iterations | median us, tolerance | iterations, tolerance | frames timed |\n|---|---|---|---|---|---|---|"
    );
    for sensors in [Sensors::Vision, Sensors::Imu, Sensors::Fusion] {
        let (mut points, mut tolerant_points) = (Vec::new(), Vec::new());
        for &n in &settings.segments {
            let label = format!("{}, N = {n}", sensors.name());
            progress(&format!("noisy tracking {label}"));
            let t = time_noisy_tracking(n, sensors, &estimate, &noise, 3, settings.budget)?;
            let u = time_noisy_tracking(n, sensors, &tolerant, &noise, 3, settings.budget)?;
            let _ = writeln!(
                out,
                "| {label} | {} | {} | {} | {} | {} | {}{} |",
                micros(t.median),
                micros(t.p90),
                t.iterations,
                micros(u.median),
                u.iterations,
                t.repetitions,
                if t.converged && u.converged {
                    ""
                } else {
                    " (not converged)"
                }
            );
            points.push((n, t.median));
            tolerant_points.push((n, u.median));
        }
        if let (Some(p), Some(q)) = (growth_exponent(&points), growth_exponent(&tolerant_points)) {
            let _ = writeln!(
                out,
                "| {}: time per frame ~ N^{p:.2} | | | | ~ N^{q:.2} | | |",
                sensors.name()
            );
        }
    }
    for sensors in [Sensors::Vision, Sensors::Imu] {
        let _ = writeln!(
            out,
            "\n## Growth with N: {}, estimate only\n\n| case | median us | p90 us | iterations | solves timed |\n|---|---|---|---|---|",
            sensors.name()
        );
        let mut cold_points = Vec::new();
        let mut warm_points = Vec::new();
        for &n in &settings.segments {
            for warm in [false, true] {
                let label = format!("N = {n}, {}", if warm { "warm" } else { "cold" });
                progress(&format!("{}: {label}", sensors.name()));
                let case = Case::new(n, sensors, warm, &estimate)?;
                let timing = time_case(&case, &estimate, 3, settings.budget)?;
                row(&mut out, &label, &timing);
                if warm {
                    warm_points.push((n, timing.median));
                } else {
                    cold_points.push((n, timing.median));
                }
            }
        }
        for (what, points) in [("cold", &cold_points), ("warm", &warm_points)] {
            if let Some(p) = growth_exponent(points) {
                let _ = writeln!(
                    out,
                    "\nTime ~ N^{p:.2} ({what}, least squares over N = {:?}).",
                    settings.segments
                );
            }
        }
    }
    // The default options' whole reconstruction: the sensor tests and the posterior (each
    // column of the covariance a solve of the band KKT system) on top of the estimate.
    let _ = writeln!(
        out,
        "\n## Growth with N: vision, cold, with tests and posterior (the default options)\n\n| case | median us | p90 us | iterations | solves timed |\n|---|---|---|---|---|"
    );
    let mut full_points = Vec::new();
    for &n in &settings.segments {
        let label = format!("N = {n}");
        progress(&format!("vision with tests and posterior: {label}"));
        let case = Case::new(n, Sensors::Vision, false, &full)?;
        let timing = time_case(&case, &full, 3, settings.budget)?;
        row(&mut out, &label, &timing);
        full_points.push((n, timing.median));
    }
    if let Some(p) = growth_exponent(&full_points) {
        let _ = writeln!(
            out,
            "\nTime ~ N^{p:.2} (least squares over N = {:?}).",
            settings.segments
        );
    }
    let _ = writeln!(
        out,
        "\n## Robustness study throughput (N = 3, 100 samples, +-3 mm / 5 deg uniform noise, default options, all threads)\n\n| sensors | wall time ms | samples per second |\n|---|---|---|"
    );
    for sensors in [Sensors::Vision, Sensors::Imu] {
        progress(&format!("robustness study, {}", sensors.name()));
        let clean = rod(3, sensors, 1.0)?;
        let config = RobustnessConfig {
            figure_points: 0,
            ..RobustnessConfig::default()
        };
        let started = std::time::Instant::now();
        let run = robustness_study(&clean, None, &config)?;
        let seconds = started.elapsed().as_secs_f64();
        let _ = writeln!(
            out,
            "| {} | {:.1} | {:.0} |",
            sensors.name(),
            1e3 * seconds,
            run.trials.len() as f64 / seconds
        );
    }
    Ok(out)
}
