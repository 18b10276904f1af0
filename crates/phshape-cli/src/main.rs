//! `phshape`: backbone shape reconstruction from IMUs and camera markers.

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use phshape::ModeChoice;
use phshape_cli::commands::figure::reconstruction_figure;
use phshape_cli::commands::reconstruct::{run_pose, LengthNoise, PoseResult, Settings};
use phshape_cli::plot::{render_svg, write_figure};
use phshape_cli::pose::PoseFile;
use phshape_cli::spec::KnotSpec;
use std::io::{BufRead, Write};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "phshape",
    version,
    about = "Backbone shape of soft and continuum manipulators from IMUs and camera markers"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Format {
    Json,
    Csv,
}

#[derive(Clone, Copy, ValueEnum)]
enum ModeArg {
    Auto,
    Planar,
    Spatial,
}

/// The options every reconstructing command shares.
#[derive(clap::Args)]
struct EstimateArgs {
    /// Output points uniform in arc length from 0 to the total length.
    #[arg(long, default_value_t = 101, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    samples: u64,
    /// Hard equality constraints for every used measurement (the paper's formulation, corrected). Without it: the noise-aware estimate (lengths hard, measurements weighted by their noise).
    #[arg(long)]
    exact: bool,
    /// Marker position noise, one standard deviation per coordinate, mm (noise-aware estimate; default 1, or the robot file's).
    #[arg(long, value_name = "MM")]
    sigma_position_mm: Option<f64>,
    /// IMU tangent noise, one standard deviation, degrees (noise-aware estimate; default 2.5, or the robot file's).
    #[arg(long, value_name = "DEG")]
    sigma_tangent_deg: Option<f64>,
    /// Extensible segments: estimate each segment length around its nominal value, with this noise (one standard deviation, mm) instead of holding it exact. The report gives the estimated lengths.
    #[arg(long, value_name = "MM")]
    sigma_length_mm: Option<f64>,
    /// Extensible segments with a length noise of 1 % of the mean segment length (see --sigma-length-mm).
    #[arg(long, conflicts_with = "sigma_length_mm")]
    extensible: bool,
    /// Take faulty sensors out of the estimate: a sensor whose residual test fails (chi-square against the other sensors, per-sensor false-alarm probability --outlier-significance) is left out and the rest solved again. Without it, faulty sensors are only flagged in the report.
    #[arg(long)]
    reject_outliers: bool,
    /// Per-sensor false-alarm probability of the outlier test.
    #[arg(long, value_name = "P", default_value_t = phshape::outliers::DEFAULT_SIGNIFICANCE)]
    outlier_significance: f64,
    /// The estimate alone, without its posterior and sensor tests: the fastest solve (40-67 % less time at three segments: phshape bench, phshape track), but no std_mm and no sensors in the output.
    #[arg(long, conflicts_with = "reject_outliers")]
    no_uncertainty: bool,
    /// Stop iterating once a Newton step moves no knot by more than this, mm (0: iterate to the solver's tolerances). With noisy sensors 0.01 mm saves 16-19 % of the iterations at 25-100 segments and keeps the knots within 0.02 mm of the fully converged ones (docs/performance-history.md); for control loops.
    #[arg(long, value_name = "MM", default_value_t = 0.0)]
    shape_tolerance_mm: f64,
}

impl EstimateArgs {
    /// Settings for these options and knot selections.
    fn settings(&self, positions: KnotSpec, tangents: KnotSpec) -> Settings {
        Settings {
            samples: self.samples as usize,
            exact: self.exact,
            sigma_position_mm: self.sigma_position_mm,
            sigma_tangent_deg: self.sigma_tangent_deg,
            length_noise: match (self.sigma_length_mm, self.extensible) {
                (Some(mm), _) => Some(LengthNoise::Millimetres(mm)),
                (None, true) => Some(LengthNoise::Relative(0.01)),
                (None, false) => None,
            },
            reject_outliers: self.reject_outliers,
            outlier_significance: self.outlier_significance,
            uncertainty: !self.no_uncertainty,
            shape_tolerance_mm: self.shape_tolerance_mm,
            ..Settings::select(positions, tangents)
        }
    }
}

