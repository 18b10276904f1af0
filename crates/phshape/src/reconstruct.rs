//! Sensors and lengths in, backbone out: the problem is assembled, started, solved and its
//! result checked against every measurement it used.

use crate::error::Error;
use crate::init::{self, initial_guess};
use crate::layout::{Layout, Mode};
use crate::measurements::Measurements;
use crate::outliers::{check_sensors, OutlierPolicy, SensorCheck};
use crate::problem::{Formulation, NoiseModel, ReconstructionProblem, Selection, Sensor};
use crate::solver::{IterationRecord, Problem, SolverOptions, SolverReport, Termination};
use crate::spline::PhSpline;
use crate::uncertainty::Posterior;
use std::time::{Duration, Instant};

/// Which curve model to use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ModeChoice {
    /// Planar when every measurement lies in the x-y plane through the base, else spatial.
    #[default]
    Auto,
    /// Always the planar model (the data must be in the x-y plane).
    Planar,
    /// Always the spatial model (planar data still gives a planar shape).
    Spatial,
}

/// How measurements enter the problem.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Estimator {
    /// Every used measurement is a hard equality constraint (the paper's formulation,
    /// corrected). For exact data; noisy chords and over-determined fusion are infeasible.
    Exact,
    /// Segment lengths hard, measurements as residuals whitened by their noise, the bending
    /// energy as a prior (method note 3.3): always feasible. The default.
    NoiseAware(NoiseModel),
}

impl Default for Estimator {
    fn default() -> Self {
        Estimator::NoiseAware(NoiseModel::default())
    }
}

impl Estimator {
    /// `"exact"` or `"noise_aware"`.
    pub const fn name(&self) -> &'static str {
        match self {
            Estimator::Exact => "exact",
            Estimator::NoiseAware(_) => "noise_aware",
        }
    }
}

/// Settings of a reconstruction.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReconstructOptions {
    /// Curve model.
    pub mode: ModeChoice,
    /// Exact constraints or the noise-aware estimate.
    pub estimator: Estimator,
    /// Newton/SQP settings, in the problem's scaled units (lengths divided by the mean
    /// segment length).
    pub solver: SolverOptions,
    /// Per-sensor residual tests of the noise-aware estimate, and whether a faulty sensor is
    /// taken out (default: test at significance 1e-3 and report, keep every sensor).
    pub outliers: OutlierPolicy,
    /// Keep the Laplace posterior of the noise-aware estimate in
    /// [`Reconstruction::posterior`] (for knot and sample uncertainties), even without
    /// outlier tests.
    pub uncertainty: bool,
    /// Stop as converged once a full Newton step moves no knot by more than this, mm
    /// ([`SolverOptions::shape_tolerance`]); `0` (the default) iterates to the KKT
    /// tolerances. With noisy sensors the coefficients keep travelling along directions the
    /// shape hardly depends on (the prior's parametrization of the curve), and the last
    /// iterations of a tracked frame move the knots by hundredths of a millimetre: 0.01 mm
    /// saves 16-19 % of them at N = 25-100, the knots within 0.02 mm of the
    /// converged ones (`docs/performance-history.md`). Applies to the estimate's solves, not to the
    /// refits of the sensor tests.
    pub shape_tolerance_mm: f64,
}

/// How a reconstruction ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// Every constraint is met to tolerance and the shape is a stationary point of the energy
    /// (with [`ReconstructOptions::shape_tolerance_mm`]: the last Newton step moved no knot by
    /// more than it).
    Converged,
    /// The solver stopped before convergence; the shape is the last iterate.
    NotConverged,
    /// The constraints cannot all be met (inconsistent or over-determined data); the shape is
    /// the iterate of least violation found.
    Infeasible,
}

