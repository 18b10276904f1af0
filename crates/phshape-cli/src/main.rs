//! `phshape`: backbone shape reconstruction from IMUs and camera markers.

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use phshape::ModeChoice;
use phshape_cli::commands::reconstruct::{run_pose, PoseResult, Settings};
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

#[derive(Clone, Copy, ValueEnum)]
enum Format {
    Json,
}

#[derive(Clone, Copy, ValueEnum)]
enum ModeArg {
    Auto,
    Planar,
    Spatial,
}

#[derive(Subcommand)]
enum Command {
    /// Reconstruct the backbone of each pose in a file or stream.
    #[command(
        after_help = "Example:\n  phshape reconstruct ../shared/data/elastica/planar_c_pos.json --positions 1,2,4 --tangents none\n\nExit codes: 0 every pose was read, 2 some pose was invalid input, 1 an internal failure."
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
        /// Output points uniform in arc length from 0 to the total length.
        #[arg(long, default_value_t = 101, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
        samples: u64,
        /// Hard equality constraints for every used measurement (the paper's formulation, corrected). Without it: the noise-aware estimate (lengths hard, measurements weighted by their noise).
        #[arg(long)]
        exact: bool,
        /// Marker position noise, one standard deviation per coordinate, mm (noise-aware estimate; default 1).
        #[arg(long, value_name = "MM")]
        sigma_position_mm: Option<f64>,
        /// IMU tangent noise, one standard deviation, degrees (noise-aware estimate; default 2.5).
        #[arg(long, value_name = "DEG")]
        sigma_tangent_deg: Option<f64>,
        /// Output format.
        #[arg(long, value_enum, default_value = "json")]
        format: Format,
        /// Curve model: planar when all data lie in the x-y plane (auto), or forced.
        #[arg(long, value_enum, default_value = "auto")]
        mode: ModeArg,
        /// Write the output here instead of stdout.
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
}

fn write_result(out: &mut dyn Write, result: &PoseResult, pretty: bool) -> anyhow::Result<()> {
    if pretty {
        serde_json::to_writer_pretty(&mut *out, result)?;
    } else {
        serde_json::to_writer(&mut *out, result)?;
    }
    writeln!(out)?;
    Ok(())
}

fn reconstruct(input: &str, settings: &Settings, output: Option<&PathBuf>) -> anyhow::Result<bool> {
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
        let reader: Box<dyn BufRead> = if input == "-" {
            Box::new(std::io::stdin().lock())
        } else {
            let file =
                std::fs::File::open(input).with_context(|| format!("cannot read {input}"))?;
            Box::new(std::io::BufReader::new(file))
        };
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
            write_result(&mut out, &result, false)?;
            out.flush()?;
        }
    } else {
        let text = phshape_cli::pose::read_file(input.as_ref())?;
        let mut result = run_pose(&text, settings);
        if result.is_invalid() {
            any_invalid = true;
            result.message = format!("{input}: {}", result.message);
        }
        write_result(&mut out, &result, true)?;
    }
    out.flush()?;
    Ok(!any_invalid)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let outcome = match cli.command {
        Command::Reconstruct {
            input,
            positions,
            tangents,
            samples,
            exact,
            sigma_position_mm,
            sigma_tangent_deg,
            format: Format::Json,
            mode,
            output,
        } => {
            let settings = Settings {
                positions,
                tangents,
                samples: samples as usize,
                exact,
                sigma_position_mm,
                sigma_tangent_deg,
                mode: match mode {
                    ModeArg::Auto => ModeChoice::Auto,
                    ModeArg::Planar => ModeChoice::Planar,
                    ModeArg::Spatial => ModeChoice::Spatial,
                },
            };
            reconstruct(&input, &settings, output.as_ref())
        }
    };
    match outcome {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(2),
        Err(e) => {
            eprintln!("phshape: {e:#}");
            ExitCode::from(1)
        }
    }
}