/// The robot file's sigmas where the command line gave none.
fn with_robot_noise(mut settings: Settings, robot: &phshape_cli::robot::Robot) -> Settings {
    if let Some(noise) = &robot.noise {
        settings.sigma_position_mm = settings.sigma_position_mm.or(noise.position_sigma_mm);
        settings.sigma_tangent_deg = settings.sigma_tangent_deg.or(noise.tangent_sigma_deg);
        if settings.length_noise.is_none() {
            settings.length_noise = noise.length_sigma_mm.map(LengthNoise::Millimetres);
        }
        settings.reject_outliers |= noise.reject_outliers.unwrap_or(false);
    }
    settings
}

#[derive(Clone, Copy, ValueEnum)]
enum NoiseArg {
    Uniform,
    Gaussian,
}

#[derive(Subcommand)]
enum StudyCommand {
    /// Monte Carlo robustness to marker noise (vision only) and IMU noise (IMU only), in the
    /// protocol of the paper's Tables I and II and Figs. 4 and 5.
    #[command(
        after_help = "Example:\n  phshape study robustness ../shared/data/elastica/planar_*.json --samples 100 --seed 1\n\nNoise: markers uniform in [-a, a] mm per coordinate (or Gaussian with sigma a); tangents tilted about a random perpendicular axis by an angle uniform in [0, max] deg (or |N(0, max)|). The base marker stays exact unless --perturb-base. e^R is the deviation from the noise-free reconstruction; with ground truth in the pose, the error against it too. Writes robustness.md, robustness.csv and one SVG figure per pose and noise kind into --out."
    )]
    Robustness {
        /// Pose files (.json).
        #[arg(required = true)]
        poses: Vec<PathBuf>,
        /// Marker noise amplitude per coordinate, mm.
        #[arg(long, default_value_t = 3.0)]
        position_noise_mm: f64,
        /// IMU tangent noise amplitude, degrees.
        #[arg(long, default_value_t = 5.0)]
        tangent_noise_deg: f64,
        /// Monte Carlo samples per pose and noise kind.
        #[arg(long, default_value_t = 100)]
        samples: usize,
        /// Seed: the same seed gives the same results on any number of threads.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Noise distribution.
        #[arg(long, value_enum, default_value = "uniform")]
        noise: NoiseArg,
        /// Perturb the base marker too (it moves the anchor).
        #[arg(long)]
        perturb_base: bool,
        /// Exact constraints (the paper's method) instead of the noise-aware estimate.
        #[arg(long)]
        exact: bool,
        /// Folder for the CSV table and the figures.
        #[arg(long, default_value = "phshape-study")]
        out: PathBuf,
    },
    /// Every IMU with every subset of at least two markers, IMU only and vision only, against
    /// the ground truth: the paper's Table III and Fig. 6.
    #[command(
        after_help = "Example:\n  phshape study occlusion ../shared/data/elastica/planar_c_pos.json\n\nWrites occlusion.md, occlusion.csv and one SVG figure per pose into --out."
    )]
    Occlusion {
        /// Pose files (.json) with ground truth.
        #[arg(required = true)]
        poses: Vec<PathBuf>,
        /// Exact constraints (the paper's method) instead of the noise-aware estimate.
        #[arg(long)]
        exact: bool,
        /// Folder for the CSV table and the figures.
        #[arg(long, default_value = "phshape-study")]
        out: PathBuf,
    },
}

