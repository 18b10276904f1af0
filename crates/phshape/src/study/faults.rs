//! Planted sensor faults: how often the outlier test names a faulty IMU or a displaced marker,
//! and how often it raises an alarm on clean data, at a given sensor noise.
//!
//! Each trial adds seeded noise to the clean measurements and reconstructs three inputs: the
//! noisy data as they are (an alarm here is a false alarm), the same data with one IMU turned
//! by [`FaultConfig::imu_error_deg`] about an axis perpendicular to its tangent, and the same
//! data with one marker moved by [`FaultConfig::marker_error_mm`] in a random direction. The
//! faulty sensor is drawn uniformly among those present.

use super::noise::{perturbed, SensorNoise};
use crate::{reconstruct, Error, Measurements, ReconstructOptions, Sensor};
use nalgebra::{Rotation3, Unit, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

/// Settings of a planted-fault study.
#[derive(Clone, Debug, PartialEq)]
pub struct FaultConfig {
    /// The noise added to every measurement.
    pub noise: SensorNoise,
    /// Trials; each reconstructs a clean, an IMU-fault and a marker-fault input.
    pub trials: usize,
    /// Seed: trial `i` uses its own generator seeded from `(seed, i)`.
    pub seed: u64,
    /// How each reconstruction is made (its outlier policy is the one under test).
    pub options: ReconstructOptions,
    /// Angle of the faulty IMU's error, degrees.
    pub imu_error_deg: f64,
    /// Displacement of the bad marker, mm.
    pub marker_error_mm: f64,
}

impl Default for FaultConfig {
    /// 40 trials, the paper's noise (+-3 mm markers, 2.5 degree IMUs, uniform), a 30 degree
    /// IMU fault and a 50 mm marker fault, seed 1.
    fn default() -> Self {
        Self {
            noise: SensorNoise::uniform(3.0, 2.5),
            trials: 40,
            seed: 1,
            options: ReconstructOptions::default(),
            imu_error_deg: 30.0,
            marker_error_mm: 50.0,
        }
    }
}

/// What the outlier test said, counted over the trials.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FaultTally {
    /// Trials run (clean inputs reconstructed).
    pub trials: usize,
    /// Clean inputs on which some sensor was flagged.
    pub clean_alarms: usize,
    /// Trials with a faulty IMU planted.
    pub imu_trials: usize,
    /// IMU faults for which the faulty IMU was flagged.
    pub imu_found: usize,
    /// IMU faults for which some other sensor was flagged (alone or with the faulty one).
    pub imu_others_flagged: usize,
    /// Trials with a bad marker planted.
    pub marker_trials: usize,
    /// Marker faults for which the bad marker was flagged.
    pub marker_found: usize,
    /// Marker faults for which some other sensor was flagged.
    pub marker_others_flagged: usize,
    /// Total solve time over all reconstructions, seconds.
    pub solve_seconds: f64,
}

impl FaultTally {
    /// Share of the clean inputs with an alarm.
    pub fn false_alarm_rate(&self) -> f64 {
        share(self.clean_alarms, self.trials)
    }

    /// Share of the IMU faults in which the faulty IMU was flagged.
    pub fn imu_detection_rate(&self) -> f64 {
        share(self.imu_found, self.imu_trials)
    }

    /// Share of the marker faults in which the bad marker was flagged.
    pub fn marker_detection_rate(&self) -> f64 {
        share(self.marker_found, self.marker_trials)
    }

    /// Share of the IMU faults in which some other sensor was flagged.
    pub fn imu_misattribution_rate(&self) -> f64 {
        share(self.imu_others_flagged, self.imu_trials)
    }

    /// Share of the marker faults in which some other sensor was flagged.
    pub fn marker_misattribution_rate(&self) -> f64 {
        share(self.marker_others_flagged, self.marker_trials)
    }

    /// The tallies of several studies pooled.
    pub fn sum(tallies: &[Self]) -> Self {
        tallies.iter().fold(Self::default(), |a, b| a.add(*b))
    }

    /// Mean time of one reconstruction, seconds.
    pub fn mean_solve_seconds(&self) -> f64 {
        let solves = self.trials + self.imu_trials + self.marker_trials;
        self.solve_seconds / solves.max(1) as f64
    }

