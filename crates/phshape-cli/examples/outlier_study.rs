//! The outlier test on the public PyElastica shapes: fusion of every sensor under the paper's
//! noise (markers uniform in +-3 mm per coordinate, IMUs tilted by up to 2.5 degrees) with
//! matched sigmas; per pose, how often a planted faulty IMU (30 degrees off) and a bad marker
//! (50 mm off) are named, and how often clean data raise an alarm.
//!
//! ```text
//! cargo run --release -p phshape-cli --example outlier_study [ELASTICA_DIR] [TRIALS] [flag|reject]
//! ```

use phshape::outliers::DEFAULT_SIGNIFICANCE;
use phshape::study::{fault_study, FaultConfig, FaultTally};
use phshape::{Estimator, OutlierPolicy, ReconstructOptions};
use phshape_cli::commands::reconstruct::{measurements, Settings};
use phshape_cli::pose::{pose_files_in, PoseFile};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let dir = args
        .get(1)
        .map_or("../shared/data/elastica", String::as_str);
    let trials: usize = args.get(2).map_or(Ok(40), |s| s.parse())?;
    let significance = DEFAULT_SIGNIFICANCE;
    let outliers = match args.get(3).map(String::as_str) {
        None | Some("reject") => OutlierPolicy::Reject { significance },
        Some("flag") => OutlierPolicy::Flag { significance },
        Some(other) => anyhow::bail!("policy {other:?}: expected flag or reject"),
    };
    let mut config = FaultConfig {
        trials,
        ..FaultConfig::default()
    };
    config.options = ReconstructOptions {
        estimator: Estimator::NoiseAware(config.noise.matched_model()),
        outliers,
        ..ReconstructOptions::default()
    };
    println!(
        "{outliers:?}, {trials} trials per pose, noise {:?}",
        config.noise
    );
    println!(
        "| pose | false alarms | IMU found | IMU: others flagged | marker found | marker: others flagged | mean solve |"
    );
    println!("|---|---|---|---|---|---|---|");
    let pct = |share: f64| format!("{:.1} %", 100.0 * share);
    let row = |name: &str, t: &FaultTally| {
        println!(
            "| {name} | {} | {} | {} | {} | {} | {:.0} us |",
            pct(t.false_alarm_rate()),
            pct(t.imu_detection_rate()),
            pct(t.imu_misattribution_rate()),
            pct(t.marker_detection_rate()),
            pct(t.marker_misattribution_rate()),
            1e6 * t.mean_solve_seconds()
        );
    };
    let mut all = Vec::new();
    for path in pose_files_in(dir.as_ref())? {
        let pose = PoseFile::parse(&std::fs::read_to_string(&path)?)?;
        let clean = measurements(&pose, &Settings::parse("all", "all"))?;
        let tally = fault_study(&clean, &config)?;
        row(pose.name.as_deref().unwrap_or("?"), &tally);
        all.push(tally);
    }
    row("**all**", &FaultTally::sum(&all));
    Ok(())
}
