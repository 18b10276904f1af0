//! Loops of one-shot reconstructions (`reconstruct`, `reconstruct_from`) of the benchmark
//! rod, for the one-shot figures of `docs/performance.md`: the time per solve of a fixed
//! loop (to run against another build, alternating), or under
//! `valgrind --tool=callgrind` for instructions (the difference of two loop lengths
//! leaves out the case's construction).
//!
//! ```text
//! cargo run --release -p phshape-cli --example one_shot_loop -- N SENSORS cold|warm SOLVES [full]
//! ```
//!
//! `SENSORS` is `vision`, `imu`, `fusion` or `p23`. A `warm` solve starts from the
//! solution of the rod 1 % less bent (`benchmark::Case`). The options are the estimate
//! alone (`benchmark::estimate_only`), or with `full` the defaults: sensor tests and
//! posterior; `full` also times, once, the posterior's knot covariances and those of 101
//! samples (what `phshape reconstruct` prints as `std_mm`).

use anyhow::{bail, Context};
use phshape::benchmark::{estimate_only, Case, Sensors};
use phshape::ReconstructOptions;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if !(4..=5).contains(&args.len()) {
        bail!("usage: one_shot_loop N SENSORS cold|warm SOLVES [full]");
    }
    let n: usize = args[0].parse().context("N")?;
    let sensors = match args[1].as_str() {
        "vision" => Sensors::Vision,
        "imu" => Sensors::Imu,
        "fusion" => Sensors::Fusion,
        "p23" => Sensors::P23,
        other => bail!("SENSORS: vision, imu, fusion or p23, not {other:?}"),
    };
    let warm = match args[2].as_str() {
        "cold" => false,
        "warm" => true,
        other => bail!("cold or warm, not {other:?}"),
    };
    let solves: usize = args[3].parse().context("SOLVES")?;
    let options = match args.get(4).map(String::as_str) {
        None => estimate_only(),
        Some("full") => ReconstructOptions::default(),
        Some(other) => bail!("the fifth argument is `full`, not {other:?}"),
    };
    let case = Case::new(n, sensors, warm, &options)?;
    let started = std::time::Instant::now();
    let mut iterations = 0;
    let mut last = None;
    for _ in 0..solves {
        let solved = case.solve(&options)?;
        iterations += solved.report.iterations;
        last = Some(solved);
    }
    let per = started.elapsed().as_secs_f64() * 1e6 / solves.max(1) as f64;
    println!(
        "{per:.1} us per solve, {:.2} iterations per solve",
        iterations as f64 / solves.max(1) as f64
    );
    if let Some(posterior) = last.as_ref().and_then(|r| r.posterior.as_ref()) {
        let started = std::time::Instant::now();
        let knots = posterior.knot_covariances_mm2();
        let knots_us = started.elapsed().as_secs_f64() * 1e6;
        let started = std::time::Instant::now();
        let samples = posterior.sample_covariances_mm2(101);
        let samples_us = started.elapsed().as_secs_f64() * 1e6;
        println!(
            "posterior: {} knot covariances in {knots_us:.0} us, {} sample covariances in {samples_us:.0} us",
            knots.len(),
            samples.len()
        );
    }
    Ok(())
}