#[derive(Subcommand)]
enum Command {
    /// Time reconstructions on this machine: N = 3 with every sensor mix, cold and warm
    /// started, and the growth of the solve time with the number of segments.
    #[command(
        after_help = "Example:\n  phshape bench --budget-ms 300 --segments 3,6,12,25,50,100,200\n\nPrints a markdown table (median and 90th-percentile time per solve, iterations, solves timed) and the fitted growth exponent. Build with --release: a debug build is many times slower. The same cases run under `cargo bench -p phshape` (divan)."
    )]
    Bench {
        /// Wall time spent timing each case, ms.
        #[arg(long, default_value_t = 300)]
        budget_ms: u64,
        /// Segment counts of the growth table.
        #[arg(long, value_delimiter = ',', default_value = "3,6,12,25,50,100,200")]
        segments: Vec<usize>,
    },
    /// Estimate the camera-from-earth rotation and each IMU's mounting axis from a calibration
    /// capture, and write them into the robot file.
    #[command(
        after_help = "Examples:\n  phshape calibrate --robot examples/robot.toml examples/frames.csv -o calibrated.toml\n  phshape calibrate --robot robot.toml straight_poses.csv --straight 1,0,0\n\nThe capture is a sensor log (docs/robot-file.md) with IMU quaternions and either every marker (the true tangents come from a marker-only reconstruction) or, with --straight, the manipulator held straight along the given direction. Varied orientations make the fit well posed. Prints the RMS residual angle per IMU."
    )]
    Calibrate {
        /// The robot description to calibrate.
        #[arg(long, value_name = "ROBOT.toml")]
        robot: PathBuf,
        /// The calibration capture (CSV, or '-' for stdin).
        capture: String,
        /// Every frame is a straight pose along this direction (x,y,z in the measurement frame).
        #[arg(long, value_name = "X,Y,Z")]
        straight: Option<String>,
        /// Write the calibrated robot file here (default: print it).
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// Reconstruct frames as they arrive (stdin, a file or a FIFO), each warm-started from the
    /// previous one; one JSON line per frame, written at once.
    #[command(
        after_help = "Examples:\n  phshape track poses.jsonl\n  tail -f log.csv | phshape track --robot examples/robot.toml -\n\nInput: JSON lines in the pose schema, or with --robot the CSV rows of a sensor log (docs/robot-file.md). Missing sensors in a frame are normal; a bad frame is named on stderr and skipped. At the end of input or on Ctrl-C, prints the counts of good, degraded and bad frames and the latency p50, p99 and max to stderr."
    )]
    Track {
        /// Frames: a file, a FIFO or '-' for stdin.
        #[arg(default_value = "-")]
        input: String,
        /// A robot description (TOML): the input is then CSV rows of a sensor log.
        #[arg(long, value_name = "ROBOT.toml")]
        robot: Option<PathBuf>,
        #[command(flatten)]
        estimate: EstimateArgs,
    },
    /// Reconstruct built-in PyElastica poses from vision, IMUs and both: an error table and a
    /// figure, with no files needed.
    #[command(after_help = "Example:\n  phshape demo --plot demo.svg")]
    Demo {
        /// The figure to write (.png or .svg).
        #[arg(long, default_value = "demo.png")]
        plot: PathBuf,
    },
    /// Robustness and occlusion studies (the paper's Tables I-III and Figs. 4-6).
    Study {
        #[command(subcommand)]
        study: StudyCommand,
    },
    /// Reconstruct the backbone of each pose in a file or stream.
    #[command(
        after_help = "Examples:\n  phshape reconstruct ../shared/data/elastica/planar_c_pos.json --positions 1,2,4 --tangents none\n  phshape reconstruct crates/phshape-cli/tests/data/planar_c_pos_stations.json --plot shape.png\n  phshape reconstruct --robot examples/robot.toml examples/frames.csv --format csv\n\nExit codes: 0 every pose was read, 2 some input was invalid (its output line or stderr says why), 1 an internal failure."
    )]
    Reconstruct {
        /// A pose file (.json, one pose) or a pose stream (.jsonl, one pose per line; '-' reads JSON lines from stdin).
        input: String,
        /// Knots whose measured positions are used: all | none | a 1-based list like 1,2,4. Knot 1 (the base) always anchors the curve.
        #[arg(long, default_value = "all")]
        positions: KnotSpec,
        /// Knots whose measured tangents are used: all | none | a 1-based list.
        #[arg(long, default_value = "all")]
        tangents: KnotSpec,
        #[command(flatten)]
        estimate: EstimateArgs,
        /// Output format: json (one object per pose: status, knots, samples, report, errors against ground truth), or csv (columns arc_length,x,y,z of the samples; a leading frame column for streams).
        #[arg(long, value_enum, default_value = "json")]
        format: Format,
        /// Curve model: planar when all data lie in the x-y plane (auto), or forced.
        #[arg(long, value_enum, default_value = "auto")]
        mode: ModeArg,
        /// Write the output here instead of stdout.
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Draw the reconstruction, the sensors and the ground truth to this figure (.svg or .png; single pose files only).
        #[arg(long, value_name = "PATH")]
        plot: Option<PathBuf>,
        /// A robot description (TOML); INPUT is then a sensor time series (CSV, or '-' for stdin), one frame per row.
        #[arg(long, value_name = "ROBOT.toml")]
        robot: Option<PathBuf>,
    },
}

