//! `phshape reconstruct`: poses in, one JSON result per pose out.

use crate::pose::{interpolate, PoseFile};
use crate::spec::KnotSpec;
use phshape::{
    reconstruct, reconstruct_from, shape_errors, Estimator, Measurements, ModeChoice, NoiseModel,
    OutlierPolicy, PhSpline, ReconstructOptions,
};
use serde::Serialize;

/// What `reconstruct` does with each pose.
#[derive(Clone, Debug)]
pub struct Settings {
    /// Knots whose measured positions are used (the base always anchors).
    pub positions: KnotSpec,
    /// Knots whose measured tangents are used.
    pub tangents: KnotSpec,
    /// Output points uniform in arc length.
    pub samples: usize,
    /// Hard constraints for every used measurement (else the noise-aware estimate).
    pub exact: bool,
    /// Curve model.
    pub mode: ModeChoice,
    /// Marker noise for the noise-aware estimate, mm (default 1).
    pub sigma_position_mm: Option<f64>,
    /// IMU noise for the noise-aware estimate, degrees (default 2.5).
    pub sigma_tangent_deg: Option<f64>,
    /// Extensible segments and their length noise (`None`: lengths hard).
    pub length_noise: Option<LengthNoise>,
    /// Take sensors that fail the outlier test out of the estimate (else only flag them).
    pub reject_outliers: bool,
    /// Per-sensor false-alarm probability of the outlier test.
    pub outlier_significance: f64,
    /// The posterior and the sensor tests of the noise-aware estimate (off: the estimate
    /// alone, fastest, without `std_mm` and `sensors`).
    pub uncertainty: bool,
    /// Stop once a Newton step moves no knot by more than this, mm (0: iterate to the KKT
    /// tolerances; [`ReconstructOptions::shape_tolerance_mm`]).
    pub shape_tolerance_mm: f64,
}

/// The length noise of extensible segments.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LengthNoise {
    /// One standard deviation in mm, for every segment.
    Millimetres(f64),
    /// One standard deviation as a share of the mean nominal segment length.
    Relative(f64),
}

impl Settings {
    /// The given knot selections with every other setting at its command-line default
    /// (101 samples, noise-aware estimate, automatic model).
    pub fn select(positions: KnotSpec, tangents: KnotSpec) -> Self {
        Self {
            positions,
            tangents,
            samples: 101,
            exact: false,
            mode: ModeChoice::Auto,
            sigma_position_mm: None,
            sigma_tangent_deg: None,
            length_noise: None,
            reject_outliers: false,
            outlier_significance: phshape::outliers::DEFAULT_SIGNIFICANCE,
            uncertainty: true,
            shape_tolerance_mm: 0.0,
        }
    }

    /// [`Settings::select`] from spec strings such as `"all"` or `"1,2,4"`.
    ///
    /// # Panics
    /// If a spec does not parse (for fixed specs in examples and tests).
    pub fn parse(positions: &str, tangents: &str) -> Self {
        Self::select(
            positions.parse().expect("a valid knot spec"),
            tangents.parse().expect("a valid knot spec"),
        )
    }

    /// Checks the settings; errors name a bad sigma or significance.
    pub fn validate(&self) -> anyhow::Result<()> {
        self.options(1.0).map(drop)
    }

    /// The reconstruction options these settings ask for, for a robot whose mean segment
    /// length is `mean_segment_mm`; errors name a bad sigma or significance.
    pub fn options(&self, mean_segment_mm: f64) -> anyhow::Result<ReconstructOptions> {
        let a = self.outlier_significance;
        if !(a > 0.0 && a < 1.0) {
            anyhow::bail!("--outlier-significance: {a} is not a probability between 0 and 1");
        }
        let tolerance = self.shape_tolerance_mm;
        if !(tolerance >= 0.0 && tolerance.is_finite()) {
            anyhow::bail!("--shape-tolerance-mm: {tolerance} is not a length of 0 mm or more");
        }
        Ok(ReconstructOptions {
            mode: self.mode,
            estimator: self.estimator(mean_segment_mm)?,
            outliers: match (self.uncertainty, self.reject_outliers) {
                (false, _) => OutlierPolicy::Ignore,
                (true, true) => OutlierPolicy::Reject { significance: a },
                (true, false) => OutlierPolicy::Flag { significance: a },
            },
            uncertainty: self.uncertainty,
            shape_tolerance_mm: tolerance,
            ..ReconstructOptions::default()
        })
    }

