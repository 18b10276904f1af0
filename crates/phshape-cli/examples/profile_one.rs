//! Reconstructs one pose many times, for profilers.
//!
//! ```text
//! cargo run --release -p phshape-cli --example profile_one -- POSE.json POSITIONS TANGENTS [REPETITIONS]
//! ```

use phshape::{reconstruct, ReconstructOptions};
use phshape_cli::commands::reconstruct::{measurements, Settings};
use phshape_cli::pose::PoseFile;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let pose = PoseFile::parse(&std::fs::read_to_string(&args[1])?)?;
    let settings = Settings::select(
        args[2].parse().map_err(anyhow::Error::msg)?,
        args[3].parse().map_err(anyhow::Error::msg)?,
    );
    let repetitions: usize = args.get(4).map_or(Ok(2000), |s| s.parse())?;
    let m = measurements(&pose, &settings)?;
    let options = ReconstructOptions::default();
    let start = std::time::Instant::now();
    let mut iterations = 0;
    for _ in 0..repetitions {
        let r = reconstruct(&m, &options)?;
        iterations += r.report.iterations;
    }
    let per = start.elapsed().as_secs_f64() * 1e6 / repetitions as f64;
    println!(
        "{per:.1} us per reconstruction, {} iterations",
        iterations / repetitions
    );
    Ok(())
}
