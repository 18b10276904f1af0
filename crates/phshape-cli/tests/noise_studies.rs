//! The noise-aware estimate against the exact formulation and against IMU-only, and the
//! calibration of its uncertainty, on the public PyElastica shapes with seeded synthetic
//! noise. Every number the assertions guard was measured with this file's seeds and is
//! written next to its bound; docs/noise-aware.md has the tables.

mod common;

use nalgebra::{Matrix3, Vector3};
use phshape::outliers::chi_square_survival;
use phshape::study::noise::{perturbed, SensorNoise};
use phshape::study::{occlusion_cases, occlusion_study};
use phshape::{reconstruct, Estimator, OutlierPolicy, ReconstructOptions, Status};
use phshape_cli::commands::reconstruct::{measurements, Settings};
use phshape_cli::pose::{interpolate, PoseFile};
use rand::rngs::StdRng;
use rand::SeedableRng;

fn matched(noise: &SensorNoise) -> ReconstructOptions {
    ReconstructOptions {
        estimator: Estimator::NoiseAware(noise.matched_model()),
        outliers: OutlierPolicy::Ignore,
        ..ReconstructOptions::default()
    }
}

fn truth_of(pose: &PoseFile) -> (Vec<(f64, Vector3<f64>)>, Vector3<f64>) {
    let truth = pose.ground_truth().unwrap().unwrap();
    let tip = interpolate(&truth, pose.segment_lengths.iter().sum());
    (truth, tip)
}

/// For every occlusion case of Table III (IMU only, vision only, every IMU with every subset
/// of two or more markers), the mean RMS error over seeded noisy trials, per pose; fusion
/// must be no worse than IMU only on average, the paper's Table III failure.
#[test]
fn fusion_is_no_worse_than_imu_only_for_every_occlusion_subset() {
    const TRIALS: u64 = 10;
    for tangent_deg in [2.5, 5.0] {
        let noise = SensorNoise::uniform(3.0, tangent_deg);
        let options = matched(&noise);
        let mut worst_ratio: f64 = 0.0;
        for pose in common::elastica_pose_files() {
            let full = measurements(&pose, &Settings::parse("all", "all")).unwrap();
            let (truth, tip) = truth_of(&pose);
            let cases = occlusion_cases(full.num_knots());
            let mut sums = vec![0.0; cases.len()];
            let mut rng = StdRng::seed_from_u64(7);
            for _ in 0..TRIALS {
                let noisy = perturbed(&full, &noise, &mut rng);
                for (sum, row) in sums
                    .iter_mut()
                    .zip(occlusion_study(&noisy, &truth, tip, &options, 0))
                {
                    assert_eq!(row.status, Some(Status::Converged), "{}", row.case.label);
                    *sum += row.error.unwrap().rms_mm / TRIALS as f64;
                }
            }
            let imu_only = sums[0];
            for (case, mean) in cases.iter().zip(&sums).skip(2) {
                let name = pose.name.as_deref().unwrap();
                worst_ratio = worst_ratio.max(mean / imu_only);
                assert!(
                    *mean <= imu_only,
                    "{name} {tangent_deg} deg, {}: fusion {mean:.2} mm, IMU only {imu_only:.2} mm",
                    case.label
                );
            }
        }
        println!("{tangent_deg} deg: worst fusion / IMU-only ratio {worst_ratio:.3}");
    }
}