    fn add(mut self, other: Self) -> Self {
        self.trials += other.trials;
        self.clean_alarms += other.clean_alarms;
        self.imu_trials += other.imu_trials;
        self.marker_trials += other.marker_trials;
        self.imu_found += other.imu_found;
        self.imu_others_flagged += other.imu_others_flagged;
        self.marker_found += other.marker_found;
        self.marker_others_flagged += other.marker_others_flagged;
        self.solve_seconds += other.solve_seconds;
        self
    }
}

/// Runs the planted-fault study on `clean`, in parallel; the result depends on the seed only.
/// Without an IMU (or a marker besides the base) that fault is not planted and its counts
/// stay zero.
pub fn fault_study(clean: &Measurements, config: &FaultConfig) -> Result<FaultTally, Error> {
    let imus: Vec<usize> = clean.tangent_knots().collect();
    let markers: Vec<usize> = (1..clean.num_knots())
        .filter(|&k| clean.position_mm(k).is_some())
        .collect();
    (0..config.trials)
        .into_par_iter()
        .map(|i| {
            let mut rng = StdRng::seed_from_u64(
                config
                    .seed
                    .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                    .wrapping_add(i as u64),
            );
            let noisy = perturbed(clean, &config.noise, &mut rng);
            let mut tally = FaultTally {
                trials: 1,
                ..FaultTally::default()
            };
            let mut flagged = |m: &Measurements| -> Result<Vec<Sensor>, Error> {
                let shape = reconstruct(m, &config.options)?;
                tally.solve_seconds += shape.report.solve_time.as_secs_f64();
                Ok(shape.report.outliers().map(|c| c.sensor).collect())
            };
            if !flagged(&noisy)?.is_empty() {
                tally.clean_alarms += 1;
            }

            if let Some(&knot) = imus.get(rng.gen_range(0..imus.len().max(1))) {
                let faulty = with_turned_imu(&noisy, knot, config.imu_error_deg.to_radians())?;
                let said = flagged(&faulty)?;
                let imu = Sensor::Imu { knot };
                tally.imu_trials += 1;
                tally.imu_found += usize::from(said.contains(&imu));
                tally.imu_others_flagged += usize::from(said.iter().any(|s| *s != imu));
            }
            if let Some(&knot) = markers.get(rng.gen_range(0..markers.len().max(1))) {
                let angle = rng.gen_range(0.0..std::f64::consts::TAU);
                let offset = config.marker_error_mm * Vector3::new(angle.cos(), angle.sin(), 0.0);
                let said = flagged(&with_moved_marker(&noisy, knot, offset)?)?;
                let marker = Sensor::Marker { knot };
                tally.marker_trials += 1;
                tally.marker_found += usize::from(said.contains(&marker));
                tally.marker_others_flagged += usize::from(said.iter().any(|s| *s != marker));
            }
            Ok(tally)
        })
        .try_reduce(FaultTally::default, |a, b| Ok(a.add(b)))
}

fn share(count: usize, of: usize) -> f64 {
    count as f64 / of.max(1) as f64
}

/// `m` with the IMU at `knot` (if any) turned by `angle` (radians) about an axis perpendicular
/// to its tangent (the one normal to z, or x for a tangent along z).
pub fn with_turned_imu(m: &Measurements, knot: usize, angle: f64) -> Result<Measurements, Error> {
    let Some(t) = m.tangent(knot) else {
        return Ok(m.clone());
    };
    let axis = t
        .cross(&Vector3::z())
        .try_normalize(1e-9)
        .unwrap_or(Vector3::x());
    let turned = Rotation3::from_axis_angle(&Unit::new_normalize(axis), angle) * t;
    m.clone().with_tangent(knot, turned)
}

/// `m` with the marker at `knot` (if any) moved by `offset_mm`.
pub fn with_moved_marker(
    m: &Measurements,
    knot: usize,
    offset_mm: Vector3<f64>,
) -> Result<Measurements, Error> {
    match m.position_mm(knot) {
        Some(p) => m.clone().with_position(knot, p + offset_mm),
        None => Ok(m.clone()),
    }
}
