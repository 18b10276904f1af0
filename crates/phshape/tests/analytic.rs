//! Reconstruction of curves known in closed form: straight rods, circular arcs, S curves;
//! rotation and gauge invariance; every invalid input gives its typed error.

use nalgebra::{Complex, Rotation3, Unit, Vector3};
use phshape::constraints::bending_energy;
use phshape::layout::{Layout, Mode};
use phshape::{
    reconstruct, Error, Estimator, Measurements, ModeChoice, NoiseModel, PhSpline,
    ReconstructOptions, Status,
};

/// Exact constraints: these tests check that every measurement is met to tolerance.
fn options(mode: ModeChoice) -> ReconstructOptions {
    ReconstructOptions {
        mode,
        estimator: Estimator::Exact,
        ..ReconstructOptions::default()
    }
}

/// Position-only measurements of `curve` (arc length -> point) at `n` equal segments.
fn sampled(curve: impl Fn(f64) -> Vector3<f64>, length: f64, n: usize) -> Measurements {
    let l = length / n as f64;
    let mut m = Measurements::new(vec![l; n]).unwrap();
    for k in 0..=n {
        m = m.with_position(k, curve(k as f64 * l)).unwrap();
    }
    m
}

fn assert_meets_positions_and_lengths(
    m: &Measurements,
    mode: ModeChoice,
    tolerance_mm: f64,
) -> PhSpline {
    let shape = reconstruct(m, &options(mode)).unwrap();
    assert_eq!(shape.report.status, Status::Converged, "{}", shape.report);
    for k in 0..m.num_knots() {
        let error = (shape.spline.knot_position_mm(k) - m.position_mm(k).unwrap()).norm();
        assert!(
            error < tolerance_mm,
            "knot {k}: {error} mm; {}",
            shape.report
        );
    }
    for (i, (l, target)) in shape
        .spline
        .segment_lengths_mm()
        .iter()
        .zip(m.segment_lengths_mm())
        .enumerate()
    {
        assert!(
            (l - target).abs() < tolerance_mm,
            "segment {i}: {l} vs {target}"
        );
    }
    assert!(shape.report.max_constraint_residual_mm < tolerance_mm);
    shape.spline
}

#[test]
fn a_straight_rod_comes_back_exactly_in_any_direction() {
    let directions = [
        Vector3::x(),
        -Vector3::x(),
        Vector3::y(),
        Vector3::new(1.0, -2.0, 0.5).normalize(),
        Vector3::new(-1.0, 0.0, 1e-9).normalize(),
    ];
    for direction in directions {
        for mode in [ModeChoice::Auto, ModeChoice::Spatial] {
            let m = sampled(|s| direction * s, 525.0, 3);
            let spline = assert_meets_positions_and_lengths(&m, mode, 1e-9);
            for p in spline.sample_uniform(51) {
                let off_line = (p.position_mm - direction * p.arc_length_mm).norm();
                assert!(off_line < 1e-9, "{direction:?}: {off_line} mm off the line");
                assert!((p.tangent - direction).norm() < 1e-9);
                assert!(p.position_mm.iter().all(|v| v.is_finite()));
            }
        }
    }
}

#[test]
fn a_straight_rod_from_tangents_alone_is_exact() {
    let m = Measurements::new(vec![175.0; 3])
        .unwrap()
        .with_tangent(0, Vector3::x())
        .unwrap()
        .with_tangent(1, Vector3::x())
        .unwrap()
        .with_tangent(2, Vector3::x())
        .unwrap()
        .with_tangent(3, Vector3::x())
        .unwrap();
    let shape = reconstruct(&m, &options(ModeChoice::Auto)).unwrap();
    assert_eq!(shape.report.status, Status::Converged);
    assert!((shape.spline.knot_position_mm(3) - Vector3::new(525.0, 0.0, 0.0)).norm() < 1e-9);
}

fn arc(radius: f64, sign: f64) -> impl Fn(f64) -> Vector3<f64> {
    move |s| {
        Vector3::new(
            radius * (s / radius).sin(),
            sign * radius * (1.0 - (s / radius).cos()),
            0.0,
        )
    }
}