/// Under the paper's noise the exact formulation fails on many inputs (a noisy chord longer
/// than its segment, or no shape through every noisy measurement) and over-fits the others;
/// the noise-aware estimate converges on all of them with a lower mean error.
#[test]
fn the_noise_aware_estimate_beats_the_exact_one_under_noise() {
    const TRIALS: usize = 8;
    let noise = SensorNoise::uniform(3.0, 5.0);
    let exact = ReconstructOptions {
        estimator: Estimator::Exact,
        ..ReconstructOptions::default()
    };
    for (positions, tangents) in [
        ("all", "none"),
        ("all", "all"),
        ("2,3", "all"),
        ("none", "all"),
    ] {
        let (mut failed, mut total) = (0, 0);
        let (mut exact_sum, mut aware_sum, mut aware_on_converged) = (0.0, 0.0, 0.0);
        for pose in common::elastica_pose_files() {
            let clean = measurements(&pose, &Settings::parse(positions, tangents)).unwrap();
            let mut rng = StdRng::seed_from_u64(11);
            for _ in 0..TRIALS {
                let noisy = perturbed(&clean, &noise, &mut rng);
                let aware = reconstruct(&noisy, &matched(&noise)).unwrap();
                assert_eq!(aware.report.status, Status::Converged, "{}", aware.report);
                let aware_rms = common::rms_mm(&pose, &aware.spline);
                aware_sum += aware_rms;
                total += 1;
                match reconstruct(&noisy, &exact) {
                    Ok(r) if r.report.status == Status::Converged => {
                        exact_sum += common::rms_mm(&pose, &r.spline);
                        aware_on_converged += aware_rms;
                    }
                    _ => failed += 1,
                }
            }
        }
        let converged = (total - failed).max(1) as f64;
        println!(
            "{positions}/{tangents}: exact failed {failed}/{total}, exact mean {:.2} mm, noise-aware {:.2} mm on the same inputs, {:.2} mm on all",
            exact_sum / converged,
            aware_on_converged / converged,
            aware_sum / total as f64
        );
        assert!(
            failed == total || aware_on_converged < exact_sum,
            "{positions}/{tangents}"
        );
    }
}

/// The share of true knot positions inside the 1-sigma ellipsoid of the Laplace posterior,
/// against the nominal share for the ellipsoid's dimension (`P(chi2_d <= 1)`: 68.3 % for 1,
/// 39.3 % for 2, 19.9 % for 3), under Gaussian noise of the sigmas the estimate assumes.
#[test]
fn the_posterior_is_calibrated() {
    const TRIALS: usize = 12;
    let noise = SensorNoise::gaussian(3.0, 2.5);
    for (positions, tangents) in [
        ("all", "none"),
        ("all", "all"),
        ("2,3", "all"),
        ("none", "all"),
    ] {
        let (mut inside, mut nominal, mut count) = (0.0, 0.0, 0usize);
        for pose in common::elastica_pose_files() {
            let clean = measurements(&pose, &Settings::parse(positions, tangents)).unwrap();
            let truth: Vec<Vector3<f64>> =
                pose.positions().unwrap().into_iter().flatten().collect();
            let mut rng = StdRng::seed_from_u64(3);
            let options = ReconstructOptions {
                uncertainty: true,
                ..matched(&noise)
            };
            for _ in 0..TRIALS {
                let noisy = perturbed(&clean, &noise, &mut rng);
                let shape = reconstruct(&noisy, &options).unwrap();
                let posterior = shape.posterior.as_ref().unwrap();
                for (k, cov) in posterior.knot_covariances_mm2().iter().enumerate().skip(1) {
                    let error = truth[k] - shape.spline.knot_position_mm(k);
                    let (d2, dim) = mahalanobis(cov, &error);
                    inside += f64::from(d2 <= 1.0);
                    nominal += 1.0 - chi_square_survival(1.0, dim);
                    count += 1;
                }
            }
        }
        let (share, nominal) = (inside / count as f64, nominal / count as f64);
        let report = format!(
            "{positions}/{tangents}: {:.1} % inside, nominal {:.1} % ({count} knots)",
            100.0 * share,
            100.0 * nominal
        );
        println!("{report}");
        // Measured: vision 19.4 %, fusion 21.9 %, P23 24.7 % against 19.9 %. IMU only, 44.4 %:
        // conservative, since the energy prior alone decides the shape between the knots and,
        // as a probability, it is far broader than real rods are smooth.
        if tangents == "all" && positions == "none" {
            assert!(share >= nominal, "{report}");
        } else {
            assert!((share - nominal).abs() <= 0.10, "{report}");
        }
    }
}

/// Squared Mahalanobis distance of `e` under `cov` on its range, and the range's dimension.
fn mahalanobis(cov: &Matrix3<f64>, e: &Vector3<f64>) -> (f64, usize) {
    let eigen = cov.symmetric_eigen();
    let floor = 1e-9 * eigen.eigenvalues.amax();
    let mut d2 = 0.0;
    let mut dim = 0;
    for (i, &value) in eigen.eigenvalues.iter().enumerate() {
        if value > floor {
            d2 += eigen.eigenvectors.column(i).dot(e).powi(2) / value;
            dim += 1;
        }
    }
    (d2, dim)
}

