//! The twist prior's weight (`NoiseModel::twist_weight`, `docs/noise-aware.md`, "The twist
//! prior"): its bias on the exact benchmark helix (the largest knot error against the rod's
//! knots, every sensor mix, N = 3-25) and the mean iterations of one pass of the benchmark's
//! noisy tracked frames (`benchmark::noisy_frames`, 1 mm and 2.5 degrees, after a settling
//! pass), for each weight.
//!
//! ```text
//! cargo run --release -p phshape-cli --example twist_weight -- [WEIGHTS]
//! ```
//!
//! `WEIGHTS` is a comma-separated list of `mu` (default `0,1,3`); the prior's weight on the
//! sum is `mu N`, so at N = 100 `mu` = 0.01, 0.1, 1 and 10 are the flat weights 1, 10, 100
//! and 1000.

use anyhow::Context;
use phshape::benchmark::{estimate_only, noisy_frames, rod, Sensors};
use phshape::study::noise::SensorNoise;
use phshape::{reconstruct, Estimator, NoiseModel, ReconstructOptions, Tracker};

fn main() -> anyhow::Result<()> {
    let weights: Vec<f64> = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "0,1,3".to_string())
        .split(',')
        .map(|w| w.trim().parse().context("WEIGHTS"))
        .collect::<anyhow::Result<_>>()?;
    let options = |mu: f64| ReconstructOptions {
        estimator: Estimator::NoiseAware(NoiseModel {
            twist_weight: mu,
            ..NoiseModel::default()
        }),
        ..estimate_only()
    };
    let header: Vec<String> = weights.iter().map(|mu| format!("mu = {mu}")).collect();
    println!("## Largest knot error on the exact helix, mm (iterations)\n");
    println!("| N | sensors | {} |", header.join(" | "));
    println!("|---|---|{}", "---|".repeat(weights.len()));
    let sensors = [Sensors::Vision, Sensors::Imu, Sensors::Fusion, Sensors::P23];
    for n in [3, 6, 12, 25] {
        let truth = rod(n, Sensors::Vision, 1.0)?;
        for s in sensors {
            let frame = rod(n, s, 1.0)?;
            let mut cells = Vec::new();
            for &mu in &weights {
                let r = reconstruct(&frame, &options(mu))?;
                let error = (0..=n)
                    .map(|k| {
                        let known = truth.position_mm(k).expect("every knot seen");
                        (r.spline.knot_position_mm(k) - known).norm()
                    })
                    .fold(0.0, f64::max);
                cells.push(format!("{error:.3} ({})", r.report.iterations));
            }
            println!("| {n} | {} | {} |", s.name(), cells.join(" | "));
        }
    }
    println!("\n## Noisy tracked frames: mean iterations of one pass\n");
    println!("| N | sensors | {} |", header.join(" | "));
    println!("|---|---|{}", "---|".repeat(weights.len()));
    for n in [25, 100] {
        for s in [Sensors::Vision, Sensors::Imu, Sensors::Fusion] {
            let frames = noisy_frames(n, s, &SensorNoise::gaussian(1.0, 2.5))?;
            let mut cells = Vec::new();
            for &mu in &weights {
                let mut tracker = Tracker::new(&frames[0], &options(mu))?;
                for frame in &frames[1..] {
                    tracker.update(frame)?;
                }
                let mut iterations = 0;
                for frame in &frames {
                    iterations += tracker.update(frame)?.iterations;
                }
                cells.push(format!("{:.2}", iterations as f64 / frames.len() as f64));
            }
            println!("| {n} | {} | {} |", s.name(), cells.join(" | "));
        }
    }
    Ok(())
}
