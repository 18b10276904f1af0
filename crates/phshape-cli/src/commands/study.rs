//! `phshape study robustness|occlusion`: the paper's evaluation (Tables I-III, Figs. 4-6) on
//! any pose files, as markdown and CSV tables and SVG figures.

use super::reconstruct::Settings;
use crate::plot::{render_svg, Figure, Series};
use crate::pose::{interpolate, GroundTruth, PoseFile};
use crate::spec::KnotSpec;
use anyhow::Context;
use indicatif::ProgressBar;
use nalgebra::Vector3;
use phshape::study::noise::{NoiseKind, SensorNoise};
use phshape::study::{occlusion_study, robustness_study, RobustnessConfig, RobustnessRun};
use phshape::{Estimator, Measurements, NoiseModel, ReconstructOptions, ShapeErrors};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A pose ready for a study.
struct StudyPose {
    name: String,
    pose: PoseFile,
    truth: Option<GroundTruth>,
    spatial: bool,
}

fn load(path: &Path) -> anyhow::Result<StudyPose> {
    let pose = PoseFile::load(path)?;
    let truth = pose
        .ground_truth()
        .with_context(|| format!("{}", path.display()))?;
    let name = pose.name.clone().unwrap_or_else(|| {
        path.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    });
    let spatial = pose.positions()?.iter().flatten().any(|p| p.z.abs() > 1e-9)
        || pose.tangents()?.iter().flatten().any(|t| t.z.abs() > 1e-12);
    Ok(StudyPose {
        name,
        pose,
        truth,
        spatial,
    })
}

fn measurements(pose: &PoseFile, markers: bool, imus: bool) -> anyhow::Result<Measurements> {
    let spec = |used: bool| if used { KnotSpec::All } else { KnotSpec::None };
    super::reconstruct::measurements(pose, &Settings::select(spec(markers), spec(imus)))
}

fn pct(value_mm: f64, total: f64) -> String {
    format!("{value_mm:.2} ({:.2}%)", 100.0 * value_mm / total)
}

fn truth_series(truth: &Option<GroundTruth>) -> Option<Series> {
    truth.as_ref().map(|t| Series {
        dashed: true,
        ..Series::line(t.iter().map(|(_, p)| *p).collect(), "#555", 1.5)
            .labelled("ground truth (PyElastica)")
    })
}

fn write_file(path: &Path, contents: &str) -> anyhow::Result<()> {
    std::fs::write(path, contents).with_context(|| format!("cannot write {}", path.display()))
}