    fn estimator(&self, mean_segment_mm: f64) -> anyhow::Result<Estimator> {
        if self.exact {
            return Ok(Estimator::Exact);
        }
        let mut noise = NoiseModel::default();
        let mut sigma_length_mm = match self.length_noise {
            Some(LengthNoise::Millimetres(mm)) => mm,
            Some(LengthNoise::Relative(share)) => share * mean_segment_mm,
            None => 1.0,
        };
        for (flag, value, target) in [
            (
                "--sigma-position-mm",
                self.sigma_position_mm,
                &mut noise.sigma_position_mm,
            ),
            (
                "--sigma-tangent-deg",
                self.sigma_tangent_deg,
                &mut noise.sigma_tangent_deg,
            ),
            (
                "--sigma-length-mm",
                self.length_noise.map(|_| sigma_length_mm),
                &mut sigma_length_mm,
            ),
        ] {
            if let Some(v) = value {
                if !(v.is_finite() && v > 0.0) {
                    anyhow::bail!("{flag}: {v} is not a positive number");
                }
                *target = v;
            }
        }
        noise.sigma_length_mm = self.length_noise.map(|_| sigma_length_mm);
        Ok(Estimator::NoiseAware(noise))
    }
}

/// Knot data of a result.
#[derive(Clone, Debug, Serialize)]
pub struct KnotsOut {
    /// Arc length of each knot, mm.
    pub arc_length: Vec<f64>,
    /// Reconstructed knot positions, mm.
    pub position: Vec<[f64; 3]>,
    /// Reconstructed unit tangents.
    pub tangent: Vec<[f64; 3]>,
    /// One standard deviation of each knot position per axis, mm (Laplace approximation of
    /// the noise-aware estimate; absent for `--exact`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub std_mm: Option<Vec<[f64; 3]>>,
}

/// Samples of a result.
#[derive(Clone, Debug, Serialize)]
pub struct SamplesOut {
    /// Arc lengths, mm.
    pub arc_length: Vec<f64>,
    /// Positions, mm.
    pub position: Vec<[f64; 3]>,
    /// One standard deviation of each sample position per axis, mm (absent for `--exact`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub std_mm: Option<Vec<[f64; 3]>>,
    /// The covariance of each sample position, mm^2, for figures (not in the JSON).
    #[serde(skip)]
    pub covariance_mm2: Option<Vec<nalgebra::Matrix3<f64>>>,
}

/// The residual test of one sensor.
#[derive(Clone, Debug, Serialize)]
pub struct SensorOut {
    /// `"marker"`, `"imu"` or `"length"`.
    pub sensor: &'static str,
    /// 1-based knot (markers, IMUs) or segment (lengths).
    pub index: usize,
    /// Length of the whitened residual, in sigmas.
    pub normalized_residual: f64,
    /// Chi-square statistic of the residual against the other sensors.
    pub statistic: f64,
    /// Its degrees of freedom (0: the other sensors cannot check this one).
    pub dof: usize,
    /// Probability of so large a statistic from a sound sensor.
    pub p_value: f64,
    /// Share of the sensor's noise visible in its residual.
    pub redundancy: f64,
    /// Failed the test.
    pub outlier: bool,
    /// Left out of the estimate.
    pub rejected: bool,
}

/// The solve report of a result.
#[derive(Clone, Debug, Serialize)]
pub struct ReportOut {
    /// Newton iterations.
    pub iterations: usize,
    /// `"exact"` or `"noise_aware"`.
    pub estimator: &'static str,
    /// Largest violation of a hard constraint (lengths; with `--exact` also the displacements
    /// between seen knots), mm.
    pub max_constraint_residual: f64,
    /// Largest distance between a seen knot and its measured position, mm.
    pub max_position_residual: f64,
    /// Largest tangent residual, degrees.
    pub max_tangent_residual_deg: f64,
    /// Bending energy (eq. 13), mm.
    pub cost: f64,
    /// Wall time of the reconstruction, microseconds.
    pub solve_time_us: f64,
    /// `"planar"` or `"spatial"`.
    pub mode: &'static str,
    /// Scalar constraints.
    pub num_constraints: usize,
    /// Free unknowns after the gauge is fixed.
    pub degrees_of_freedom: usize,
    /// The sensors that failed the outlier test, named (`"IMU at knot 3"`).
    pub outliers: Vec<String>,
    /// The residual test of every sensor (noise-aware estimate).
    pub sensors: Vec<SensorOut>,
    /// Estimated segment lengths, mm (extensible segments only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub estimated_segment_lengths: Option<Vec<f64>>,
    /// One standard deviation of each estimated length, mm (extensible segments only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub segment_length_std_mm: Option<Vec<f64>>,
}