#[test]
fn circular_arcs_meet_knots_and_lengths() {
    for (radius, n) in [(400.0, 3), (250.0, 3), (1000.0, 2), (300.0, 4)] {
        for sign in [1.0, -1.0] {
            let m = sampled(arc(radius, sign), 525.0, n);
            let spline = assert_meets_positions_and_lengths(&m, ModeChoice::Auto, 1e-8);
            // A quintic PH spline is not a circle, but close to one between the knots.
            for p in spline.sample_uniform(101) {
                let distance = (p.position_mm - Vector3::new(0.0, sign * radius, 0.0)).norm();
                assert!(
                    (distance - radius).abs() < 0.01 * radius,
                    "r = {radius}: {distance}"
                );
            }
        }
    }
}

#[test]
fn an_s_curve_meets_knots_and_lengths() {
    // Two arcs of opposite curvature joined with a common tangent at s = 262.5 mm.
    let radius = 500.0;
    let first = arc(radius, 1.0);
    let half = 262.5;
    let joint = first(half);
    let angle = half / radius;
    let s_curve = move |s: f64| {
        if s <= half {
            first(s)
        } else {
            let (c, d) = (angle.cos(), angle.sin());
            let local = arc(radius, -1.0)(s - half);
            joint + Vector3::new(c * local.x - d * local.y, d * local.x + c * local.y, 0.0)
        }
    };
    for n in [2, 3] {
        let m = sampled(&s_curve, 525.0, n);
        assert_meets_positions_and_lengths(&m, ModeChoice::Auto, 1e-8);
    }
}

#[test]
fn planar_data_in_the_spatial_mode_gives_a_planar_shape() {
    let m = sampled(arc(400.0, 1.0), 525.0, 3);
    let spline = assert_meets_positions_and_lengths(&m, ModeChoice::Spatial, 1e-8);
    for p in spline.sample_uniform(101) {
        assert!(p.position_mm.z.abs() < 1e-8, "z = {}", p.position_mm.z);
    }
    let planar = reconstruct(&m, &options(ModeChoice::Planar)).unwrap();
    for (a, b) in spline
        .sample_uniform(21)
        .iter()
        .zip(planar.spline.sample_uniform(21))
    {
        assert!((a.position_mm - b.position_mm).norm() < 1e-7);
    }
}

#[test]
fn a_rigid_rotation_of_the_data_rotates_the_reconstruction() {
    let helix = |s: f64| {
        let (r, c) = (150.0f64, 120.0f64);
        let k = 1.0 / (r * r + c * c).sqrt();
        Vector3::new(c * k * s, r * (k * s).sin(), r * (1.0 - (k * s).cos()))
    };
    let tangent = |s: f64| (helix(s + 1e-4) - helix(s - 1e-4)).normalize();
    let rotation =
        Rotation3::from_axis_angle(&Unit::new_normalize(Vector3::new(0.3, -1.0, 0.4)), 0.9);
    let n = 3;
    let l = 175.0;
    for use_positions in [true, false] {
        let build = |transform: &dyn Fn(Vector3<f64>) -> Vector3<f64>| {
            let mut m = Measurements::new(vec![l; n]).unwrap();
            for k in 0..=n {
                let s = k as f64 * l;
                m = if use_positions {
                    m.with_position(k, transform(helix(s))).unwrap()
                } else {
                    m.with_tangent(k, transform(tangent(s))).unwrap()
                };
            }
            m
        };
        let original = reconstruct(&build(&|v| v), &options(ModeChoice::Spatial)).unwrap();
        let rotated =
            reconstruct(&build(&|v| rotation * v), &options(ModeChoice::Spatial)).unwrap();
        assert_eq!(
            original.report.status,
            Status::Converged,
            "{}",
            original.report
        );
        assert_eq!(
            rotated.report.status,
            Status::Converged,
            "{}",
            rotated.report
        );
        for (a, b) in original
            .spline
            .sample_uniform(41)
            .iter()
            .zip(rotated.spline.sample_uniform(41))
        {
            assert!(
                (rotation * a.position_mm - b.position_mm).norm() < 1e-6,
                "positions {use_positions}"
            );
        }
        assert!(
            (original.report.cost - rotated.report.cost).abs()
                < 1e-6 * original.report.cost.max(1.0)
        );
    }
}

