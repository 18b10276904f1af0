//! Robustness and occlusion studies: seeded determinism across thread counts, zero noise,
//! and consistency with plain reconstructions.

use nalgebra::Vector3;
use phshape::study::noise::SensorNoise;
use phshape::study::{occlusion_cases, occlusion_study, robustness_study, RobustnessConfig};
use phshape::{reconstruct, shape_errors, Measurements, ReconstructOptions, Status};

const RADIUS: f64 = 400.0;

fn arc(s: f64) -> Vector3<f64> {
    Vector3::new(
        RADIUS * (s / RADIUS).sin(),
        RADIUS * (1.0 - (s / RADIUS).cos()),
        0.0,
    )
}

fn arc_tangent(s: f64) -> Vector3<f64> {
    Vector3::new((s / RADIUS).cos(), (s / RADIUS).sin(), 0.0)
}

fn truth() -> Vec<(f64, Vector3<f64>)> {
    (0..=525).map(|i| (i as f64, arc(i as f64))).collect()
}

fn measured(markers: bool, imus: bool) -> Measurements {
    let mut m = Measurements::new(vec![175.0; 3]).unwrap();
    for k in 0..4 {
        let s = 175.0 * k as f64;
        if markers {
            m = m.with_position(k, arc(s)).unwrap();
        }
        if imus {
            m = m.with_tangent(k, arc_tangent(s)).unwrap();
        }
    }
    m
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

#[test]
fn results_do_not_depend_on_the_number_of_threads() {
    let config = RobustnessConfig {
        samples: 24,
        seed: 7,
        ..RobustnessConfig::default()
    };
    for m in [measured(true, false), measured(false, true)] {
        let truth = truth();
        let one = in_pool(1, || robustness_study(&m, Some(&truth), &config).unwrap());
        let two = in_pool(2, || robustness_study(&m, Some(&truth), &config).unwrap());
        assert_eq!(one, two);
        assert_eq!(one.failed, 0);
        assert!(
            one.deviation.unwrap().max_end_knot_mm > 0.1,
            "noise must move the tip"
        );
        let other_seed = robustness_study(
            &m,
            Some(&truth),
            &RobustnessConfig {
                seed: 8,
                ..config.clone()
            },
        )
        .unwrap();
        assert_ne!(one.trials, other_seed.trials);
    }
}

#[test]
fn zero_noise_gives_zero_deviation() {
    let config = RobustnessConfig {
        noise: SensorNoise::uniform(0.0, 0.0),
        samples: 5,
        ..RobustnessConfig::default()
    };
    let run = robustness_study(&measured(true, true), Some(&truth()), &config).unwrap();
    let d = run.deviation.unwrap();
    assert!(d.max_end_knot_mm < 1e-9 && d.max_rms_mm < 1e-9, "{d:?}");
    let e = run.error.unwrap();
    assert!((e.max_rms_mm - run.baseline_error.unwrap().rms_mm).abs() < 1e-9);
}

#[test]
fn the_paper_cases_are_rows_of_the_occlusion_study() {
    let labels: Vec<String> = occlusion_cases(4).into_iter().map(|c| c.label).collect();
    for label in [
        "IMU only",
        "vision only",
        "P12",
        "P23",
        "P34",
        "P123",
        "P234",
        "P1234",
    ] {
        assert!(labels.contains(&label.to_string()), "{label} in {labels:?}");
    }
    assert_eq!(
        labels.len(),
        2 + 11,
        "every subset of at least two of four markers"
    );
    assert!(occlusion_cases(11).iter().any(|c| c.label == "P1,10"));
}

#[test]
fn occlusion_vision_only_equals_the_position_only_reconstruction() {
    let truth = truth();
    let tip = arc(525.0);
    let options = ReconstructOptions::default();
    let rows = occlusion_study(&measured(true, true), &truth, tip, &options, 11);
    let vision = rows.iter().find(|r| r.case.label == "vision only").unwrap();
    let direct = reconstruct(&measured(true, false), &options).unwrap();
    assert_eq!(direct.report.status, Status::Converged);
    let expected = shape_errors(&direct.spline, &truth, tip).unwrap();
    assert_eq!(vision.error.unwrap(), expected);
    let imu = rows.iter().find(|r| r.case.label == "IMU only").unwrap();
    let direct = reconstruct(&measured(false, true), &options).unwrap();
    assert_eq!(
        imu.error.unwrap(),
        shape_errors(&direct.spline, &truth, tip).unwrap()
    );
    assert!(rows.iter().all(|r| r.status == Some(Status::Converged)));
}