/// Errors against the pose's ground truth.
#[derive(Clone, Debug, Serialize)]
pub struct ErrorsOut {
    /// RMS distance by arc length (eq. 19), mm.
    pub rms_mm: f64,
    /// The same, % of the backbone length.
    pub rms_pct: f64,
    /// Tip distance (eq. 20), mm.
    pub end_knot_mm: f64,
    /// The same, % of the backbone length.
    pub end_knot_pct: f64,
}

/// One pose's result, the JSON contract of `phshape reconstruct`.
#[derive(Clone, Debug, Serialize)]
pub struct PoseResult {
    /// The pose's name (null when unnamed or unreadable).
    pub name: Option<String>,
    /// The frame's time, for sensor time series.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time: Option<f64>,
    /// `converged`, `not_converged`, `infeasible` or `invalid_input`.
    pub status: &'static str,
    /// Why, when not converged.
    pub message: String,
    /// Segment lengths, mm.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub segment_lengths: Option<Vec<f64>>,
    /// Knot data.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub knots: Option<KnotsOut>,
    /// Samples.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub samples: Option<SamplesOut>,
    /// Solve report.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub report: Option<ReportOut>,
    /// Errors against ground truth, when the pose has it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub errors: Option<ErrorsOut>,
}

impl PoseResult {
    /// An `invalid_input` result.
    pub fn invalid(name: Option<String>, message: String) -> Self {
        Self {
            name,
            time: None,
            status: "invalid_input",
            message,
            segment_lengths: None,
            knots: None,
            samples: None,
            report: None,
            errors: None,
        }
    }

    /// Whether the pose was rejected as invalid input.
    pub fn is_invalid(&self) -> bool {
        self.status == "invalid_input"
    }
}