#[test]
fn a_common_phase_of_all_coefficients_changes_neither_curve_nor_cost() {
    let a: Vec<Complex<f64>> = (0..6)
        .map(|k| Complex::new(3.0 + k as f64 * 0.1, 0.5 - k as f64 * 0.3))
        .collect();
    let b: Vec<Complex<f64>> = (0..6).map(|k| Complex::new(-0.4 * k as f64, 1.0)).collect();
    let layout = Layout {
        mode: Mode::Spatial,
        num_segments: 4,
    };
    let x = |a: &[Complex<f64>], b: &[Complex<f64>]| {
        let mut x = vec![0.0; layout.num_variables()];
        for k in 0..6 {
            layout.set_coefficient(&mut x, k, a[k], b[k]);
        }
        x
    };
    let cost = |x: &[f64]| {
        (1..=4)
            .map(|i| bending_energy(layout, i).value(x))
            .sum::<f64>()
    };
    let original = PhSpline::from_coefficients(a.clone(), b.clone(), Vector3::zeros());
    for phi in [0.3, 2.0, -1.1] {
        let phase = Complex::from_polar(1.0, phi);
        let ra: Vec<_> = a.iter().map(|z| z * phase).collect();
        let rb: Vec<_> = b.iter().map(|z| z * phase).collect();
        let rotated = PhSpline::from_coefficients(ra.clone(), rb.clone(), Vector3::zeros());
        for (p, q) in original
            .sample_uniform(33)
            .iter()
            .zip(rotated.sample_uniform(33))
        {
            assert!((p.position_mm - q.position_mm).norm() < 1e-10);
        }
        assert!((cost(&x(&a, &b)) - cost(&x(&ra, &rb))).abs() < 1e-10);
    }
}

#[test]
fn invalid_input_gives_typed_errors_naming_the_place() {
    assert!(matches!(
        Measurements::new(vec![175.0, -1.0]),
        Err(Error::InvalidSegmentLength { segment: 1, .. })
    ));
    assert!(matches!(
        Measurements::new(vec![f64::NAN]),
        Err(Error::InvalidSegmentLength { segment: 0, .. })
    ));
    let m = Measurements::new(vec![100.0, 100.0]).unwrap();
    assert!(matches!(
        m.clone().with_tangent(5, Vector3::x()),
        Err(Error::KnotOutOfRange {
            knot: 5,
            num_knots: 3
        })
    ));
    assert!(matches!(
        m.clone().with_tangent(1, Vector3::zeros()),
        Err(Error::ZeroTangent { knot: 1, .. })
    ));
    assert!(matches!(
        m.clone()
            .with_position(2, Vector3::new(0.0, f64::INFINITY, 0.0)),
        Err(Error::NonFinitePosition { knot: 2, .. })
    ));
    assert!(matches!(
        Measurements::from_knots(vec![100.0], &[None, None], &[None]),
        Err(Error::CountMismatch {
            what: "tangents",
            expected: 2,
            found: 1
        })
    ));
    // A chord longer than its segment, in exact mode: the segment is named.
    let too_long = m
        .clone()
        .with_position(0, Vector3::zeros())
        .unwrap()
        .with_position(1, Vector3::new(100.0, 0.0, 0.0))
        .unwrap()
        .with_position(2, Vector3::new(200.5, 0.0, 0.0))
        .unwrap();
    let err = reconstruct(&too_long, &options(ModeChoice::Auto)).unwrap_err();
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
    assert!(err.to_string().starts_with("segment 2:"), "{err}");
    // Across unseen knots the run of segments is named.
    let gap = m
        .with_position(0, Vector3::zeros())
        .unwrap()
        .with_position(2, Vector3::new(201.0, 0.0, 0.0))
        .unwrap();
    let err = reconstruct(&gap, &options(ModeChoice::Auto)).unwrap_err();
    assert!(err.to_string().starts_with("segments 1 to 2:"), "{err}");
    // Non-planar data in the forced planar mode.
    let bent = Measurements::new(vec![100.0])
        .unwrap()
        .with_tangent(1, Vector3::new(1.0, 0.0, 0.2))
        .unwrap();
    assert!(matches!(
        reconstruct(&bent, &options(ModeChoice::Planar)),
        Err(Error::NotPlanar {
            knot: 1,
            what: "tangent",
            ..
        })
    ));
}

