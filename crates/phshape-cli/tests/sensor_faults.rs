//! The outlier test of the noise-aware estimate on the public PyElastica shapes, fusion of
//! every sensor under the paper's noise (markers uniform in +-3 mm per coordinate, IMUs
//! tilted by up to 2.5 degrees) with matched sigmas: a planted faulty IMU (30 degrees off)
//! or marker (50 mm off) is named, clean data raise no alarm. The per-pose table is
//! `cargo run --release -p phshape-cli --example outlier_study` (docs/noise-aware.md).

mod common;

use nalgebra::Vector3;
use phshape::study::{fault_study, FaultConfig, FaultTally};
use phshape::{reconstruct, Estimator, OutlierPolicy, ReconstructOptions};
use phshape_cli::commands::reconstruct::{measurements, Settings};

#[test]
fn planted_faults_are_named_and_clean_data_raise_no_alarm() {
    let mut config = FaultConfig::default();
    config.options = ReconstructOptions {
        estimator: Estimator::NoiseAware(config.noise.matched_model()),
        outliers: OutlierPolicy::Reject { significance: 1e-3 },
        ..ReconstructOptions::default()
    };
    let tallies: Vec<FaultTally> = common::elastica_pose_files()
        .iter()
        .map(|pose| {
            let clean = measurements(pose, &Settings::parse("all", "all")).unwrap();
            fault_study(&clean, &config).unwrap()
        })
        .collect();
    let all = FaultTally::sum(&tallies);
    assert_eq!(all.trials, 320);
    assert_eq!((all.imu_trials, all.marker_trials), (320, 320));
    // Measured: one alarm in 320 clean trials; the faulty IMU named in 95.3 %, the marker in
    // 99.1 % (the misses: mostly a tip or base IMU, which markers barely check, taken for a
    // neighbouring sensor).
    let pct = |share: f64| 100.0 * share;
    assert!(
        all.false_alarm_rate() <= 0.05,
        "false alarms in {:.1} % of clean trials",
        pct(all.false_alarm_rate())
    );
    assert!(
        all.imu_detection_rate() >= 0.95,
        "faulty IMU named in {:.1} %",
        pct(all.imu_detection_rate())
    );
    assert!(
        all.marker_detection_rate() >= 0.95,
        "bad marker named in {:.1} %",
        pct(all.marker_detection_rate())
    );
}

#[test]
fn a_flag_only_test_names_the_sensor_and_keeps_the_estimate() {
    let pose = &common::elastica_pose_files()[1];
    let clean = measurements(pose, &Settings::parse("all", "all")).unwrap();
    let faulty =
        phshape::study::with_moved_marker(&clean, 2, Vector3::new(0.0, 50.0, 0.0)).unwrap();
    let shape = reconstruct(&faulty, &ReconstructOptions::default()).unwrap();
    let outliers: Vec<String> = shape
        .report
        .outliers()
        .map(|c| c.sensor.to_string())
        .collect();
    assert!(
        outliers.contains(&"marker at knot 3".to_string()),
        "{outliers:?}"
    );
    assert!(
        shape.report.sensors.iter().all(|c| !c.rejected),
        "flagging rejects nothing"
    );
}
