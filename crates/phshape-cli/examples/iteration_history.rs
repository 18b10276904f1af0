//! The solver's iteration history on one benchmark case (`phshape::benchmark`), for reading
//! how a solve converges: objective, violation, optimality, trust radius, step, the ratio of
//! actual to predicted merit reduction, acceptance and second-order correction per iteration.
//!
//! ```text
//! cargo run --release -p phshape-cli --example iteration_history -- N vision|imu|fusion|p23 cold|warm
//! ```

use phshape::benchmark::{estimate_only, Case, Sensors};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: iteration_history N vision|imu|fusion|p23 cold|warm";
    let n: usize = args.get(1).ok_or_else(|| anyhow::anyhow!(usage))?.parse()?;
    let sensors: Sensors = args
        .get(2)
        .ok_or_else(|| anyhow::anyhow!(usage))?
        .parse()
        .map_err(anyhow::Error::msg)?;
    let warm = match args.get(3).map(String::as_str) {
        Some("warm") => true,
        Some("cold") => false,
        _ => anyhow::bail!(usage),
    };
    let mut options = estimate_only();
    options.solver.record_history = true;
    let case = Case::new(n, sensors, warm, &options)?;
    let r = case.solve(&options)?;
    println!(
        "iteration | objective | violation | optimality | radius | step | ratio | accepted | corrected | chord | full space"
    );
    for (i, h) in r.report.history.iter().enumerate() {
        println!(
            "{i} | {:.6e} | {:.1e} | {:.1e} | {:.1e} | {:.1e} | {:.3} | {} | {} | {} | {}",
            h.objective,
            h.violation,
            h.optimality,
            h.radius,
            h.step_norm,
            h.ratio,
            h.accepted,
            h.second_order_correction,
            h.chord,
            h.full_space
        );
    }
    println!(
        "{}: {} iterations",
        r.report.status.as_str(),
        r.report.iterations
    );
    Ok(())
}
