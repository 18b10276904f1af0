//! The accuracy and speed table of the core engine on the public PyElastica shapes: every
//! shape with vision only, IMU only and fusion (all tangents with all markers, and for N = 3
//! the paper's P12, P23, P34, P123, P234), errors against the dense centerline and the median
//! solve time over many repetitions in one process.
//!
//! ```text
//! cargo run --release -p phshape-cli --example cases_table [ELASTICA_DIR] [REPETITIONS]
//! ```

use phshape::{reconstruct, shape_errors, Estimator, ReconstructOptions};
use phshape_cli::commands::reconstruct::{measurements, Settings};
use phshape_cli::pose::{interpolate, pose_files_in, PoseFile};
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let dir = args
        .get(1)
        .map_or("../shared/data/elastica", String::as_str);
    let repetitions: usize = args.get(2).map_or(Ok(200), |s| s.parse())?;
    let files = pose_files_in(dir.as_ref())?;
    println!(
        "| shape | case | estimator | status | RMS mm (%) | end knot mm (%) | median solve us |"
    );
    println!("|---|---|---|---|---|---|---|");
    for path in files {
        let pose = PoseFile::parse(&std::fs::read_to_string(&path)?)?;
        let n = pose.segment_lengths.len();
        let total: f64 = pose.segment_lengths.iter().sum();
        let truth = pose
            .ground_truth()?
            .expect("elastica poses carry a centerline");
        let mut cases = vec![
            ("vision", "all", "none"),
            ("IMU", "none", "all"),
            ("fusion all", "all", "all"),
        ];
        if n == 3 {
            cases.extend([
                ("P12", "1,2", "all"),
                ("P23", "2,3", "all"),
                ("P34", "3,4", "all"),
                ("P123", "1,2,3", "all"),
                ("P234", "2,3,4", "all"),
            ]);
        }
        for (label, positions, tangents) in cases {
            let settings = Settings::parse(positions, tangents);
            let name = pose.name.clone().unwrap_or_default();
            let m = measurements(&pose, &settings)?;
            for estimator in [Estimator::Exact, Estimator::default()] {
                let options = ReconstructOptions {
                    estimator,
                    ..ReconstructOptions::default()
                };
                let shape = match reconstruct(&m, &options) {
                    Ok(shape) => shape,
                    Err(e) => {
                        println!(
                            "| {name} | {label} | {} | invalid input: {e} | | | |",
                            estimator.name()
                        );
                        continue;
                    }
                };
                let mut times: Vec<f64> = (0..repetitions)
                    .map(|_| {
                        let start = Instant::now();
                        let r = reconstruct(&m, &options);
                        let elapsed = start.elapsed().as_secs_f64() * 1e6;
                        std::hint::black_box(r).ok();
                        elapsed
                    })
                    .collect();
                times.sort_by(f64::total_cmp);
                let e = shape_errors(&shape.spline, &truth, interpolate(&truth, total))
                    .expect("stations");
                println!(
                    "| {name} | {label} | {} | {} | {:.3} ({:.2}%) | {:.3} ({:.2}%) | {:.0} |",
                    estimator.name(),
                    shape.report.status,
                    e.rms_mm,
                    100.0 * e.rms_mm / total,
                    e.end_knot_mm,
                    100.0 * e.end_knot_mm / total,
                    times[times.len() / 2]
                );
            }
        }
    }
    Ok(())
}