fn write_result(
    out: &mut dyn Write,
    result: &PoseResult,
    format: Format,
    frame: Option<usize>,
) -> anyhow::Result<()> {
    match format {
        Format::Json => {
            if frame.is_some() {
                serde_json::to_writer(&mut *out, result)?;
            } else {
                serde_json::to_writer_pretty(&mut *out, result)?;
            }
            writeln!(out)?;
        }
        Format::Csv => {
            let Some(samples) = &result.samples else {
                return Ok(());
            };
            for (s, p) in samples.arc_length.iter().zip(&samples.position) {
                if let Some(frame) = frame {
                    write!(out, "{frame},")?;
                }
                writeln!(out, "{s},{},{},{}", p[0], p[1], p[2])?;
            }
        }
    }
    Ok(())
}

/// One line on stderr for a CSV output's pose that is not a converged reconstruction (JSON
/// carries the status itself).
fn warn_csv(format: Format, where_: &str, result: &PoseResult) {
    if format == Format::Csv && result.status != "converged" {
        eprintln!("phshape: {where_}: {}: {}", result.status, result.message);
    }
}

fn reconstruct(
    input: &str,
    settings: &Settings,
    output: Option<&PathBuf>,
    format: Format,
    plot: Option<&std::path::Path>,
) -> anyhow::Result<bool> {
    let mut out: Box<dyn Write> = match output {
        Some(path) => Box::new(std::io::BufWriter::new(
            std::fs::File::create(path)
                .with_context(|| format!("cannot create {}", path.display()))?,
        )),
        None => Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
    };
    let mut any_invalid = false;
    let is_stream = input == "-" || input.ends_with(".jsonl");
    if is_stream {
        if plot.is_some() {
            return Err(phshape_cli::InputError(anyhow::anyhow!(
                "--plot draws one pose: give a .json pose file, not a stream"
            ))
            .into());
        }
        let reader: Box<dyn BufRead> = if input == "-" {
            Box::new(std::io::stdin().lock())
        } else {
            let file =
                std::fs::File::open(input).with_context(|| format!("cannot read {input}"))?;
            Box::new(std::io::BufReader::new(file))
        };
        if format == Format::Csv {
            writeln!(out, "frame,arc_length,x,y,z")?;
        }
        for (index, line) in reader.lines().enumerate() {
            let line = line.with_context(|| format!("{input}: cannot read line {}", index + 1))?;
            if line.trim().is_empty() {
                continue;
            }
            let mut result = run_pose(&line, settings);
            if result.is_invalid() {
                any_invalid = true;
                result.message = format!("{input}: line {}: {}", index + 1, result.message);
            }
            warn_csv(format, &format!("{input}: line {}", index + 1), &result);
            write_result(&mut out, &result, format, Some(index + 1))?;
            out.flush()?;
        }
    } else {
        let text = phshape_cli::pose::read_file(input.as_ref())?;
        let mut result = run_pose(&text, settings);
        if result.is_invalid() {
            any_invalid = true;
            result.message = format!("{input}: {}", result.message);
        }
        warn_csv(format, input, &result);
        if format == Format::Csv {
            writeln!(out, "arc_length,x,y,z")?;
        }
        write_result(&mut out, &result, format, None)?;
        if let Some(path) = plot {
            match PoseFile::parse(&text)
                .ok()
                .and_then(|pose| reconstruction_figure(&pose, settings, &result))
            {
                Some(figure) => write_figure(path, &render_svg(&figure))?,
                None => eprintln!("phshape: {input}: nothing to draw ({})", result.message),
            }
        }
    }
    out.flush()?;
    Ok(!any_invalid)
}