impl Status {
    /// `"converged"`, `"not_converged"` or `"infeasible"`, as in the CLI's JSON.
    pub const fn as_str(self) -> &'static str {
        match self {
            Status::Converged => "converged",
            Status::NotConverged => "not_converged",
            Status::Infeasible => "infeasible",
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What the solve did and how well the result meets the measurements.
///
/// Every field is reliable for every status: residuals are measured on the returned spline.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// How the solve ended.
    pub status: Status,
    /// One sentence on why (empty when converged).
    pub message: String,
    /// The model used.
    pub mode: Mode,
    /// Newton iterations over all stages.
    pub iterations: usize,
    /// The estimator used.
    pub estimator: &'static str,
    /// Largest violation of a hard constraint, mm: `|L_i - l_i|`, and for the exact estimator
    /// the displacement error between consecutive seen knots.
    pub max_constraint_residual_mm: f64,
    /// Largest distance between a seen knot and its measured position, mm.
    pub max_position_residual_mm: f64,
    /// Largest angle between a measured tangent and the curve's, degrees (0 without tangents).
    pub max_tangent_residual_deg: f64,
    /// The bending energy of eq. 13 at the result, mm.
    pub cost: f64,
    /// Number of scalar equality constraints.
    pub num_constraints: usize,
    /// Free unknowns of the model after the gauge is fixed.
    pub degrees_of_freedom: usize,
    /// Wall time of the whole reconstruction (assembly, start, solve, checks).
    pub solve_time: Duration,
    /// Every Newton iteration of every stage, when `options.solver.record_history` is set.
    pub history: Vec<IterationRecord>,
    /// The segment lengths of the result, mm: the nominal ones for hard lengths, the
    /// estimated ones for extensible segments.
    pub segment_lengths_mm: Vec<f64>,
    /// The residual test of every sensor the noise-aware estimate weighed (empty for the
    /// exact estimator or [`OutlierPolicy::Ignore`]).
    pub sensors: Vec<SensorCheck>,
}

impl Report {
    /// The sensors found faulty (rejected or only flagged).
    pub fn outliers(&self) -> impl Iterator<Item = &SensorCheck> {
        self.sensors.iter().filter(|c| c.outlier || c.rejected)
    }
}

impl std::fmt::Display for Report {
    /// One line: status, iterations, residuals, cost, time.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} ({} model) in {} iterations, max residual {:.2e} mm / {:.2e} deg, cost {:.6}, {:.1} us",
            self.status,
            self.mode.name(),
            self.iterations,
            self.max_constraint_residual_mm,
            self.max_tangent_residual_deg,
            self.cost,
            self.solve_time.as_secs_f64() * 1e6
        )?;
        if !self.message.is_empty() {
            write!(f, ": {}", self.message)?;
        }
        Ok(())
    }
}

/// A reconstructed backbone and its report.
#[derive(Clone, Debug, PartialEq)]
pub struct Reconstruction {
    /// The backbone.
    pub spline: PhSpline,
    /// How it was found and how well it fits.
    pub report: Report,
    /// The Laplace approximation of the posterior (noise-aware estimate, when outliers are
    /// tested or [`ReconstructOptions::uncertainty`] is set): knot and sample covariances.
    pub posterior: Option<Posterior>,
}

/// An exact solution whose elastic energy exceeds this multiple of the smooth estimate's
/// is a branch artefact (a loop or cusp). Measured on the public shapes: plausible solutions
/// stay within 15 times (a position-only S curve, which wiggles to meet its knots), artefacts
/// are above 10^6 times.
const BRANCH_ENERGY_FACTOR: f64 = 50.0;
/// Alternative starts tried when the smooth start does not converge.
const RESTARTS: usize = 8;
/// Alternative starts tried at least, once one has converged, to compare energies.
const MIN_RESTARTS_AFTER_SUCCESS: usize = 4;
/// Iteration cap of each alternative start.
const RESTART_ITERATIONS: usize = 150;
/// At most this share of the sensors is rejected as outliers.
const MAX_REJECTED_SHARE: f64 = 1.0 / 3.0;

/// Tolerance on `z` for the automatic planar test, relative to the backbone length.
const PLANAR_RELATIVE_TOLERANCE: f64 = 1e-12;

/// Scalar equations of the exact problem in `mode`, and the free unknowns.
fn equation_count(m: &Measurements, mode: Mode) -> (usize, usize) {
    let n = m.num_segments();
    let (axes, tangent_parts, free) = match mode {
        Mode::Planar => (2, 1, 2 * n + 4),
        Mode::Spatial => (3, 2, 4 * n + 7),
    };
    let pairs = m.seen_knots().count().saturating_sub(1);
    let tangents = m.tangent_knots().count();
    (n + axes * pairs + tangent_parts * tangents, free)
}

