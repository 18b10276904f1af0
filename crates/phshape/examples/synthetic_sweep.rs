//! Robustness sweep on synthetic backbones (see `tests/support/synthetic.rs`): N from 1 to 10
//! segments of unequal lengths, planar and spatial, vision, IMU, fusion and random occlusion,
//! with and without noise, both estimators. Prints the share of converged solves and the RMS
//! error distribution in % of the length.
//!
//! ```text
//! cargo run --release -p phshape --example synthetic_sweep [SHAPES]
//! ```

#[path = "../tests/support/synthetic.rs"]
mod synthetic;

use phshape::{reconstruct, shape_errors, Estimator, ReconstructOptions, Status};
use rand::SeedableRng;
use synthetic::Backbone;

fn main() {
    let shapes: usize = std::env::args().nth(1).map_or(72, |s| s.parse().unwrap());
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let mut totals = std::collections::BTreeMap::<String, (usize, usize, Vec<f64>)>::new();
    for shape in 0..shapes {
        let n = [1, 2, 3, 3, 4, 5, 6, 8, 10][shape % 9];
        let backbone = Backbone::random(n, shape % 2 == 0, &mut rng);
        let truth = backbone.truth();
        let tip = backbone.at(backbone.total()).1;
        for case in backbone.cases(&mut rng) {
            let (label, noisy, m) = (case.label, case.noisy, case.measurements);
            for (estimator_name, estimator) in [
                ("noise_aware", Estimator::default()),
                ("exact", Estimator::Exact),
            ] {
                let key = format!(
                    "{label} {} {estimator_name} {}",
                    if noisy { "noisy" } else { "clean" },
                    if n < 3 { "N<3" } else { "N>=3" }
                );
                let entry = totals.entry(key).or_default();
                entry.0 += 1;
                let options = ReconstructOptions {
                    estimator,
                    ..ReconstructOptions::default()
                };
                if let Ok(r) = reconstruct(&m, &options) {
                    if r.report.status == Status::Converged {
                        entry.1 += 1;
                        let e = shape_errors(&r.spline, &truth, tip).unwrap();
                        entry.2.push(100.0 * e.rms_mm / backbone.total());
                    }
                }
            }
        }
    }
    println!(
        "| case | data | estimator | segments | converged | median RMS % | p90 RMS % | max RMS % |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (key, (runs, ok, mut rms)) in totals {
        rms.sort_by(f64::total_cmp);
        let q = |f: f64| {
            rms.get(((rms.len() as f64 - 1.0) * f).round() as usize)
                .map_or("-".to_string(), |v| format!("{v:.2}"))
        };
        let parts: Vec<&str> = key.split_whitespace().collect();
        println!(
            "| {} | {} | {} | {} | {ok}/{runs} | {} | {} | {} |",
            parts[0],
            parts[1],
            parts[2],
            parts[3],
            q(0.5),
            q(0.9),
            q(1.0)
        );
    }
}
