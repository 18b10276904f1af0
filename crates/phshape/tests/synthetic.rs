//! The default, noise-aware estimate on synthetic backbones of 3 to 10 unequal segments,
//! planar and spatial, with every sensor mix, exact and noisy: it always converges and stays
//! accurate. (`cargo run --release -p phshape --example synthetic_sweep` runs the full sweep.)

mod support;

use phshape::{reconstruct, shape_errors, ReconstructOptions, Status};
use rand::SeedableRng;
use support::synthetic::Backbone;

#[test]
fn the_noise_aware_estimate_never_fails_on_synthetic_backbones() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    for shape in 0..14 {
        let n = [3, 4, 5, 6, 8, 10, 3][shape % 7];
        let backbone = Backbone::random(n, shape % 2 == 0, &mut rng);
        let truth = backbone.truth();
        let tip = backbone.at(backbone.total()).1;
        for case in backbone.cases(&mut rng) {
            let (label, noisy, m) = (case.label, case.noisy, case.measurements);
            let r = reconstruct(&m, &ReconstructOptions::default()).unwrap();
            assert_eq!(
                r.report.status,
                Status::Converged,
                "shape {shape} N={n} {label} noisy={noisy}: {}",
                r.report
            );
            assert!(
                r.report.max_constraint_residual_mm < 1e-8,
                "lengths are hard: {}",
                r.report
            );
            let rms_pct =
                100.0 * shape_errors(&r.spline, &truth, tip).unwrap().rms_mm / backbone.total();
            // Measured over the 56 shapes of 3+ segments of the sweep
            // (`cargo run --release -p phshape --example synthetic_sweep`): vision at most
            // 0.7 % clean and 1.6 % noisy, fusion 0.3 % and 0.7 %, random occlusion 0.9 %
            // and 3.6 %, IMU only (no position information) 1.9 % and 3.1 %.
            let bound = match label {
                "vision" | "fusion" => 3.0,
                _ => 6.0,
            };
            assert!(
                rms_pct < bound,
                "shape {shape} N={n} {label} noisy={noisy}: RMS {rms_pct:.2} %"
            );
        }
    }
}
