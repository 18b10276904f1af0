//! Which bending energy, and which weight, makes the best noise-aware prior: eq. 13 (an energy
//! of the coefficients), `integral |r''|^2` or the elastic `integral kappa^2 ds` (energies of
//! the curve), on the public
//! PyElastica shapes with exact data (every sensor mix) and under the paper's noise.
//!
//! ```text
//! cargo run --release -p phshape-cli --example energy_study [ELASTICA_DIR] [SAMPLES]
//! ```

use phshape::study::noise::SensorNoise;
use phshape::study::{robustness_study, RobustnessConfig};
use phshape::{
    reconstruct, shape_errors, Energy, Estimator, NoiseModel, ReconstructOptions, Status,
};
use phshape_cli::commands::reconstruct::{measurements, Settings};
use phshape_cli::pose::{interpolate, pose_files_in, PoseFile};

fn settings(positions: &str, tangents: &str) -> Settings {
    Settings::parse(positions, tangents)
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let dir = args
        .get(1)
        .map_or("../shared/data/elastica", String::as_str);
    let samples: usize = args.get(2).map_or(Ok(20), |s| s.parse())?;
    let files = pose_files_in(dir.as_ref())?;
    let poses: Vec<PoseFile> = files
        .iter()
        .map(|p| PoseFile::parse(&std::fs::read_to_string(p).unwrap()).unwrap())
        .collect();
    let variants = [
        (Energy::Coefficients, 1.0),
        (Energy::Coefficients, 10.0),
        (Energy::Curve, 0.001),
        (Energy::Curve, 0.01),
        (Energy::Curve, 0.1),
        (Energy::Curve, 1.0),
        (Energy::Elastic, 0.001),
        (Energy::Elastic, 0.01),
        (Energy::Elastic, 0.1),
        (Energy::Elastic, 1.0),
        (Energy::Elastic, 10.0),
        (Energy::Elastic, 100.0),
    ];
    println!("| energy | weight | exact data: mean / max RMS mm (failed) | noisy vision median / max | noisy IMU | noisy fusion | noisy P23 + IMUs |");
    println!("|---|---|---|---|---|---|---|");
    for (energy, weight) in variants {
        let mut clean: Vec<f64> = Vec::new();
        let mut failed = 0;
        for pose in &poses {
            let truth = pose.ground_truth()?.unwrap();
            let total: f64 = pose.segment_lengths.iter().sum();
            let mut cases = vec![("all", "none"), ("none", "all"), ("all", "all")];
            if pose.segment_lengths.len() == 3 {
                cases.extend([
                    ("1,2", "all"),
                    ("2,3", "all"),
                    ("3,4", "all"),
                    ("2,4", "all"),
                    ("1,4", "all"),
                ]);
            }
            for (p, t) in cases {
                let m = measurements(pose, &settings(p, t))?;
                let options = ReconstructOptions {
                    estimator: Estimator::NoiseAware(NoiseModel {
                        energy,
                        energy_weight: weight,
                        ..NoiseModel::default()
                    }),
                    ..Default::default()
                };
                match reconstruct(&m, &options) {
                    Ok(r) if r.report.status == Status::Converged => clean.push(
                        shape_errors(&r.spline, &truth, interpolate(&truth, total))
                            .unwrap()
                            .rms_mm,
                    ),
                    _ => failed += 1,
                }
            }
        }
        let mean = clean.iter().sum::<f64>() / clean.len() as f64;
        let max = clean.iter().copied().fold(0.0, f64::max);
        let mut line = format!("| {energy:?} | {weight} | {mean:.2} / {max:.2} ({failed}) |");
        let noisy_model = NoiseModel {
            sigma_position_mm: 3.0 / 3f64.sqrt(),
            sigma_tangent_deg: 5.0 / 3f64.sqrt(),
            energy,
            energy_weight: weight,
            ..NoiseModel::default()
        };
        for (p, t, noise) in [
            ("all", "none", SensorNoise::uniform(3.0, 0.0)),
            ("none", "all", SensorNoise::uniform(0.0, 5.0)),
            ("all", "all", SensorNoise::uniform(3.0, 5.0)),
            ("2,3", "all", SensorNoise::uniform(3.0, 5.0)),
        ] {
            let (mut medians, mut worst, mut failures) = (Vec::new(), 0.0f64, 0);
            for pose in &poses {
                let truth = pose.ground_truth()?.unwrap();
                let m = measurements(pose, &settings(p, t))?;
                let config = RobustnessConfig {
                    noise,
                    samples,
                    options: ReconstructOptions {
                        estimator: Estimator::NoiseAware(noisy_model),
                        ..Default::default()
                    },
                    figure_points: 0,
                    ..Default::default()
                };
                let run = robustness_study(&m, Some(&truth), &config)?;
                failures += run.failed;
                if let Some(e) = run.error {
                    medians.push(e.median_rms_mm);
                    worst = worst.max(e.max_rms_mm);
                }
            }
            let mean_median = medians.iter().sum::<f64>() / medians.len().max(1) as f64;
            line += &format!(
                " {mean_median:.2} / {worst:.2}{} |",
                if failures > 0 {
                    format!(" ({failures} failed)")
                } else {
                    String::new()
                }
            );
        }
        println!("{line}");
    }
    Ok(())
}