fn progress(len: usize) -> ProgressBar {
    // Hidden automatically when stderr is not a terminal.
    let bar = ProgressBar::new(len as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar
}

/// Settings of `phshape study robustness`.
#[derive(Clone, Debug)]
pub struct RobustnessSettings {
    /// Marker noise amplitude, mm.
    pub position_noise_mm: f64,
    /// IMU noise amplitude, degrees.
    pub tangent_noise_deg: f64,
    /// Samples per pose and noise kind.
    pub samples: usize,
    /// Seed.
    pub seed: u64,
    /// Uniform or Gaussian.
    pub noise: NoiseKind,
    /// Perturb the base marker too.
    pub perturb_base: bool,
    /// Exact constraints instead of the noise-aware estimate.
    pub exact: bool,
    /// Output folder for CSV and figures.
    pub out: PathBuf,
}

/// The noise-aware estimator matched to the study's noise (one standard deviation of the
/// distribution: `a / sqrt(3)` for uniform positions in `[-a, a]`, the RMS angle `max / sqrt(3)`
/// for uniform tangent angles in `[0, max]`), or exact constraints.
fn estimator_for(settings: &RobustnessSettings) -> Estimator {
    if settings.exact {
        return Estimator::Exact;
    }
    let defaults = NoiseModel::default();
    let sigma = |amplitude: f64, default: f64| match (amplitude > 0.0, settings.noise) {
        (false, _) => default,
        (true, NoiseKind::Uniform) => amplitude / 3f64.sqrt(),
        (true, NoiseKind::Gaussian) => amplitude,
    };
    Estimator::NoiseAware(NoiseModel {
        sigma_position_mm: sigma(settings.position_noise_mm, defaults.sigma_position_mm),
        sigma_tangent_deg: sigma(settings.tangent_noise_deg, defaults.sigma_tangent_deg),
        ..defaults
    })
}

fn summary_cells(run: &RobustnessRun) -> String {
    let total = run.total_length_mm;
    let dev = run.deviation.map_or("| - | - | - | - ".to_string(), |d| {
        format!(
            "| {} | {} | {} | {} ",
            pct(d.max_end_knot_mm, total),
            pct(d.median_end_knot_mm, total),
            pct(d.max_rms_mm, total),
            pct(d.median_rms_mm, total)
        )
    });
    let err = run.error.map_or("| - | - ".to_string(), |e| {
        format!(
            "| {} | {} ",
            pct(e.max_rms_mm, total),
            pct(e.median_rms_mm, total)
        )
    });
    format!("{dev}{err}| {}/{} |", run.failed, run.trials.len())
}

/// Runs the robustness study on every pose; returns the markdown report.
pub fn robustness(poses: &[PathBuf], settings: &RobustnessSettings) -> anyhow::Result<String> {
    std::fs::create_dir_all(&settings.out)
        .with_context(|| format!("cannot create {}", settings.out.display()))?;
    let options = ReconstructOptions {
        estimator: estimator_for(settings),
        ..ReconstructOptions::default()
    };
    let kinds = [
        ("position", "vision only", settings.position_noise_mm, 0.0),
        ("tangent", "IMU only", 0.0, settings.tangent_noise_deg),
    ];
    let noise_name = match settings.noise {
        NoiseKind::Uniform => "uniform",
        NoiseKind::Gaussian => "gaussian",
    };
    let mut report = String::new();
    let mut csv = String::from("pose,noise,sample,status,deviation_end_knot_mm,deviation_rms_mm,error_end_knot_mm,error_rms_mm\n");
    let bar = progress(poses.len() * 2);
    bar.set_prefix("robustness");
    let mut tables = [String::new(), String::new()];
    for path in poses {
        let pose = load(path)?;
        for (index, (kind, input, position_mm, tangent_deg)) in kinds.iter().enumerate() {
            bar.set_message(format!("{} {kind}", pose.name));
            let clean = measurements(&pose.pose, *input == "vision only", *input == "IMU only")?;
            let config = RobustnessConfig {
                noise: SensorNoise {
                    position_mm: *position_mm,
                    tangent_deg: *tangent_deg,
                    kind: settings.noise,
                    perturb_base: settings.perturb_base,
                },
                samples: settings.samples,
                seed: settings.seed,
                options: options.clone(),
                ..RobustnessConfig::default()
            };
            let run = match robustness_study(&clean, pose.truth.as_deref(), &config) {
                Ok(run) => run,
                Err(e) => {
                    // The noise-free input itself is rejected (exact constraints): say so in
                    // the table and go on with the other poses.
                    let _ = writeln!(
                        tables[index],
                        "| {} | noise-free input rejected: {e} | | | | | | |",
                        pose.name
                    );
                    bar.inc(1);
                    continue;
                }
            };
            let _ = writeln!(tables[index], "| {} {}", pose.name, summary_cells(&run));
            for (i, t) in run.trials.iter().enumerate() {
                let status = t.status.map_or("invalid_input", |s| s.as_str());
                let cell = |e: Option<ShapeErrors>, end: bool| {
                    e.map_or(String::new(), |e| {
                        format!("{:.6}", if end { e.end_knot_mm } else { e.rms_mm })
                    })
                };
                let _ = writeln!(
                    csv,
                    "{},{kind},{i},{status},{},{},{},{}",
                    pose.name,
                    cell(t.deviation, true),
                    cell(t.deviation, false),
                    cell(t.error, true),
                    cell(t.error, false)
                );
            }
            let mut series: Vec<Series> = run
                .trials
                .iter()
                .filter(|t| !t.polyline.is_empty())
                .map(|t| Series {
                    opacity: 0.25,
                    ..Series::line(t.polyline.clone(), "#d62728", 1.0)
                })
                .collect();
            let noisy = series.len();
            if let Some(first) = series.first_mut() {
                first.label = Some(format!("{noisy} noisy reconstructions"));
            }
            series.extend(truth_series(&pose.truth));
            series.push(
                Series::line(run.baseline_polyline.clone(), "black", 2.0)
                    .labelled("noise-free reconstruction"),
            );
            let amplitude = if *kind == "position" {
                format!("{position_mm} mm")
            } else {
                format!("{tangent_deg} deg")
            };
            let figure = Figure {
                title: format!(
                    "{}: {kind} robustness ({input}, {noise_name} noise {amplitude}, {} samples)",
                    pose.name, settings.samples
                ),
                series,
                spatial: pose.spatial,
            };
            write_file(
                &settings
                    .out
                    .join(format!("{}_{kind}_robustness.svg", pose.name)),
                &render_svg(&figure),
            )?;
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    let header = "| pose | max e^R end knot mm (%) | median e^R end knot | max e^R RMS mm (%) | median e^R RMS | max RMS vs truth | median RMS vs truth | failed |\n|---|---|---|---|---|---|---|---|\n";
    let estimator = if settings.exact {
        "exact constraints"
    } else {
        "noise-aware estimate"
    };
    let _ = writeln!(
        report,
        "## Position robustness (Table I): vision only, {noise_name} marker noise {} mm per coordinate, {} samples, {estimator}\n\n{header}{}",
        settings.position_noise_mm, settings.samples, tables[0]
    );
    let _ = writeln!(
        report,
        "## Tangent robustness (Table II): IMU only, tangents tilted {noise_name} up to {} deg, {} samples, {estimator}\n\n{header}{}",
        settings.tangent_noise_deg, settings.samples, tables[1]
    );
    let _ = writeln!(report, "e^R: deviation from the noise-free reconstruction (the paper's protocol); vs truth: against the pose's ground truth. Seed {}; base marker {}.", settings.seed, if settings.perturb_base { "perturbed" } else { "exact" });
    write_file(&settings.out.join("robustness.csv"), &csv)?;
    write_file(&settings.out.join("robustness.md"), &report)?;
    Ok(report)
}

/// Runs the occlusion study on every pose; returns the markdown report.
pub fn occlusion(poses: &[PathBuf], exact: bool, out: &Path) -> anyhow::Result<String> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let options = ReconstructOptions {
        estimator: if exact {
            Estimator::Exact
        } else {
            Estimator::default()
        },
        ..ReconstructOptions::default()
    };
    let mut report = String::new();
    let mut csv = String::from("pose,case,status,rms_mm,rms_pct,end_knot_mm,end_knot_pct\n");
    let bar = progress(poses.len());
    bar.set_prefix("occlusion");
    for path in poses {
        let pose = load(path)?;
        bar.set_message(pose.name.clone());
        let truth = pose.truth.clone().with_context(|| {
            format!(
                "{}: the occlusion study needs ground truth (centerline or stations)",
                pose.name
            )
        })?;
        let full = measurements(&pose.pose, true, true)?;
        let total = full.total_length_mm();
        let tip: Vector3<f64> = interpolate(&truth, total);
        let rows = occlusion_study(&full, &truth, tip, &options, 101);
        let _ = writeln!(
            report,
            "## {} (Table III): every IMU with the markers named, against the ground truth, {}\n\n| case | status | RMS mm (%) | end knot mm (%) |\n|---|---|---|---|",
            pose.name,
            if exact { "exact constraints" } else { "noise-aware estimate" }
        );
        let mut series = Vec::new();
        for row in &rows {
            let status = row.status.map_or("invalid_input", |s| s.as_str());
            let (rms, end) = row.error.map_or(("-".into(), "-".into()), |e| {
                (pct(e.rms_mm, total), pct(e.end_knot_mm, total))
            });
            let _ = writeln!(report, "| {} | {status} | {rms} | {end} |", row.case.label);
            let cell = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.6}"));
            let _ = writeln!(
                csv,
                "{},{},{status},{},{},{},{}",
                pose.name,
                row.case.label,
                cell(row.error.map(|e| e.rms_mm)),
                cell(row.error.map(|e| 100.0 * e.rms_mm / total)),
                cell(row.error.map(|e| e.end_knot_mm)),
                cell(row.error.map(|e| 100.0 * e.end_knot_mm / total))
            );
            let (color, width, opacity) = match row.case.label.as_str() {
                "IMU only" => ("#1f77b4", 2.0, 1.0),
                "vision only" => ("#2ca02c", 2.0, 1.0),
                _ => ("#d62728", 1.0, 0.35),
            };
            let mut s = Series {
                opacity,
                ..Series::line(row.polyline.clone(), color, width)
            };
            if row.case.label.starts_with('P')
                && !series.iter().any(|s: &Series| s.color == "#d62728")
            {
                s.label = Some("every IMU with a subset of the markers".into());
            } else if !row.case.label.starts_with('P') {
                s.label = Some(row.case.label.clone());
            }
            series.push(s);
        }
        report.push('\n');
        series.extend(truth_series(&pose.truth));
        let knots: Vec<Vector3<f64>> = (0..full.num_knots())
            .filter_map(|k| full.position_mm(k))
            .collect();
        series.push(Series {
            markers: true,
            ..Series::line(knots, "black", 1.0).labelled("measured knots")
        });
        let figure = Figure {
            title: format!("{}: sensor fusion with occluded markers", pose.name),
            series,
            spatial: pose.spatial,
        };
        write_file(
            &out.join(format!("{}_occlusion.svg", pose.name)),
            &render_svg(&figure),
        )?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    write_file(&out.join("occlusion.csv"), &csv)?;
    write_file(&out.join("occlusion.md"), &report)?;
    Ok(report)
}