/// `reconstruct --robot`: one result per CSV frame, written as soon as it is solved.
fn reconstruct_frames(
    robot_path: &std::path::Path,
    input: &str,
    settings: Settings,
    output: Option<&PathBuf>,
    format: Format,
) -> anyhow::Result<bool> {
    use phshape_cli::frames::FrameReader;
    use phshape_cli::robot::Robot;
    use phshape_cli::InputError;
    let robot = Robot::load(robot_path).map_err(InputError)?;
    let settings = with_robot_noise(settings, &robot);
    let (reader, size): (Box<dyn std::io::Read>, Option<u64>) = if input == "-" {
        (Box::new(std::io::stdin().lock()), None)
    } else {
        let file = std::fs::File::open(input).with_context(|| format!("cannot read {input}"))?;
        let size = file.metadata().ok().map(|m| m.len());
        (Box::new(file), size)
    };
    let frames =
        FrameReader::new(&robot, reader).map_err(|e| InputError(e.context(input.to_string())))?;
    let mut out: Box<dyn Write> = match output {
        Some(path) => Box::new(std::io::BufWriter::new(
            std::fs::File::create(path)
                .with_context(|| format!("cannot create {}", path.display()))?,
        )),
        None => Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
    };
    // A progress bar over the file's lines, drawn only when stderr is a terminal.
    let bar = indicatif::ProgressBar::new(size.map_or(0, |_| count_lines(input)));
    if format == Format::Csv {
        writeln!(out, "time,arc_length,x,y,z")?;
    }
    let mut any_invalid = false;
    for frame in frames {
        bar.inc(1);
        let result = match frame {
            Ok(frame) => {
                let mut result = phshape_cli::commands::reconstruct::run_measurements(
                    Some(format!("frame at line {}", frame.line)),
                    &frame.measurements,
                    None,
                    &settings,
                )
                .unwrap_or_else(|e| {
                    PoseResult::invalid(None, format!("{input}: line {}: {e:#}", frame.line))
                });
                result.time = Some(frame.time);
                result
            }
            Err((_, e)) => PoseResult::invalid(None, format!("{input}: {e:#}")),
        };
        any_invalid |= result.is_invalid();
        match format {
            Format::Json => {
                serde_json::to_writer(&mut out, &result)?;
                writeln!(out)?;
            }
            Format::Csv => {
                warn_csv(format, input, &result);
                if let (Some(samples), Some(time)) = (&result.samples, result.time) {
                    for (s, p) in samples.arc_length.iter().zip(&samples.position) {
                        writeln!(out, "{time},{s},{},{},{}", p[0], p[1], p[2])?;
                    }
                }
            }
        }
        out.flush()?;
    }
    bar.finish_and_clear();
    Ok(!any_invalid)
}

fn count_lines(path: &str) -> u64 {
    std::fs::read(path).map_or(0, |b| {
        b.iter().filter(|&&c| c == b'\n').count().saturating_sub(1) as u64
    })
}

fn run_calibrate(
    robot_path: &std::path::Path,
    capture: &str,
    straight: Option<&str>,
    output: Option<&std::path::Path>,
) -> anyhow::Result<bool> {
    use phshape_cli::InputError;
    let robot = phshape_cli::robot::Robot::load(robot_path).map_err(InputError)?;
    let straight = straight
        .map(|s| -> anyhow::Result<nalgebra::Vector3<f64>> {
            let v: Vec<f64> = s
                .split(',')
                .map(|c| c.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| anyhow::anyhow!("--straight {s}: expected three numbers x,y,z"))?;
            let [x, y, z] = v[..] else {
                anyhow::bail!("--straight {s}: expected three numbers x,y,z")
            };
            let d = nalgebra::Vector3::new(x, y, z);
            anyhow::ensure!(
                d.norm() > 0.0 && d.iter().all(|c| c.is_finite()),
                "--straight {s}: not a direction"
            );
            Ok(d)
        })
        .transpose()
        .map_err(InputError)?;
    let reader: Box<dyn std::io::Read> = if capture == "-" {
        Box::new(std::io::stdin())
    } else {
        Box::new(
            std::fs::File::open(capture)
                .map_err(|e| InputError(anyhow::anyhow!("cannot read {capture}: {e}")))?,
        )
    };
    let run = phshape_cli::commands::calibrate::calibrate(&robot, reader, straight)?;
    eprint!("{}", run.report);
    let text = format!(
        "# Calibrated by phshape calibrate from {capture}\n{}",
        toml::to_string_pretty(&run.robot)?
    );
    match output {
        Some(path) => std::fs::write(path, text)
            .with_context(|| format!("cannot write {}", path.display()))?,
        None => print!("{text}"),
    }
    Ok(true)
}