fn array(v: nalgebra::Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// The measurements selected by `settings` from a parsed pose.
pub fn measurements(pose: &PoseFile, settings: &Settings) -> anyhow::Result<Measurements> {
    let num_knots = pose.num_knots();
    for (flag, spec) in [
        ("--positions", &settings.positions),
        ("--tangents", &settings.tangents),
    ] {
        if let Some(k) = spec.out_of_range(num_knots) {
            anyhow::bail!("{flag}: knot {k} does not exist (this pose has knots 1 to {num_knots})");
        }
    }
    let positions = pose.positions()?;
    let tangents = pose.tangents()?;
    let mut m = Measurements::new(pose.segment_lengths.clone())?;
    // The base's position anchors the curve whether or not it is listed.
    if let Some(base) = positions[0] {
        m = m.with_base_position(base)?;
    }
    for (k, p) in positions.iter().enumerate() {
        if let (Some(p), true) = (p, settings.positions.contains(k)) {
            m = m.with_position(k, *p)?;
        }
    }
    for (k, t) in tangents.iter().enumerate() {
        if let (Some(t), true) = (t, settings.tangents.contains(k)) {
            m = m.with_tangent(k, *t)?;
        }
    }
    Ok(m)
}

/// Reconstructs one pose given as JSON text. Never fails: bad input is an `invalid_input`
/// result naming what was wrong.
pub fn run_pose(text: &str, settings: &Settings) -> PoseResult {
    let pose = match PoseFile::parse(text) {
        Ok(pose) => pose,
        Err(e) => return PoseResult::invalid(None, e.to_string()),
    };
    match run_parsed(&pose, settings) {
        Ok(result) => result,
        Err(e) => PoseResult::invalid(pose.name.clone(), format!("{e:#}")),
    }
}

fn run_parsed(pose: &PoseFile, settings: &Settings) -> anyhow::Result<PoseResult> {
    let measurements = measurements(pose, settings)?;
    let ground_truth = pose.ground_truth()?;
    run_measurements(pose.name.clone(), &measurements, ground_truth, settings)
}

/// Reconstructs validated measurements into the JSON contract's result, with errors against
/// `ground_truth` when given.
pub fn run_measurements(
    name: Option<String>,
    measurements: &Measurements,
    ground_truth: Option<crate::pose::GroundTruth>,
    settings: &Settings,
) -> anyhow::Result<PoseResult> {
    solve_measurements(name, measurements, ground_truth, settings, None).map(|(result, _)| result)
}

/// [`run_measurements`], warm-started from `previous` when given, also returning the
/// reconstructed backbone (for the next frame's warm start).
pub fn solve_measurements(
    name: Option<String>,
    measurements: &Measurements,
    ground_truth: Option<crate::pose::GroundTruth>,
    settings: &Settings,
    previous: Option<&PhSpline>,
) -> anyhow::Result<(PoseResult, PhSpline)> {
    let mean_segment_mm = measurements.total_length_mm() / measurements.num_segments() as f64;
    let options = settings.options(mean_segment_mm)?;
    let shape = match previous {
        Some(previous) => reconstruct_from(measurements, &options, previous)?,
        None => reconstruct(measurements, &options)?,
    };
    let spline = &shape.spline;
    let n = spline.num_segments();
    let samples = spline.sample_uniform(settings.samples);
    let total_mm = measurements.total_length_mm();
    let errors = ground_truth.map(|truth| {
        let tip = interpolate(&truth, total_mm);
        let e = shape_errors(spline, &truth, tip).expect("ground truth has stations");
        ErrorsOut {
            rms_mm: e.rms_mm,
            rms_pct: 100.0 * e.rms_mm / total_mm,
            end_knot_mm: e.end_knot_mm,
            end_knot_pct: 100.0 * e.end_knot_mm / total_mm,
        }
    });
    let report = &shape.report;
    let posterior = shape.posterior.as_ref();
    let std_of = |covariances: &[nalgebra::Matrix3<f64>]| {
        covariances
            .iter()
            .map(|c| array(phshape::uncertainty::axis_std(c)))
            .collect()
    };
    let sample_covariances = posterior.map(|p| p.sample_covariances_mm2(settings.samples));
    let extensible = matches!(
        options.estimator,
        Estimator::NoiseAware(NoiseModel {
            sigma_length_mm: Some(_),
            ..
        })
    );
    let result = PoseResult {
        name,
        time: None,
        status: report.status.as_str(),
        message: report.message.clone(),
        segment_lengths: Some(measurements.segment_lengths_mm().to_vec()),
        knots: Some(KnotsOut {
            arc_length: spline.knot_arc_lengths_mm().to_vec(),
            position: (0..=n).map(|k| array(spline.knot_position_mm(k))).collect(),
            tangent: (0..=n).map(|k| array(spline.knot_tangent(k))).collect(),
            std_mm: posterior.map(|p| std_of(&p.knot_covariances_mm2())),
        }),
        samples: Some(SamplesOut {
            arc_length: samples.iter().map(|p| p.arc_length_mm).collect(),
            position: samples.iter().map(|p| array(p.position_mm)).collect(),
            std_mm: sample_covariances.as_deref().map(std_of),
            covariance_mm2: sample_covariances,
        }),
        report: Some(ReportOut {
            iterations: report.iterations,
            estimator: report.estimator,
            max_constraint_residual: report.max_constraint_residual_mm,
            max_position_residual: report.max_position_residual_mm,
            max_tangent_residual_deg: report.max_tangent_residual_deg,
            cost: report.cost,
            solve_time_us: report.solve_time.as_secs_f64() * 1e6,
            mode: report.mode.name(),
            num_constraints: report.num_constraints,
            degrees_of_freedom: report.degrees_of_freedom,
            outliers: report.outliers().map(|c| c.sensor.to_string()).collect(),
            sensors: report
                .sensors
                .iter()
                .map(|c| SensorOut {
                    sensor: c.sensor.kind(),
                    index: c.sensor.index() + 1,
                    normalized_residual: c.normalized_residual,
                    statistic: c.statistic,
                    dof: c.dof,
                    p_value: c.p_value,
                    redundancy: c.redundancy,
                    outlier: c.outlier,
                    rejected: c.rejected,
                })
                .collect(),
            estimated_segment_lengths: extensible.then(|| report.segment_lengths_mm.clone()),
            segment_length_std_mm: posterior
                .filter(|_| extensible)
                .map(|p| p.segment_length_std_mm()),
        }),
        errors,
    };
    Ok((result, shape.spline))
}