/// The model for `choice`. `Auto` takes the planar model for data in the x-y plane unless
/// that over-determines it while the spatial one is not (the planar model has `2N + 4`
/// unknowns: with more than four segments it cannot meet every knot position and length at
/// once, and the spatial model then finds the exact shape, leaving the plane if it must).
fn choose_mode(m: &Measurements, choice: ModeChoice, exact: bool) -> Result<Mode, Error> {
    let tolerance_mm = PLANAR_RELATIVE_TOLERANCE * m.total_length_mm();
    match choice {
        ModeChoice::Spatial => Ok(Mode::Spatial),
        ModeChoice::Planar => match m.first_out_of_plane(tolerance_mm) {
            Some(err) => Err(err),
            None => Ok(Mode::Planar),
        },
        ModeChoice::Auto => {
            if !m.is_planar(tolerance_mm) {
                return Ok(Mode::Spatial);
            }
            if !exact {
                return Ok(Mode::Planar);
            }
            let (planar_equations, planar_free) = equation_count(m, Mode::Planar);
            let (spatial_equations, spatial_free) = equation_count(m, Mode::Spatial);
            Ok(
                if planar_equations > planar_free && spatial_equations <= spatial_free {
                    Mode::Spatial
                } else {
                    Mode::Planar
                },
            )
        }
    }
}

/// With exact constraints, a chord longer than the backbone between two consecutive seen
/// knots has no solution.
fn check_chords(m: &Measurements) -> Result<(), Error> {
    let seen: Vec<usize> = m.seen_knots().collect();
    for pair in seen.windows(2) {
        let (from, to) = (pair[0], pair[1]);
        let chord_mm =
            (m.position_mm(to).expect("seen") - m.position_mm(from).expect("seen")).norm();
        let length_mm: f64 = m.segment_lengths_mm()[from..to].iter().sum();
        if chord_mm > length_mm * (1.0 + 1e-12) {
            return Err(Error::ChordTooLong {
                from_knot: from,
                to_knot: to,
                chord_mm,
                length_mm,
            });
        }
    }
    Ok(())
}

struct Stage {
    report: SolverReport,
    history: Vec<IterationRecord>,
    x: Vec<f64>,
    multipliers: Vec<f64>,
    problem: ReconstructionProblem,
}

fn build_problem(
    layout: Layout,
    m: &Measurements,
    unit_mm: f64,
    selection: Selection,
    estimator: &Estimator,
) -> ReconstructionProblem {
    match estimator {
        Estimator::Exact => ReconstructionProblem::exact(layout, m, unit_mm, selection),
        Estimator::NoiseAware(noise) => {
            ReconstructionProblem::map(layout, m, unit_mm, selection, noise)
        }
    }
}

fn solve_stage(problem: ReconstructionProblem, start: &[f64], options: &SolverOptions) -> Stage {
    let mut formulation = Formulation::new(problem);
    let report = formulation.solve(start, options);
    Stage {
        report,
        history: formulation.history().to_vec(),
        x: formulation.solution().to_vec(),
        multipliers: formulation.multipliers().to_vec(),
        problem: formulation.into_problem(),
    }
}

fn run_stage(
    layout: Layout,
    m: &Measurements,
    unit_mm: f64,
    selection: Selection,
    estimator: &Estimator,
    start: &[f64],
    options: &SolverOptions,
) -> Stage {
    let problem = build_problem(layout, m, unit_mm, selection, estimator);
    solve_stage(problem, start, options)
}

/// Reconstructs the backbone from `measurements` (method note, sections 2 and 3).
///
/// With [`Estimator::Exact`] the segment lengths, the displacement between every two
/// consecutive seen knots and the direction of every measured tangent are hard constraints,
/// and the bending energy of eq. 13 is minimized. With [`Estimator::NoiseAware`] (the
/// default) only the lengths are hard; every seen marker (its position relative to the anchor)
/// and every tangent is a residual weighted by its noise, with eq. 13 and the twist of the
/// coefficient pairs as the prior ([`NoiseModel`]).
///
/// The start follows the measured tangents, or tangents estimated at the anchor and the seen
/// knots: for exact constraints the tangent-only solution, for the noise-aware estimate the
/// initial guess along them; without either, the robust Appendix A/B guess.
/// Solutions with loops are rejected in favour of other branches (see `docs/method-notes.md`).
///
/// `Err` for input that cannot be posed (see [`Error`]), or a noise model that cannot weigh it
/// ([`NoiseModel::validate`]); a solve that does not converge or
/// constraints that cannot be met come back as `Ok` with the [`Status`] saying so.
///
/// Each thread keeps the solver workspace of its last solve for its next one (its band
/// factorizations' buffers, a few MB at 100 segments; the results do not depend on it).
/// For frames of one manipulator, [`crate::Tracker`] also keeps the problem and the last
/// factorization, and allocates nothing per frame.
pub fn reconstruct(
    measurements: &Measurements,
    options: &ReconstructOptions,
) -> Result<Reconstruction, Error> {
    reconstruct_with_start(measurements, options, None)
}

