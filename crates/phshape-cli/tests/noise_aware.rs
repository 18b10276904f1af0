//! The default, noise-aware estimate on the public PyElastica shapes: it never fails, on
//! exact data and under seeded noise, and stays accurate.

mod common;

use phshape::study::noise::{perturbed, SensorNoise};
use phshape::{reconstruct, ReconstructOptions, Status};
use phshape_cli::commands::reconstruct::{measurements, Settings};
use phshape_cli::pose::PoseFile;
use rand::SeedableRng;

const CASES: [(&str, &str); 9] = [
    ("all", "none"),
    ("none", "all"),
    ("all", "all"),
    ("1,2", "all"),
    ("2,3", "all"),
    ("3,4", "all"),
    ("1,2,3", "all"),
    ("2,3,4", "all"),
    ("1,4", "all"),
];

fn for_each_case(mut f: impl FnMut(&str, &str, &phshape::Measurements, &PoseFile)) {
    for path in common::elastica_poses() {
        let pose = PoseFile::parse(&std::fs::read_to_string(&path).unwrap()).unwrap();
        for (positions, tangents) in CASES {
            let settings = Settings::parse(positions, tangents);
            let m = measurements(&pose, &settings).unwrap();
            f(positions, tangents, &m, &pose);
        }
    }
}

use common::rms_mm;

/// Measured on exact data: at most 3.9 mm (0.72 %, planar_s_pos_neg P12 with every tangent:
/// the prior's bias at the default weight 10, 2.8 mm at weight 1); fusion of every sensor at
/// most 0.3 mm.
const EXACT_DATA_RMS_BOUND_MM: f64 = 4.2;

#[test]
fn exact_data_always_converge_and_stay_accurate() {
    for_each_case(|positions, tangents, m, pose| {
        let shape = reconstruct(m, &ReconstructOptions::default()).unwrap();
        let name = pose.name.as_deref().unwrap();
        assert_eq!(
            shape.report.status,
            Status::Converged,
            "{name} {positions}/{tangents}: {}",
            shape.report
        );
        assert!(
            shape.report.max_constraint_residual_mm < 1e-8,
            "lengths are hard"
        );
        let rms = rms_mm(pose, &shape.spline);
        assert!(
            rms < EXACT_DATA_RMS_BOUND_MM,
            "{name} {positions}/{tangents}: RMS {rms:.2} mm"
        );
        if (positions, tangents) == ("all", "all") {
            assert!(rms < 0.5, "{name}: fusion of every sensor, RMS {rms:.2} mm");
        }
    });
}

/// Noise of the paper's robustness study: +-3 mm markers, tangents up to 5 degrees off.
/// Bounds from measurements: `phshape study robustness` on the planar poses (100 samples,
/// sigmas matched to the noise) found RMS errors against the truth of at most 7.6 mm for
/// vision only and 21 mm for IMU only (a 5 degree tilt at the base swings the tip); fusion of
/// every sensor stays below 3.5 mm in these trials, with the default sigmas.
#[test]
fn noisy_data_never_fail() {
    let noise = SensorNoise::uniform(3.0, 5.0);
    let mut rng = rand::rngs::StdRng::seed_from_u64(2026);
    for_each_case(|positions, tangents, m, pose| {
        let name = pose.name.as_deref().unwrap();
        for _ in 0..4 {
            let noisy = perturbed(m, &noise, &mut rng);
            let shape = reconstruct(&noisy, &ReconstructOptions::default()).unwrap();
            assert_eq!(
                shape.report.status,
                Status::Converged,
                "{name} {positions}/{tangents}: {}",
                shape.report
            );
            let rms = rms_mm(pose, &shape.spline);
            let bound = match (positions, tangents) {
                ("all", "none") => 8.0,
                ("all", "all") => 3.5,
                _ => 25.0,
            };
            assert!(
                rms < bound,
                "{name} {positions}/{tangents}: RMS {rms:.2} mm"
            );
        }
    });
}
