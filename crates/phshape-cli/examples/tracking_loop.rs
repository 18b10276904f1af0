//! Loops of `Tracker::update` on the benchmark rod, for the figures of
//! `docs/performance.md` that the `phshape bench` tables do not print: the mean iterations
//! over a whole pass of the noisy frames, the time per frame of a fixed loop (to run
//! against another build, alternating, or under `valgrind --tool=callgrind` for
//! instructions), a hash of the tracked knots (for changes meant to be bit-identical), and
//! one noisy frame's iteration history.
//!
//! ```text
//! cargo run --release -p phshape-cli --example tracking_loop -- exact N SENSORS [FRAMES]
//! cargo run --release -p phshape-cli --example tracking_loop -- noisy N SENSORS [PASSES] [SIGMA_MM] [SIGMA_DEG]
//! cargo run --release -p phshape-cli --example tracking_loop -- noisy-sum
//! cargo run --release -p phshape-cli --example tracking_loop -- hash
//! cargo run --release -p phshape-cli --example tracking_loop -- history N SENSORS FRAME
//! cargo run --release -p phshape-cli --example tracking_loop -- exact-history N SENSORS FRAME
//! ```
//!
//! `SENSORS` is `vision`, `imu`, `fusion` or `p23`. `exact` alternates between the rod at
//! 0.99 and 1.0 of its curvature (the bench's tracked frames); `noisy` cycles over the 64
//! frames of `benchmark::noisy_frames` (1 mm and 2.5 degrees by default) after one pass to
//! settle the tracker. `noisy-sum` prints the mean iterations of one noisy pass for N = 25,
//! 50, 100, 200, the vision, fusion and IMU mixes and the noise levels (1 mm, 2.5 deg),
//! (2 mm, 5 deg), (0.5 mm, 1.25 deg), and their sum (the 36-pass sum of
//! `docs/performance.md`). `hash` prints, for N = 3-200 and every sensor mix, a hash of the
//! knots of six exact frames and of the first noisy frames (all 64 below N = 100, 16 from
//! it), with their iterations: two builds that print the same lines track to the same bits.
//! `history` prints the iterations of every frame of the second noisy pass and the solver's
//! history of frame `FRAME` (0-63) in it; `exact-history` the same for the exact frames
//! (`FRAME` 0: the bend of 0.99, 1: of 1.0), after one pair of them.

use anyhow::{bail, Context};
use nalgebra::Vector3;
use phshape::benchmark::{estimate_only, noisy_frames, rod, Sensors};
use phshape::solver::Termination;
use phshape::study::noise::SensorNoise;
use phshape::{Measurements, Tracker};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: tracking_loop exact|noisy N SENSORS [COUNT] [SIGMA_MM] [SIGMA_DEG] \
                 | noisy-sum | hash | history|exact-history N SENSORS FRAME";
    match args.first().map(String::as_str) {
        Some("hash") => return hash(),
        Some("noisy-sum") => return noisy_sum(),
        Some(kind @ ("history" | "exact-history")) if args.len() == 4 => {
            let frame: usize = args[3].parse().context("FRAME")?;
            return history(
                args[1].parse().context("N")?,
                parse_sensors(&args[2])?,
                frame,
                kind == "exact-history",
            );
        }
        _ => {}
    }
    if args.len() < 3 {
        bail!(usage);
    }
    let n: usize = args[1].parse().context("N")?;
    let sensors = parse_sensors(&args[2])?;
    let count = |default: usize| -> anyhow::Result<usize> {
        args.get(3)
            .map_or(Ok(default), |v| v.parse().context("COUNT"))
    };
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
    let run = track(&frames, args[0] == "noisy", repetitions)?;
    println!(
        "{:.1} us/frame, {:.2} iterations/frame, {} of {repetitions} not converged",
        run.seconds * 1e6 / repetitions as f64,
        run.iterations as f64 / repetitions as f64,
        run.not_converged
    );
    Ok(())
}

/// What a loop of tracked frames took.
struct Run {
    seconds: f64,
    iterations: usize,
    not_converged: usize,
}

/// `repetitions` tracked frames cycling over `frames`: noisy passes after one pass to settle
/// the tracker, from the first frame; exact frames from the second (the tracker starts at
/// the first bend, so the first update goes to the other).
fn track(frames: &[Measurements], noisy: bool, repetitions: usize) -> anyhow::Result<Run> {
    let mut tracker = Tracker::new(&frames[0], &estimate_only())?;
    if noisy {
        for frame in &frames[1..] {
            tracker.update(frame)?;
        }
    }
    let first = usize::from(!noisy);
    let start = std::time::Instant::now();
    let (mut iterations, mut not_converged) = (0, 0);
    for i in 0..repetitions {
        let report = tracker.update(&frames[(i + first) % frames.len()])?;
        iterations += report.iterations;
        if report.termination != Termination::Converged {
            not_converged += 1;
        }
    }
    Ok(Run {
        seconds: start.elapsed().as_secs_f64(),
        iterations,
        not_converged,
    })
}

