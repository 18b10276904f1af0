//! Reconstruction of every public PyElastica shape through the pose-file path, against its
//! ground truth.

mod common;

use phshape::{reconstruct, shape_errors, Error, Estimator, ReconstructOptions, Status};
use phshape_cli::commands::reconstruct::{measurements, Settings};
use phshape_cli::pose::{interpolate, PoseFile};
use phshape_cli::spec::KnotSpec;

fn exact() -> ReconstructOptions {
    ReconstructOptions {
        estimator: Estimator::Exact,
        ..ReconstructOptions::default()
    }
}

fn settings(positions: &str, tangents: &str) -> Settings {
    Settings::parse(positions, tangents)
}

struct Case {
    pose: PoseFile,
    name: String,
}

fn poses() -> Vec<Case> {
    common::elastica_poses()
        .into_iter()
        .map(|path| {
            let pose = PoseFile::parse(&std::fs::read_to_string(&path).unwrap()).unwrap();
            Case {
                name: pose.name.clone().unwrap(),
                pose,
            }
        })
        .collect()
}

/// RMS error against the dense centerline, % of the length.
fn rms_pct(case: &Case, spline: &phshape::PhSpline) -> f64 {
    let truth = case.pose.ground_truth().unwrap().unwrap();
    let total: f64 = case.pose.segment_lengths.iter().sum();
    let e = shape_errors(spline, &truth, interpolate(&truth, total)).unwrap();
    100.0 * e.rms_mm / total
}

/// Accuracy bound, % of the backbone length, for every converged reconstruction of a public
/// shape. Measured: at most 0.41 % (planar_s_pos_neg from IMUs alone, 2.1 mm of 525 mm): the
/// model error of three quintic segments against a rod whose curvature jumps where a couple is
/// applied. The paper's vision-only RMS on its own robot was 0.21-1.39 %.
const RMS_BOUND_PCT: f64 = 0.5;

/// The same for converged exact fusion: measured at most 0.82 % (planar_s_pos_neg, P24 with
/// every tangent). Exact fusion over-fits (the paper's Table III shows fusion worse than IMU
/// alone too), which the noise-aware estimator is to fix.
const FUSION_RMS_BOUND_PCT: f64 = 1.0;

#[test]
fn position_only_meets_every_knot_and_length() {
    for case in poses() {
        let m = measurements(&case.pose, &settings("all", "none")).unwrap();
        let result = reconstruct(&m, &exact());
        if case.name == "planar_s_neg_pos" {
            // Segment 2 of this pose is stretched by 0.9 um (axial strain 5e-6): no curve of
            // the nominal length joins its knots.
            let err = result.unwrap_err();
            assert!(
                matches!(
                    err,
                    Error::ChordTooLong {
                        from_knot: 1,
                        to_knot: 2,
                        ..
                    }
                ),
                "{err}"
            );
            continue;
        }
        let shape = result.unwrap();
        if case.pose.segment_lengths.len() > 4 {
            // Six segments: the exact problem's solutions lie on branches far from the smooth
            // start (method note 3.6); a solution is not always found. It must say so.
            if shape.report.status != Status::Converged {
                assert!(!shape.report.message.is_empty());
                continue;
            }
        }
        assert_eq!(
            shape.report.status,
            Status::Converged,
            "{}: {}",
            case.name,
            shape.report
        );
        for k in 0..m.num_knots() {
            let error = (shape.spline.knot_position_mm(k) - m.position_mm(k).unwrap()).norm();
            assert!(error < 1e-8, "{} knot {}: {error:e} mm", case.name, k + 1);
        }
        assert!(
            shape.report.max_constraint_residual_mm < 1e-8,
            "{}",
            shape.report
        );
        let rms = rms_pct(&case, &shape.spline);
        assert!(rms < RMS_BOUND_PCT, "{}: RMS {rms:.3} %", case.name);
    }
}

#[test]
fn tangent_only_meets_every_tangent_and_length() {
    for case in poses() {
        let m = measurements(&case.pose, &settings("none", "all")).unwrap();
        let shape = reconstruct(&m, &exact()).unwrap();
        assert_eq!(
            shape.report.status,
            Status::Converged,
            "{}: {}",
            case.name,
            shape.report
        );
        for k in 0..m.num_knots() {
            let measured = m.tangent(k).unwrap();
            let angle = shape.spline.knot_tangent(k).cross(&measured).norm().asin();
            assert!(angle < 1e-8, "{} knot {}: {angle:e} rad", case.name, k + 1);
        }
        for (l, target) in shape
            .spline
            .segment_lengths_mm()
            .iter()
            .zip(m.segment_lengths_mm())
        {
            assert!((l - target).abs() < 1e-8);
        }
        let rms = rms_pct(&case, &shape.spline);
        assert!(rms < RMS_BOUND_PCT, "{}: RMS {rms:.3} %", case.name);
    }
}

#[test]
fn fusion_converges_or_says_why_not() {
    let subsets = ["all", "1,2", "2,3", "3,4", "1,2,3", "2,3,4", "1,4", "2,4"];
    for case in poses() {
        for subset in subsets {
            let Ok(m) = measurements(&case.pose, &settings(subset, "all")) else {
                continue;
            };
            match reconstruct(&m, &exact()) {
                Err(Error::ChordTooLong { .. }) => assert_eq!(case.name, "planar_s_neg_pos"),
                Err(e) => panic!("{} P{subset}: {e}", case.name),
                Ok(shape) => {
                    let r = &shape.report;
                    match r.status {
                        Status::Converged => {
                            assert!(
                                r.max_constraint_residual_mm < 1e-8,
                                "{} P{subset}: {r}",
                                case.name
                            );
                            assert!(
                                r.max_tangent_residual_deg < 1e-6,
                                "{} P{subset}: {r}",
                                case.name
                            );
                            let rms = rms_pct(&case, &shape.spline);
                            assert!(
                                rms < FUSION_RMS_BOUND_PCT,
                                "{} P{subset}: RMS {rms:.3} %",
                                case.name
                            );
                        }
                        _ => assert!(!r.message.is_empty(), "{} P{subset}: {r}", case.name),
                    }
                }
            }
        }
    }
}

#[test]
fn knot_specs_select_measurements() {
    let case = &poses()[0];
    let m = measurements(&case.pose, &settings("1,2,4", "none")).unwrap();
    assert_eq!(m.seen_knots().collect::<Vec<_>>(), vec![0, 1, 3]);
    assert_eq!(m.tangent_knots().count(), 0);
    let m = measurements(&case.pose, &settings("2,3", "1")).unwrap();
    assert_eq!(m.seen_knots().collect::<Vec<_>>(), vec![1, 2]);
    assert_eq!(m.tangent_knots().collect::<Vec<_>>(), vec![0]);
    let err = measurements(
        &case.pose,
        &Settings {
            positions: KnotSpec::List(vec![9]),
            ..settings("all", "all")
        },
    )
    .unwrap_err();
    assert!(err.to_string().contains("knot 9 does not exist"), "{err}");
}