fn run_track(
    input: &str,
    robot_path: Option<&std::path::Path>,
    mut settings: Settings,
) -> anyhow::Result<bool> {
    use phshape_cli::commands::track::{track, TrackStats};
    use std::sync::{Arc, Mutex};
    let robot = robot_path
        .map(phshape_cli::robot::Robot::load)
        .transpose()
        .map_err(phshape_cli::InputError)?;
    if let Some(robot) = &robot {
        settings = with_robot_noise(settings, robot);
    }
    settings.validate().map_err(phshape_cli::InputError)?;
    let stats = Arc::new(Mutex::new(TrackStats::default()));
    {
        let stats = Arc::clone(&stats);
        // On Ctrl-C: the summary, then exit.
        let _ = ctrlc::set_handler(move || {
            if let Ok(s) = stats.lock() {
                eprintln!("phshape track: {}", s.summary());
            }
            std::process::exit(130);
        });
    }
    let reader: Box<dyn BufRead> = if input == "-" {
        Box::new(std::io::BufReader::new(std::io::stdin()))
    } else {
        let file = std::fs::File::open(input)
            .map_err(|e| phshape_cli::InputError(anyhow::anyhow!("cannot read {input}: {e}")))?;
        Box::new(std::io::BufReader::new(file))
    };
    let mut out = std::io::stdout().lock();
    track(reader, robot.as_ref(), &settings, &mut out, &stats)?;
    let s = stats.lock().expect("stats lock");
    eprintln!("phshape track: {}", s.summary());
    Ok(s.bad == 0)
}

fn run_study(study: StudyCommand) -> anyhow::Result<bool> {
    use phshape_cli::commands::study;
    let report = match study {
        StudyCommand::Robustness {
            poses,
            position_noise_mm,
            tangent_noise_deg,
            samples,
            seed,
            noise,
            perturb_base,
            exact,
            out,
        } => {
            for (flag, value) in [
                ("--position-noise-mm", position_noise_mm),
                ("--tangent-noise-deg", tangent_noise_deg),
            ] {
                anyhow::ensure!(
                    value.is_finite() && value >= 0.0,
                    "{flag}: {value} is not a non-negative number"
                );
            }
            let settings = study::RobustnessSettings {
                position_noise_mm,
                tangent_noise_deg,
                samples,
                seed,
                noise: match noise {
                    NoiseArg::Uniform => phshape::study::noise::NoiseKind::Uniform,
                    NoiseArg::Gaussian => phshape::study::noise::NoiseKind::Gaussian,
                },
                perturb_base,
                exact,
                out,
            };
            study::robustness(&poses, &settings)?
        }
        StudyCommand::Occlusion { poses, exact, out } => study::occlusion(&poses, exact, &out)?,
    };
    print!("{report}");
    Ok(true)
}

fn run_bench(budget_ms: u64, segments: Vec<usize>) -> anyhow::Result<bool> {
    if segments.is_empty() || segments.contains(&0) {
        return Err(phshape_cli::InputError(anyhow::anyhow!(
            "--segments: give positive segment counts, e.g. 3,6,12"
        ))
        .into());
    }
    let settings = phshape_cli::commands::bench::BenchSettings {
        budget: std::time::Duration::from_millis(budget_ms.max(1)),
        segments,
    };
    let table = phshape_cli::commands::bench::run(&settings, |case| eprintln!("timing {case}"))?;
    print!("{table}");
    Ok(true)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let outcome = match cli.command {
        Command::Study { study } => run_study(study),
        Command::Calibrate {
            robot,
            capture,
            straight,
            output,
        } => run_calibrate(&robot, &capture, straight.as_deref(), output.as_deref()),
        Command::Track {
            input,
            robot,
            estimate,
        } => run_track(
            &input,
            robot.as_deref(),
            estimate.settings(KnotSpec::All, KnotSpec::All),
        ),
        Command::Reconstruct {
            input,
            positions,
            tangents,
            estimate,
            format,
            mode,
            output,
            plot,
            robot,
        } => {
            let settings = Settings {
                mode: match mode {
                    ModeArg::Auto => ModeChoice::Auto,
                    ModeArg::Planar => ModeChoice::Planar,
                    ModeArg::Spatial => ModeChoice::Spatial,
                },
                ..estimate.settings(positions, tangents)
            };
            match robot {
                Some(robot) => {
                    reconstruct_frames(&robot, &input, settings, output.as_ref(), format)
                }
                None => reconstruct(&input, &settings, output.as_ref(), format, plot.as_deref()),
            }
        }
        Command::Bench {
            budget_ms,
            segments,
        } => run_bench(budget_ms, segments),
        Command::Demo { plot } => phshape_cli::commands::demo::run(&plot).map(|table| {
            print!("{table}");
            true
        }),
    };
    match outcome {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(2),
        // A closed pipe (`phshape ... | head`) is the reader's choice, not a failure.
        Err(e)
            if e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            }) =>
        {
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("phshape: {e:#}");
            if e.downcast_ref::<phshape_cli::InputError>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}