/// [`reconstruct`] warm-started from `previous` (typically the last frame's backbone), for
/// tracking: the solve starts from its coefficients instead of the tangent-only stage, which
/// saves iterations and keeps the solution on the same branch from frame to frame. A
/// `previous` of another number of segments, or a spatial one for a planar solve, is ignored.
pub fn reconstruct_from(
    measurements: &Measurements,
    options: &ReconstructOptions,
    previous: &PhSpline,
) -> Result<Reconstruction, Error> {
    reconstruct_with_start(measurements, options, Some(previous))
}

/// The unknown vector of `previous` in `layout` and scaled units, if it fits.
pub(crate) fn warm_start(layout: Layout, previous: &PhSpline, unit_mm: f64) -> Option<Vec<f64>> {
    if previous.num_segments() != layout.num_segments {
        return None;
    }
    let scale = unit_mm.sqrt();
    let planar_fits = |z: &nalgebra::Complex<f64>| z.im.abs() <= 1e-12 * (1.0 + z.re.abs());
    if layout.mode == Mode::Planar && !previous.a().iter().chain(previous.b()).all(planar_fits) {
        return None;
    }
    let mut x = vec![0.0; layout.num_variables()];
    for (k, (a, b)) in previous.a().iter().zip(previous.b()).enumerate() {
        layout.set_coefficient(&mut x, k, a / scale, b / scale);
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The estimate of one set of measurements, before sensor tests.
struct Fit {
    stage: Stage,
    layout: Layout,
    unit_mm: f64,
    iterations: usize,
    history: Vec<IterationRecord>,
    /// Only solutions with loops or cusps were found.
    implausible: bool,
}

impl Fit {
    /// A fit of the same model with another solve (a plausible one), its iterations not
    /// yet counted.
    fn with_stage(&self, stage: Stage) -> Fit {
        Fit {
            stage,
            layout: self.layout,
            unit_mm: self.unit_mm,
            iterations: 0,
            history: Vec::new(),
            implausible: false,
        }
    }
}

/// Start, solve and branch selection (method note 3.4-3.6) for `measurements`.
fn fit(
    measurements: &Measurements,
    options: &ReconstructOptions,
    previous: Option<&PhSpline>,
) -> Result<Fit, Error> {
    let m = measurements;
    let exact = options.estimator == Estimator::Exact;
    let mode = choose_mode(m, options.mode, exact)?;
    if exact {
        check_chords(m)?;
    }
    let layout = Layout {
        mode,
        num_segments: m.num_segments(),
    };
    let unit_mm = m.total_length_mm() / m.num_segments() as f64;
    let solver_options = SolverOptions {
        shape_tolerance: options.shape_tolerance_mm / unit_mm,
        ..options.solver.clone()
    };
    // Exact mode needs two seen knots for a displacement equation; the noise-aware estimate
    // uses any seen marker past the anchor.
    let has_positions = if exact {
        m.seen_knots().nth(1).is_some()
    } else {
        m.seen_knots().any(|k| k > 0)
    };
    let has_tangents = m.tangent_knots().next().is_some();
    let full = Selection {
        positions: has_positions,
        tangents: has_tangents,
    };

    let mut iterations = 0;
    let mut history = Vec::new();
    // A curved start for the measured tangents, or for tangents estimated from the seen
    // knots when there are none: for exact constraints the tangent-only solution (whose
    // energy then tells a plausible solution branch from a loop), for the noise-aware
    // estimate the initial guess along those tangents itself. The estimate's markers move
    // the knots by about the noise from any such start, and its solve from the guess took
    // as many iterations as the seed's and its own together, or fewer (cold N = 3 vision 9
    // -> 8, fusion 7 -> 6, P23 6 -> 5; `docs/performance-history.md`).
    let tangents_only = Selection {
        positions: false,
        tangents: true,
    };
    // A warm start replaces the tangent-only stage.
    let warm = previous.and_then(|p| warm_start(layout, p, unit_mm));
    let warm_started = warm.is_some();
    let tangent_source = if warm.is_some() {
        None
    } else if has_tangents {
        Some(m.clone())
    } else if has_positions {
        // The anchor is a known point of the curve, seen or not.
        let seen: Vec<(usize, nalgebra::Vector3<f64>)> = std::iter::once((0, m.base_position_mm()))
            .chain(
                m.seen_knots()
                    .filter(|&k| k > 0)
                    .map(|k| (k, m.position_mm(k).expect("seen"))),
            )
            .collect();
        let knot_arc_mm = |k: usize| m.segment_lengths_mm()[..k].iter().sum::<f64>();
        let estimated =
            init::tangents_from_positions(&seen, |i, j| knot_arc_mm(j) - knot_arc_mm(i));
        let mut with_estimates = m.clone();
        for (k, t) in estimated {
            with_estimates = with_estimates.with_tangent(k, t)?;
        }
        Some(with_estimates)
    } else {
        None
    };
    let smooth_start = match (warm, tangent_source) {
        (Some(x), _) => x,
        (None, Some(source)) if has_positions && !exact => {
            initial_guess(layout, &source, unit_mm, tangents_only)
        }
        (None, Some(source)) if has_positions => {
            let guess = initial_guess(layout, &source, unit_mm, tangents_only);
            let problem = build_problem(layout, &source, unit_mm, tangents_only, &Estimator::Exact);
            let stage = solve_stage(problem, &guess, &solver_options);
            iterations += stage.report.iterations;
            history.extend(stage.history);
            if stage.report.termination == Termination::Converged {
                stage.x
            } else {
                initial_guess(layout, m, unit_mm, full)
            }
        }
        (None, _) => initial_guess(layout, m, unit_mm, full),
    };
    let spline_of = |x: &[f64]| {
        let (a, b) = layout.coefficients(x, unit_mm.sqrt());
        PhSpline::from_coefficients(a, b, m.base_position_mm())
    };
    // Branch selection (method note 3.6): an exact solution is accepted only if its elastic
    // energy integral kappa^2 ds stays within a factor of the smooth estimate's; beyond
    // that it has a loop or a cusp, an artefact of the Hopf form's sign branches.
    let reference_energy = spline_of(&smooth_start)
        .elastic_energy()
        .max(chord_arc_energy(m))
        .max(1.0 / (100.0 * m.total_length_mm()));
    let energy_limit = BRANCH_ENERGY_FACTOR * reference_energy;
    let plausible = |stage: &Stage| {
        stage.report.termination == Termination::Converged
            && spline_of(&stage.x).elastic_energy() <= energy_limit
    };

    let estimator = &options.estimator;
    let mut stage = run_stage(
        layout,
        m,
        unit_mm,
        full,
        estimator,
        &smooth_start,
        &SolverOptions {
            warm_start: warm_started,
            ..solver_options.clone()
        },
    );
    iterations += stage.report.iterations;
    history.extend_from_slice(&stage.history);
    let over_determined = stage.problem.num_constraints() > stage.problem.degrees_of_freedom();
    let first_plausible = plausible(&stage);
    // A converged solution (of the first solve or of a restart) was rejected as a loop.
    let mut rejected_branch =
        stage.report.termination == Termination::Converged && !first_plausible;
    // Restarts look for another solution branch: for exact constraints whenever the first
    // solve found no plausible solution; for the noise-aware estimate (always feasible) only
    // when it converged to a loop, since a slow solve is not a branch problem.
    let restart = if exact {
        !first_plausible
    } else {
        rejected_branch
    };
    if restart && !over_determined {
        // The smooth start did not lead to a plausible solution: try the other branches and
        // keep the plausible solution of least elastic energy.
        let restart_options = SolverOptions {
            max_iterations: solver_options.max_iterations.min(RESTART_ITERATIONS),
            restore_first: true,
            ..solver_options.clone()
        };
        let mut best: Option<(f64, Stage)> = None;
        for (attempt, start) in init::alternative_starts(layout, &smooth_start, RESTARTS)
            .iter()
            .enumerate()
        {
            let trial = run_stage(layout, m, unit_mm, full, estimator, start, &restart_options);
            iterations += trial.report.iterations;
            history.extend_from_slice(&trial.history);
            if trial.report.termination == Termination::Converged {
                let energy = spline_of(&trial.x).elastic_energy();
                if energy > energy_limit {
                    rejected_branch = true;
                } else if best.as_ref().is_none_or(|(e, _)| energy < *e) {
                    best = Some((energy, trial));
                }
            }
            if best.is_some() && attempt + 1 >= MIN_RESTARTS_AFTER_SUCCESS {
                break;
            }
        }
        if let Some((_, best)) = best {
            stage = best;
            rejected_branch = false;
        }
    }
    // Still rejected: no restart found a plausible solution.
    let implausible = rejected_branch;
    if implausible && exact {
        // Only implausible exact solutions: report the smooth estimate as infeasible.
        stage.x.clone_from(&smooth_start);
        stage.report.termination = Termination::Infeasible;
    }
    Ok(Fit {
        stage,
        layout,
        unit_mm,
        iterations,
        history,
        implausible,
    })
}

/// The measurements without `sensor` (lengths stay).
fn without(m: &Measurements, sensor: Sensor) -> Result<Measurements, Error> {
    match sensor {
        Sensor::Marker { knot } => m.clone().without_position(knot),
        Sensor::Imu { knot } => m.clone().without_tangent(knot),
        Sensor::Length { .. } => Ok(m.clone()),
    }
}

/// The Laplace posterior and the sensor tests of a noise-aware fit.
fn posterior_and_checks(
    fit: &Fit,
    m: &Measurements,
    rejected: &[Sensor],
    significance: Option<f64>,
) -> (Posterior, Vec<SensorCheck>) {
    let stage = &fit.stage;
    let posterior = Posterior::laplace(
        &stage.problem,
        &stage.x,
        &stage.multipliers,
        fit.unit_mm,
        m.base_position_mm(),
    );
    let checks = significance
        .map(|a| {
            check_sensors(
                &stage.problem,
                &stage.x,
                posterior.covariance(),
                rejected,
                a,
            )
        })
        .unwrap_or_default();
    (posterior, checks)
}

/// Takes the worst faulty sensor out of `current` (called when some sensor is an outlier or
/// the fit has a loop): every sensor in turn is left out and the rest estimated from scratch
/// (a faulty sensor also spoils the start); the sensor that disagrees most with the estimate
/// of the others (the largest normal score of its prediction test), if it fails that test,
/// is the one taken out. In the linear case this is Baarda's data snooping; here the
/// re-estimation keeps a large fault from bending the shape it is judged against.
fn reject_worst(
    current: &Fit,
    m: &Measurements,
    options: &ReconstructOptions,
    previous: Option<&PhSpline>,
    rejected: &[Sensor],
    significance: f64,
) -> Result<Option<(Sensor, Fit)>, Error> {
    let forced_mode = match current.layout.mode {
        Mode::Planar => ModeChoice::Planar,
        Mode::Spatial => ModeChoice::Spatial,
    };
    let trial_options = ReconstructOptions {
        mode: forced_mode,
        outliers: OutlierPolicy::Ignore,
        uncertainty: false,
        ..options.clone()
    };
    let mut remaining = m.clone();
    for &s in rejected {
        remaining = without(&remaining, s)?;
    }
    let candidates: Vec<Sensor> = current
        .stage
        .problem
        .sensor_dimensions()
        .into_iter()
        .map(|(s, _)| s)
        .filter(|s| !rejected.contains(s) && !matches!(s, Sensor::Length { .. }))
        .collect();
    let mut best: Option<(f64, Sensor, Fit)> = None;
    let mut iterations = 0;
    let mut history = Vec::new();
    for sensor in candidates {
        let reduced = without(&remaining, sensor)?;
        let Ok(trial) = fit(&reduced, &trial_options, previous) else {
            continue;
        };
        iterations += trial.iterations;
        history.extend_from_slice(&trial.history);
        if trial.implausible || trial.layout != current.layout {
            continue;
        }
        // The same objective over the full sensor set, with this sensor left out.
        let mut problem = current.stage.problem.clone();
        for &s in rejected.iter().chain([&sensor]) {
            problem.reject(s);
        }
        let stage = solve_stage(problem, &trial.stage.x, &options.solver);
        iterations += stage.report.iterations;
        history.extend_from_slice(&stage.history);
        if stage.report.termination != Termination::Converged {
            continue;
        }
        let candidate = current.with_stage(stage);
        let mut now_rejected = rejected.to_vec();
        now_rejected.push(sensor);
        let (_, checks) = posterior_and_checks(&candidate, m, &now_rejected, Some(significance));
        let Some(check) = checks.iter().find(|c| c.sensor == sensor) else {
            continue;
        };
        let score = normal_score(check.statistic, check.dof);
        if check.outlier && best.as_ref().is_none_or(|(b, _, _)| score > *b) {
            best = Some((score, sensor, candidate));
        }
    }
    let Some((_, sensor, mut best)) = best else {
        return Ok(None);
    };
    best.iterations = iterations;
    best.history = history;
    Ok(Some((sensor, best)))
}

/// The Wilson-Hilferty normal score of a chi-square statistic `t` with `dof` degrees of
/// freedom: comparable across dimensions where p-values underflow.
fn normal_score(t: f64, dof: usize) -> f64 {
    if dof == 0 {
        return f64::NEG_INFINITY;
    }
    let d = dof as f64;
    let spread = 2.0 / (9.0 * d);
    ((t / d).cbrt() - (1.0 - spread)) / spread.sqrt()
}

/// The posterior and the sensor tests of a noise-aware fit; with [`OutlierPolicy::Reject`],
/// the worst faulty sensor leaves the estimate while one fails its test (or the fit has a
/// loop), and rejected sensors that agree with the rest at the end come back.
fn test_sensors(
    mut current: Fit,
    m: &Measurements,
    options: &ReconstructOptions,
    previous: Option<&PhSpline>,
) -> Result<(Fit, Posterior, Vec<SensorCheck>), Error> {
    let mut posterior: Posterior;
    let mut sensors: Vec<SensorCheck>;
    let significance = options.outliers.significance();
    let mut rejected: Vec<Sensor> = Vec::new();
    loop {
        let (laplace, checks) = posterior_and_checks(&current, m, &rejected, significance);
        posterior = laplace;
        sensors = checks;
        let (OutlierPolicy::Reject { significance }, true) = (
            options.outliers,
            current.implausible || sensors.iter().any(|c| c.outlier && !c.rejected),
        ) else {
            break;
        };
        let testable = sensors
            .iter()
            .filter(|c| !matches!(c.sensor, Sensor::Length { .. }))
            .count();
        if rejected.len() + 1 > (MAX_REJECTED_SHARE * testable as f64).floor() as usize {
            break;
        }
        match reject_worst(&current, m, options, previous, &rejected, significance)? {
            Some((sensor, next)) => {
                rejected.push(sensor);
                let (iterations, history) = (current.iterations, current.history);
                current = next;
                current.iterations += iterations;
                let mut all = history;
                all.append(&mut current.history);
                current.history = all;
            }
            None => break,
        }
    }
    // A sensor rejected before the worse one it covered for may agree with the rest
    // now: it comes back if its prediction test passes and the estimate stays sound.
    let passing: Vec<Sensor> = sensors
        .iter()
        .filter(|c| c.rejected && !c.outlier)
        .map(|c| c.sensor)
        .collect();
    if !passing.is_empty() {
        let mut problem = current.stage.problem.clone();
        for &s in &passing {
            problem.readmit(s);
        }
        let stage = solve_stage(problem, &current.stage.x, &options.solver);
        let still: Vec<Sensor> = rejected
            .iter()
            .copied()
            .filter(|s| !passing.contains(s))
            .collect();
        let trial = current.with_stage(stage);
        let (laplace, checks) = posterior_and_checks(&trial, m, &still, significance);
        current.iterations += trial.stage.report.iterations;
        current.history.extend_from_slice(&trial.stage.history);
        if trial.stage.report.termination == Termination::Converged
            && !checks.iter().any(|c| c.outlier && !c.rejected)
        {
            posterior = laplace;
            sensors = checks;
            current.stage = trial.stage;
        }
    }
    Ok((current, posterior, sensors))
}

fn reconstruct_with_start(
    measurements: &Measurements,
    options: &ReconstructOptions,
    previous: Option<&PhSpline>,
) -> Result<Reconstruction, Error> {
    let started = Instant::now();
    if let Estimator::NoiseAware(noise) = &options.estimator {
        noise.validate()?;
    }
    let m = measurements;
    let exact = options.estimator == Estimator::Exact;
    let mut current = fit(m, options, previous)?;
    let (mut posterior, mut sensors) = (None, Vec::new());
    if !exact && (options.outliers.significance().is_some() || options.uncertainty) {
        let (tested, laplace, checks) = test_sensors(current, m, options, previous)?;
        (current, posterior, sensors) = (tested, Some(laplace), checks);
    }
    let (layout, unit_mm, implausible) = (current.layout, current.unit_mm, current.implausible);
    let (stage, iterations, history) = (current.stage, current.iterations, current.history);
    let mode = layout.mode;
    let estimator = &options.estimator;
    let spline_of = |x: &[f64]| {
        let (a, b) = layout.coefficients(x, unit_mm.sqrt());
        PhSpline::from_coefficients(a, b, m.base_position_mm())
    };

    let spline = spline_of(&stage.x);
    let (status, mut message) = status_and_message(&stage);
    if implausible {
        message = if exact {
            format!(
                "the exact constraints are met only by shapes with a loop or cusp (elastic energy over {BRANCH_ENERGY_FACTOR} times the smooth estimate's); the smooth estimate is returned"
            )
        } else {
            format!(
                "the estimate bends far more than the data suggest (elastic energy over {BRANCH_ENERGY_FACTOR} times the smooth estimate's, maybe a loop): check the sensors"
            )
        };
    }
    let report = Report {
        status,
        message,
        mode,
        iterations,
        estimator: estimator.name(),
        max_constraint_residual_mm: max_constraint_residual_mm(&spline, m, exact),
        max_position_residual_mm: max_position_residual_mm(&spline, m),
        max_tangent_residual_deg: max_tangent_residual_deg(&spline, m),
        cost: stage.problem.bending_energy(&stage.x) * unit_mm,
        num_constraints: stage.problem.num_constraints(),
        degrees_of_freedom: stage.problem.degrees_of_freedom(),
        solve_time: Duration::ZERO,
        history,
        segment_lengths_mm: spline.segment_lengths_mm(),
        sensors,
    };
    let mut reconstruction = Reconstruction {
        spline,
        report,
        posterior,
    };
    reconstruction.report.solve_time = started.elapsed();
    Ok(reconstruction)
}

fn status_and_message(stage: &Stage) -> (Status, String) {
    let r = &stage.report;
    let worst = r
        .worst_constraint
        .map(|i| format!(", largest at the {}", stage.problem.kind(i)))
        .unwrap_or_default();
    let (m, dof) = (
        stage.problem.num_constraints(),
        stage.problem.degrees_of_freedom(),
    );
    let violation = format!(
        "constraint violation {:.3e} (in units of the mean segment length){worst}",
        r.max_constraint_violation
    );
    if r.termination == Termination::Converged {
        return (Status::Converged, String::new());
    }
    if m > dof {
        return (
            Status::Infeasible,
            format!("{m} exact equations for {dof} free unknowns: the data over-determine the model and are not met exactly ({violation}); use fewer sensors or the noise-aware estimator"),
        );
    }
    match r.termination {
        Termination::Infeasible => (
            Status::Infeasible,
            format!("the exact constraints cannot all be met: the violation stopped falling at a stationary point ({violation})"),
        ),
        Termination::IterationLimit => (
            Status::NotConverged,
            format!("iteration limit reached after {} iterations ({violation})", r.iterations),
        ),
        Termination::Stalled => (
            Status::NotConverged,
            format!("no further progress after {} iterations ({violation})", r.iterations),
        ),
        _ => (
            Status::NotConverged,
            format!("a value became non-finite after {} iterations", r.iterations),
        ),
    }
}

/// The bending the seen chords demand at least: between consecutive seen knots a circular
/// arc of the backbone's length with the measured chord, `integral kappa^2 ds = kappa^2 L`
/// with `chord / L = sin(kappa L / 2) / (kappa L / 2)`.
fn chord_arc_energy(m: &Measurements) -> f64 {
    let seen: Vec<usize> = m.seen_knots().collect();
    seen.windows(2)
        .map(|pair| {
            let (from, to) = (pair[0], pair[1]);
            let length: f64 = m.segment_lengths_mm()[from..to].iter().sum();
            let chord =
                (m.position_mm(to).expect("seen") - m.position_mm(from).expect("seen")).norm();
            let half_angle = init::arc_half_angle(chord / length);
            4.0 * half_angle * half_angle / length
        })
        .sum()
}

fn max_position_residual_mm(spline: &PhSpline, m: &Measurements) -> f64 {
    m.seen_knots()
        .map(|k| (spline.knot_position_mm(k) - m.position_mm(k).expect("seen")).norm())
        .fold(0.0, f64::max)
}

fn max_constraint_residual_mm(spline: &PhSpline, m: &Measurements, exact: bool) -> f64 {
    let actual = spline.segment_lengths_mm();
    let lengths = actual
        .iter()
        .zip(m.segment_lengths_mm())
        .map(|(l, target)| (l - target).abs());
    let seen: Vec<usize> = if exact {
        m.seen_knots().collect()
    } else {
        Vec::new()
    };
    let displacements = seen.windows(2).map(|pair| {
        let (from, to) = (pair[0], pair[1]);
        let measured = m.position_mm(to).expect("seen") - m.position_mm(from).expect("seen");
        let actual = spline.knot_position_mm(to) - spline.knot_position_mm(from);
        (actual - measured).norm()
    });
    lengths.chain(displacements).fold(0.0, f64::max)
}

fn max_tangent_residual_deg(spline: &PhSpline, m: &Measurements) -> f64 {
    m.tangent_knots()
        .map(|k| {
            let measured = m.tangent(k).expect("measured");
            let cos = spline.knot_tangent(k).dot(&measured).clamp(-1.0, 1.0);
            // atan2 form: accurate for tiny angles, unlike acos.
            let sin = spline.knot_tangent(k).cross(&measured).norm();
            sin.atan2(cos).to_degrees()
        })
        .fold(0.0, f64::max)
}
