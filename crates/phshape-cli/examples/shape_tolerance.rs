//! A strict tracker and one with a shape tolerance on the same noisy frames
//! (`phshape::benchmark::noisy_frames`, twice over): iterations and time per frame, frames
//! that did not converge, and how far the tolerant tracker's knots stray from the strict
//! one's. The numbers of `docs/performance-history.md` on the shape tolerance come from it.
//!
//! ```text
//! cargo run --release -p phshape-cli --example shape_tolerance -- N vision|imu|fusion|p23 TOLERANCE_MM
//! ```

use phshape::benchmark::{estimate_only, noisy_frames, Sensors};
use phshape::solver::Termination;
use phshape::study::noise::SensorNoise;
use phshape::{ReconstructOptions, Tracker};
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: shape_tolerance N vision|imu|fusion|p23 TOLERANCE_MM";
    let n: usize = args.get(1).ok_or_else(|| anyhow::anyhow!(usage))?.parse()?;
    let sensors: Sensors = args
        .get(2)
        .ok_or_else(|| anyhow::anyhow!(usage))?
        .parse()
        .map_err(anyhow::Error::msg)?;
    let tolerance_mm: f64 = args.get(3).ok_or_else(|| anyhow::anyhow!(usage))?.parse()?;
    let frames = noisy_frames(n, sensors, &SensorNoise::gaussian(1.0, 2.5))?;
    let strict = estimate_only();
    let tolerant = ReconstructOptions {
        shape_tolerance_mm: tolerance_mm,
        ..strict.clone()
    };
    let mut trackers = [
        Tracker::new(&frames[0], &strict)?,
        Tracker::new(&frames[0], &tolerant)?,
    ];
    let (mut iterations, mut seconds, mut failed) = ([0usize; 2], [0.0f64; 2], [0usize; 2]);
    let mut knots = [
        vec![nalgebra::Vector3::zeros(); n + 1],
        vec![nalgebra::Vector3::zeros(); n + 1],
    ];
    let mut worst_mm = 0.0f64;
    let sequence: Vec<_> = frames.iter().chain(&frames).collect();
    for frame in &sequence {
        for (k, tracker) in trackers.iter_mut().enumerate() {
            let started = Instant::now();
            let report = tracker.update(frame)?;
            seconds[k] += started.elapsed().as_secs_f64();
            iterations[k] += report.iterations;
            failed[k] += usize::from(report.termination != Termination::Converged);
            tracker.knot_positions_mm(&mut knots[k]);
        }
        for (p, q) in knots[0].iter().zip(&knots[1]) {
            worst_mm = worst_mm.max((p - q).norm());
        }
    }
    let frames_run = sequence.len() as f64;
    println!(
        "N = {n}, {sensors}, {} frames: iterations per frame {:.1} strict, {:.1} at {tolerance_mm} mm; \
         us per frame {:.0} and {:.0}; not converged {} and {}; knots at most {worst_mm:.2e} mm from the strict tracker's",
        sequence.len(),
        iterations[0] as f64 / frames_run,
        iterations[1] as f64 / frames_run,
        1e6 * seconds[0] / frames_run,
        1e6 * seconds[1] / frames_run,
        failed[0],
        failed[1],
    );
    Ok(())
}
