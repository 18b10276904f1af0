//! Exact constraints against the noise-aware estimate on the public PyElastica shapes, with
//! exact sensor data and with seeded noise (markers uniform in +-3 mm per coordinate, IMU
//! tangents rotated by an angle uniform in [0, 5] degrees about a random perpendicular axis):
//! the share of converged solves and the RMS error against the centerline.
//!
//! ```text
//! cargo run --release -p phshape-cli --example estimators [ELASTICA_DIR] [TRIALS]
//! ```

use phshape::study::noise::{perturbed, SensorNoise};
use phshape::{reconstruct, shape_errors, Estimator, NoiseModel, ReconstructOptions, Status};
use phshape_cli::commands::reconstruct::{measurements, Settings};
use phshape_cli::pose::{interpolate, pose_files_in, PoseFile};
use rand::SeedableRng;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let dir = args
        .get(1)
        .map_or("../shared/data/elastica", String::as_str);
    let trials: usize = args.get(2).map_or(Ok(20), |s| s.parse())?;
    let files = pose_files_in(dir.as_ref())?;
    let noise_model = NoiseModel {
        sigma_position_mm: 3.0 / 3f64.sqrt(),
        sigma_tangent_deg: 2.9,
        ..NoiseModel::default()
    };
    let estimators = [
        ("exact", Estimator::Exact),
        ("noise-aware", Estimator::NoiseAware(noise_model)),
    ];
    println!("| shape | case | data | estimator | converged | median RMS mm | max RMS mm |");
    println!("|---|---|---|---|---|---|---|");
    for path in files {
        let pose = PoseFile::parse(&std::fs::read_to_string(&path)?)?;
        let total: f64 = pose.segment_lengths.iter().sum();
        let truth = pose.ground_truth()?.expect("centerline");
        let name = pose.name.clone().unwrap_or_default();
        let mut cases = vec![
            ("vision", "all", "none"),
            ("IMU", "none", "all"),
            ("fusion", "all", "all"),
        ];
        if pose.segment_lengths.len() == 3 {
            cases.extend([
                ("P12", "1,2", "all"),
                ("P23", "2,3", "all"),
                ("P123", "1,2,3", "all"),
            ]);
        }
        for (label, positions, tangents) in cases {
            let settings = Settings::parse(positions, tangents);
            let clean = measurements(&pose, &settings)?;
            for (noisy, runs) in [(false, 1), (true, trials)] {
                for (estimator_name, estimator) in &estimators {
                    let mut rng = rand::rngs::StdRng::seed_from_u64(42);
                    let mut converged = 0;
                    let mut rms: Vec<f64> = Vec::new();
                    for _ in 0..runs {
                        let m = if noisy {
                            perturbed(&clean, &SensorNoise::uniform(3.0, 5.0), &mut rng)
                        } else {
                            clean.clone()
                        };
                        let options = ReconstructOptions {
                            estimator: *estimator,
                            ..ReconstructOptions::default()
                        };
                        if let Ok(shape) = reconstruct(&m, &options) {
                            if shape.report.status == Status::Converged {
                                converged += 1;
                                let e =
                                    shape_errors(&shape.spline, &truth, interpolate(&truth, total))
                                        .unwrap();
                                rms.push(e.rms_mm);
                            }
                        }
                    }
                    rms.sort_by(f64::total_cmp);
                    let median = rms
                        .get(rms.len() / 2)
                        .map_or("-".into(), |v| format!("{v:.2}"));
                    let max = rms.last().map_or("-".into(), |v| format!("{v:.2}"));
                    println!("| {name} | {label} | {} | {estimator_name} | {converged}/{runs} | {median} | {max} |", if noisy { "noisy" } else { "exact" });
                }
            }
        }
    }
    Ok(())
}
