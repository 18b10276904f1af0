use phshape_cli::commands::reconstruct::{measurements, Settings};
use phshape_cli::pose::{read_file, PoseFile};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let pose = PoseFile::parse(&read_file(args[1].as_ref()).unwrap()).unwrap();
    let settings = Settings {
        positions: args[2].parse().unwrap(),
        tangents: args[3].parse().unwrap(),
        samples: 2,
        exact: true,
        mode: phshape::ModeChoice::Auto,
    };
    let m = measurements(&pose, &settings).unwrap();
    let mut options = phshape::ReconstructOptions::default();
    options.solver.record_history = true;
    let r = phshape::reconstruct(&m, &options).unwrap();
    for (i, h) in r.report.history.iter().enumerate() {
        println!("{i:3} f={:.9e} viol={:.3e} opt={:.3e} rad={:.1e} nu={:.1e} |d|={:.2e} ratio={:.2e} acc={} soc={}", h.objective, h.violation, h.optimality, h.radius, h.penalty, h.step_norm, h.ratio, h.accepted, h.second_order_correction);
    }
    println!("{}", r.report);
}