/// `m` with other nominal segment lengths.
fn with_lengths(m: &phshape::Measurements, lengths: Vec<f64>) -> phshape::Measurements {
    let mut out = phshape::Measurements::new(lengths)
        .and_then(|out| out.with_base_position(m.base_position_mm()))
        .unwrap();
    for k in 0..m.num_knots() {
        if let Some(p) = m.position_mm(k) {
            out = out.with_position(k, p).unwrap();
        }
        if let Some(t) = m.tangent(k) {
            out = out.with_tangent(k, t).unwrap();
        }
    }
    out
}

/// Segments 3 % longer than their nominal lengths (a stretched soft segment), seen by every
/// marker and IMU with the paper's marker noise: hard lengths cannot reach the markers, while
/// extensible segments (a length sigma of 3 % of the mean segment) follow them and return
/// lengths close to the true ones.
#[test]
fn extensible_segments_recover_stretched_lengths() {
    let noise = SensorNoise::uniform(1.0, 1.0);
    let (mut hard_sum, mut soft_sum, mut nominal_gap, mut estimated_gap) = (0.0, 0.0, 0.0, 0.0);
    let mut rng = StdRng::seed_from_u64(5);
    let poses = common::elastica_pose_files();
    for pose in &poses {
        let truth = measurements(pose, &Settings::parse("all", "all")).unwrap();
        let nominal: Vec<f64> = pose.segment_lengths.iter().map(|l| l / 1.03).collect();
        let noisy = with_lengths(&perturbed(&truth, &noise, &mut rng), nominal.clone());
        let mean = nominal.iter().sum::<f64>() / nominal.len() as f64;
        let model = noise.matched_model();
        let hard = reconstruct(&noisy, &matched(&noise)).unwrap();
        let soft_options = ReconstructOptions {
            estimator: Estimator::NoiseAware(phshape::NoiseModel {
                sigma_length_mm: Some(0.03 * mean),
                ..model
            }),
            ..matched(&noise)
        };
        let soft = reconstruct(&noisy, &soft_options).unwrap();
        assert_eq!(soft.report.status, Status::Converged, "{}", soft.report);
        let (hard_rms, soft_rms) = (
            common::rms_mm(pose, &hard.spline),
            common::rms_mm(pose, &soft.spline),
        );
        hard_sum += hard_rms;
        soft_sum += soft_rms;
        for ((true_l, nominal_l), estimated) in pose
            .segment_lengths
            .iter()
            .zip(&nominal)
            .zip(&soft.report.segment_lengths_mm)
        {
            nominal_gap += (true_l - nominal_l).abs();
            estimated_gap += (true_l - estimated).abs();
        }
        println!(
            "{}: hard {hard_rms:.2} mm, extensible {soft_rms:.2} mm, lengths {:?} (true {:?})",
            pose.name.as_deref().unwrap(),
            soft.report.segment_lengths_mm,
            pose.segment_lengths
        );
    }
    let n = poses.len() as f64;
    println!(
        "mean RMS: hard {:.2} mm, extensible {:.2} mm; length error {:.2} -> {:.2} mm summed",
        hard_sum / n,
        soft_sum / n,
        nominal_gap,
        estimated_gap
    );
    // Measured: mean RMS 3.19 mm with hard lengths, 0.75 mm extensible; the summed length
    // error falls from 122 to 17 mm.
    assert!(soft_sum < 0.5 * hard_sum);
    assert!(estimated_gap < 0.3 * nominal_gap);
}

/// The elastic prior `integral kappa^2 ds` (an option, not the default: docs/noise-aware.md)
/// reconstructs exact vision and fusion data of a planar and a spatial pose.
#[test]
fn the_elastic_energy_prior_reconstructs_exact_data() {
    let options = ReconstructOptions {
        estimator: Estimator::NoiseAware(phshape::NoiseModel {
            energy: phshape::Energy::Elastic,
            energy_weight: 10.0,
            ..phshape::NoiseModel::default()
        }),
        ..ReconstructOptions::default()
    };
    for pose in common::elastica_pose_files()
        .iter()
        .filter(|p| matches!(p.name.as_deref(), Some("planar_c_pos" | "spatial_helix")))
    {
        for (positions, tangents) in [("all", "none"), ("all", "all")] {
            let m = measurements(pose, &Settings::parse(positions, tangents)).unwrap();
            let shape = reconstruct(&m, &options).unwrap();
            assert_eq!(shape.report.status, Status::Converged, "{}", shape.report);
            let rms = common::rms_mm(pose, &shape.spline);
            assert!(rms < 2.0, "{positions}/{tangents}: RMS {rms:.2} mm");
        }
    }
}