/// The mean iterations of one noisy pass for each size, mix and noise level, and their sum.
fn noisy_sum() -> anyhow::Result<()> {
    let (mut sum, mut not_converged) = (0.0, 0);
    for n in [25, 50, 100, 200] {
        for sensors in [Sensors::Vision, Sensors::Fusion, Sensors::Imu] {
            for (sigma_mm, sigma_deg) in [(1.0, 2.5), (2.0, 5.0), (0.5, 1.25)] {
                let frames = noisy_frames(n, sensors, &SensorNoise::gaussian(sigma_mm, sigma_deg))?;
                let run = track(&frames, true, frames.len())?;
                let mean = run.iterations as f64 / frames.len() as f64;
                println!(
                    "N = {n:3} {:10} {sigma_mm} mm {sigma_deg} deg: {mean:.2} iterations/frame, {} not converged",
                    sensors.name(),
                    run.not_converged
                );
                sum += mean;
                not_converged += run.not_converged;
            }
        }
    }
    println!("sum {sum:.2}, {not_converged} frames not converged");
    Ok(())
}

fn parse_sensors(name: &str) -> anyhow::Result<Sensors> {
    name.parse().map_err(anyhow::Error::msg)
}

/// FNV-1a over the bits of the tracked knots after each frame, and the iterations, for
/// every N and sensor mix.
fn hash() -> anyhow::Result<()> {
    let options = estimate_only();
    for n in [3, 6, 12, 25, 50, 100, 200] {
        for sensors in [Sensors::Vision, Sensors::Imu, Sensors::Fusion, Sensors::P23] {
            let mut state = 0xcbf2_9ce4_8422_2325u64;
            let mut iterations = 0;
            let mut knots = vec![Vector3::zeros(); n + 1];
            let mut track = |first: &Measurements, rest: &[Measurements]| -> anyhow::Result<()> {
                let mut tracker = Tracker::new(first, &options)?;
                for frame in rest {
                    iterations += tracker.update(frame)?.iterations;
                    tracker.knot_positions_mm(&mut knots);
                    for v in knots.iter().flat_map(|p| p.iter()) {
                        state = (state ^ v.to_bits()).wrapping_mul(0x0100_0000_01b3);
                    }
                }
                Ok(())
            };
            let (less, more) = (rod(n, sensors, 0.99)?, rod(n, sensors, 1.0)?);
            let exact: Vec<Measurements> = (0..6)
                .map(|i| {
                    if i % 2 == 0 {
                        more.clone()
                    } else {
                        less.clone()
                    }
                })
                .collect();
            track(&less, &exact)?;
            let noisy = noisy_frames(n, sensors, &SensorNoise::gaussian(1.0, 2.5))?;
            let count = if n >= 100 { 16 } else { noisy.len() };
            track(&noisy[0], &noisy[1..count])?;
            println!(
                "N = {n:3} {:10} {state:016x} {iterations} iterations",
                sensors.name()
            );
        }
    }
    Ok(())
}

/// The iterations of every frame of the second noisy pass (or of the second exact pair of
/// bends), and frame `show`'s history.
fn history(n: usize, sensors: Sensors, show: usize, exact: bool) -> anyhow::Result<()> {
    let frames = if exact {
        vec![rod(n, sensors, 0.99)?, rod(n, sensors, 1.0)?]
    } else {
        noisy_frames(n, sensors, &SensorNoise::gaussian(1.0, 2.5))?
    };
    let mut options = estimate_only();
    options.solver.record_history = true;
    let mut tracker = Tracker::new(&frames[0], &options)?;
    for frame in &frames[1..] {
        tracker.update(frame)?;
    }
    let mut counts = Vec::with_capacity(frames.len());
    for (k, frame) in frames.iter().enumerate() {
        counts.push(tracker.update(frame)?.iterations.to_string());
        if k == show {
            println!("iteration | objective | violation | optimality | radius | step | ratio | accepted | corrected | full space | chord");
            for (i, r) in tracker.history().iter().enumerate() {
                println!(
                    "{i} | {:.9e} | {:.1e} | {:.1e} | {:.1e} | {:.1e} | {:.3} | {} | {} | {} | {}",
                    r.objective,
                    r.violation,
                    r.optimality,
                    r.radius,
                    r.step_norm,
                    r.ratio,
                    r.accepted,
                    r.second_order_correction,
                    r.full_space,
                    r.chord
                );
            }
        }
    }
    println!("iterations per frame: {}", counts.join(" "));
    Ok(())
}