#[test]
fn a_noise_model_that_cannot_weigh_is_rejected_by_name() {
    let m = sampled(arc(300.0, 1.0), 300.0, 3);
    let with = |noise: NoiseModel| ReconstructOptions {
        estimator: Estimator::NoiseAware(noise),
        ..ReconstructOptions::default()
    };
    type Spoil = fn(&mut NoiseModel);
    let bad: [(&str, Spoil); 6] = [
        ("sigma_position_mm", |n| n.sigma_position_mm = 0.0),
        ("sigma_tangent_deg", |n| n.sigma_tangent_deg = f64::NAN),
        ("energy_weight", |n| n.energy_weight = -1.0),
        ("sigma_length_mm", |n| {
            n.sigma_length_mm = Some(f64::INFINITY)
        }),
        ("twist_weight", |n| n.twist_weight = -0.5),
        ("twist_weight", |n| n.twist_weight = f64::NAN),
    ];
    for (field, spoil) in bad {
        let mut noise = NoiseModel::default();
        spoil(&mut noise);
        let err = reconstruct(&m, &with(noise)).unwrap_err();
        assert!(
            matches!(err, Error::InvalidNoiseModel { what, .. } if what == field),
            "{field}: {err}"
        );
        assert!(err.to_string().contains(field), "{err}");
        assert!(phshape::Tracker::new(&m, &with(noise)).is_err(), "{field}");
    }
    // No twist prior at all is a valid choice.
    let untwisted = NoiseModel {
        twist_weight: 0.0,
        ..NoiseModel::default()
    };
    assert_eq!(
        reconstruct(&m, &with(untwisted)).unwrap().report.status,
        Status::Converged
    );
}

#[test]
fn lengths_alone_give_a_converged_straight_rod() {
    let m = Measurements::new(vec![50.0, 70.0]).unwrap();
    let shape = reconstruct(&m, &options(ModeChoice::Auto)).unwrap();
    assert_eq!(shape.report.status, Status::Converged, "{}", shape.report);
    assert!((shape.spline.total_length_mm() - 120.0).abs() < 1e-9);
    assert!(shape.report.cost < 1e-12);
}

#[test]
fn one_marker_past_the_anchor_informs_the_noise_aware_estimate() {
    // A quarter-circle arc; only the tip marker is seen, no IMUs.
    let radius = 2.0 * 525.0 / std::f64::consts::PI;
    let tip = arc(radius, 1.0)(525.0);
    let m = Measurements::new(vec![175.0; 3])
        .unwrap()
        .with_position(3, tip)
        .unwrap();
    let shape = reconstruct(&m, &ReconstructOptions::default()).unwrap();
    assert_eq!(shape.report.status, Status::Converged, "{}", shape.report);
    assert!(
        (shape.spline.knot_position_mm(3) - tip).norm() < 1.0,
        "{}",
        shape.report
    );
    // Exact constraints need two seen knots: a lone marker leaves a straight rod.
    let exact = reconstruct(&m, &options(ModeChoice::Auto)).unwrap();
    assert!((exact.spline.knot_position_mm(3) - Vector3::new(525.0, 0.0, 0.0)).norm() < 1e-6);
}

#[test]
fn a_warm_start_tracks_a_moving_arc_in_fewer_iterations_on_the_same_branch() {
    use phshape::reconstruct_from;
    let options = ReconstructOptions::default();
    let mut previous: Option<PhSpline> = None;
    let (mut cold_iterations, mut warm_iterations) = (0, 0);
    // The arc opens by 2 mm of radius per frame (0.7 % of its curvature): a tracked motion.
    // (At 10 mm per frame a cold start, since it no longer takes a tangent-only seed solve,
    // needs as few iterations as the warm one: 4.)
    for frame in 0..20 {
        let radius = 300.0 + 2.0 * frame as f64;
        let m = sampled(arc(radius, 1.0), 525.0, 3);
        let cold = reconstruct(&m, &options).unwrap();
        cold_iterations += cold.report.iterations;
        let shape = match &previous {
            Some(p) => reconstruct_from(&m, &options, p).unwrap(),
            None => cold.clone(),
        };
        warm_iterations += shape.report.iterations;
        assert_eq!(shape.report.status, Status::Converged);
        // Same solution as the cold start, to within the solver's tolerance.
        for (a, b) in shape
            .spline
            .sample_uniform(11)
            .iter()
            .zip(cold.spline.sample_uniform(11))
        {
            assert!(
                (a.position_mm - b.position_mm).norm() < 1e-6,
                "frame {frame}"
            );
        }
        previous = Some(shape.spline);
    }
    assert!(
        warm_iterations < cold_iterations,
        "warm {warm_iterations} vs cold {cold_iterations}"
    );
    // An incompatible previous shape (another number of segments) is ignored.
    let other = reconstruct(&sampled(arc(300.0, 1.0), 525.0, 2), &options).unwrap();
    let m = sampled(arc(300.0, 1.0), 525.0, 3);
    assert_eq!(
        reconstruct_from(&m, &options, &other.spline)
            .unwrap()
            .report
            .status,
        Status::Converged
    );
}
