//! `phshape track`: frames in as they arrive, one JSON line out per frame at once, each solve
//! warm-started from the previous frame's backbone.

use super::reconstruct::{measurements, solve_measurements, PoseResult, Settings};
use crate::frames::FrameReader;
use crate::pose::PoseFile;
use crate::robot::Robot;
use phshape::{Measurements, PhSpline};
use std::io::{BufRead, Write};
use std::sync::Mutex;
use std::time::Instant;

/// Counts and latencies of a tracking run.
#[derive(Clone, Debug, Default)]
pub struct TrackStats {
    latencies_us: Vec<f64>,
    /// Converged with every sensor the run has seen.
    pub good: usize,
    /// Converged with some sensor missing (occlusion, dropout), or not converged.
    pub degraded: usize,
    /// Rejected as invalid input (named on stderr).
    pub bad: usize,
    richest: usize,
}

impl TrackStats {
    fn percentile(&self, p: f64) -> f64 {
        let mut v = self.latencies_us.clone();
        v.sort_by(f64::total_cmp);
        v.get(((v.len() as f64 - 1.0) * p).round() as usize)
            .copied()
            .unwrap_or(0.0)
    }

    /// One line: counts and latency p50, p99 and max.
    pub fn summary(&self) -> String {
        format!(
            "{} frames: {} good, {} degraded, {} bad; latency p50 {:.0} us, p99 {:.0} us, max {:.0} us",
            self.good + self.degraded + self.bad,
            self.good,
            self.degraded,
            self.bad,
            self.percentile(0.5),
            self.percentile(0.99),
            self.percentile(1.0)
        )
    }
}

fn sensors(m: &Measurements) -> usize {
    m.seen_knots().count() + m.tangent_knots().count()
}

/// The state of a tracking run between frames.
struct Session<'a> {
    settings: &'a Settings,
    previous: Option<PhSpline>,
    out: &'a mut dyn Write,
    stats: &'a Mutex<TrackStats>,
}

impl Session<'_> {
    /// Solves one frame, writes its line and updates the statistics.
    fn frame(
        &mut self,
        name: String,
        time: Option<f64>,
        m: &Measurements,
        started: Instant,
    ) -> anyhow::Result<()> {
        let warm = self
            .previous
            .as_ref()
            .filter(|p| p.num_segments() == m.num_segments());
        let (mut result, spline): (PoseResult, PhSpline) =
            solve_measurements(Some(name), m, None, self.settings, warm)?;
        result.time = time;
        serde_json::to_writer(&mut *self.out, &result)?;
        writeln!(self.out)?;
        self.out.flush()?;
        let mut s = self.stats.lock().expect("stats lock");
        s.latencies_us.push(started.elapsed().as_secs_f64() * 1e6);
        s.richest = s.richest.max(sensors(m));
        if result.status == "converged" && sensors(m) >= s.richest {
            s.good += 1;
        } else {
            s.degraded += 1;
        }
        self.previous = (result.status == "converged").then_some(spline);
        Ok(())
    }
}

fn bad(stats: &Mutex<TrackStats>, message: &str) {
    eprintln!("phshape track: {message}");
    stats.lock().expect("stats lock").bad += 1;
}

/// Tracks frames from `input`: JSON lines in the pose schema, or CSV rows of a sensor log
/// when `robot` is given. Never stops on a bad frame.
pub fn track(
    input: Box<dyn BufRead>,
    robot: Option<&Robot>,
    settings: &Settings,
    out: &mut dyn Write,
    stats: &Mutex<TrackStats>,
) -> anyhow::Result<()> {
    let mut session = Session {
        settings,
        previous: None,
        out,
        stats,
    };
    match robot {
        Some(robot) => {
            let frames = FrameReader::new(robot, Box::new(input)).map_err(crate::InputError)?;
            for item in frames {
                let started = Instant::now();
                match item {
                    Ok(f) => {
                        if let Err(e) = session.frame(
                            format!("frame at line {}", f.line),
                            Some(f.time),
                            &f.measurements,
                            started,
                        ) {
                            bad(stats, &format!("line {}: {e:#}", f.line));
                        }
                    }
                    Err((_, e)) => bad(stats, &format!("{e:#}")),
                }
            }
        }
        None => {
            for (index, line) in input.lines().enumerate() {
                let started = Instant::now();
                let line = line?;
                if line.trim().is_empty() {
                    continue;
                }
                let parsed = PoseFile::parse(&line)
                    .and_then(|pose| Ok((measurements(&pose, settings)?, pose)));
                match parsed {
                    Ok((m, pose)) => {
                        let name = pose
                            .name
                            .unwrap_or_else(|| format!("frame at line {}", index + 1));
                        if let Err(e) = session.frame(name, None, &m, started) {
                            bad(stats, &format!("line {}: {e:#}", index + 1));
                        }
                    }
                    Err(e) => bad(stats, &format!("line {}: {e:#}", index + 1)),
                }
            }
        }
    }
    Ok(())
}
