//! Loops of `Tracker::update` on the benchmark rod, for the figures of
//! `docs/performance.md` that the `phshape bench` tables do not print: the mean iterations
//! over a whole pass of the noisy frames, and the time per frame of a fixed loop (to run
//! against another build, alternating, or under `valgrind --tool=callgrind` for
//! instructions).
//!
//! ```text
//! cargo run --release -p phshape-cli --example tracking_loop -- exact N SENSORS [FRAMES]
//! cargo run --release -p phshape-cli --example tracking_loop -- noisy N SENSORS [PASSES] [SIGMA_MM] [SIGMA_DEG]
//! ```
//!
//! `SENSORS` is `vision`, `imu`, `fusion` or `p23`. `exact` alternates between the rod at
//! 0.99 and 1.0 of its curvature (the bench's tracked frames); `noisy` cycles over the 64
//! frames of `benchmark::noisy_frames` (1 mm and 2.5 degrees by default) after one pass to
//! settle the tracker.

use anyhow::{bail, Context};
use phshape::benchmark::{estimate_only, noisy_frames, rod, Sensors};
use phshape::solver::Termination;
use phshape::study::noise::SensorNoise;
use phshape::Tracker;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: tracking_loop exact|noisy N SENSORS [COUNT] [SIGMA_MM] [SIGMA_DEG]";
    if args.len() < 3 {
        bail!(usage);
    }
    let n: usize = args[1].parse().context("N")?;
    let sensors: Sensors = args[2].parse().map_err(anyhow::Error::msg)?;
    let count = |default: usize| -> anyhow::Result<usize> {
        args.get(3)
            .map_or(Ok(default), |v| v.parse().context("COUNT"))
    };
    let options = estimate_only();
    let (frames, repetitions) = match args[0].as_str() {
        "exact" => (
            vec![rod(n, sensors, 0.99)?, rod(n, sensors, 1.0)?],
            count(100)?,
        ),
        "noisy" => {
            let sigma = |k: usize, default: f64| -> anyhow::Result<f64> {
                args.get(k)
                    .map_or(Ok(default), |v| v.parse().context("SIGMA"))
            };
            let noise = SensorNoise::gaussian(sigma(4, 1.0)?, sigma(5, 2.5)?);
            let frames = noisy_frames(n, sensors, &noise)?;
            let passes = count(1)?;
            (frames.clone(), passes * frames.len())
        }
        _ => bail!(usage),
    };
    let mut tracker = Tracker::new(&frames[0], &options)?;
    if args[0] == "noisy" {
        for frame in &frames[1..] {
            tracker.update(frame)?;
        }
    }
    // Exact frames start from the tracker's own frame, so the first update goes to the other
    // bend; noisy passes start at the first frame again.
    let first = usize::from(args[0] == "exact");
    let start = std::time::Instant::now();
    let (mut iterations, mut not_converged) = (0, 0);
    for i in 0..repetitions {
        let frame = &frames[(i + first) % frames.len()];
        let report = tracker.update(frame)?;
        iterations += report.iterations;
        if report.termination != Termination::Converged {
            not_converged += 1;
        }
    }
    println!(
        "{:.1} us/frame, {:.2} iterations/frame, {not_converged} of {repetitions} not converged",
        start.elapsed().as_secs_f64() * 1e6 / repetitions as f64,
        iterations as f64 / repetitions as f64
    );
    Ok(())
}
