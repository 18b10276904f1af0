//! Byrd-Omojokun trust-region SQP (Nocedal and Wright, section 18.5) on banded and
//! windowed linear algebra.
//!
//! Each iteration splits the step `d = v + t`:
//!
//! * **normal step** `v`: reduces the linearized violation, `min |c + J v|` within `0.8 Delta`,
//!   by a dogleg between the Cauchy step and the minimum-norm Gauss-Newton step
//!   `-J^T (J J^T + eps I)^{-1} c` (well defined for rank-deficient or over-determined `J`);
//! * **tangential step** `t`: `min (g + W v)^T t + t^T W t / 2` on the null space of `[J; G]`
//!   (constraints and gauge rows) within the rest of the radius: the Newton-KKT step when it
//!   fits and has positive curvature, otherwise Steihaug's projected conjugate gradients,
//!   which follow negative curvature to the boundary instead of needing a positive-definite
//!   `W`. Problems that allow it ([`Problem::shifted_newton`]) first try the Newton step of
//!   `W + delta I`, `delta` growing tenfold from `1e-3 |W|`: with noisy data negative
//!   curvature is common and Steihaug's method needed hundreds of projected products per
//!   step; a shifted step along negative curvature goes to the boundary.
//!
//! When the composite step would be the Newton-KKT step itself (neither part cut), it is
//! found with one solve of the full KKT system for `[-g; -c]` instead
//! ([`SolverOptions::full_space_steps`]): tried at the start and after every accepted full
//! Newton step, taken when the KKT matrix's inertia (from its `L D L^T` pivots) certifies
//! `W` positive definite on the null space of the rows and the step fits the radius.
//!
//! The trial point is the problem's retraction of `x + d` ([`Problem::retract`]; by default
//! `x + d` itself), and the model's Hessian carries the retraction's own second-order term
//! ([`Problem::add_retraction_curvature`]).
//!
//! The step is judged on the merit `f + nu |c|_2` by the ratio of actual to predicted
//! reduction, with a second-order correction against the Maratos effect; multipliers are the
//! least-squares ones at each iterate. The problems that take the faster steps also repeat
//! the correction on a rejected step (while the violation halves), try it on an accepted
//! step whose ratio is too poor to grow the radius, and grow the radius from a ratio of 0.5.
//! With the radius inactive the step is the Newton-KKT step, so convergence is quadratic
//! near a regular solution.
//!
//! Every product and solve goes through [`super::kkt`]: `O(N)` work per iteration for a chain
//! of `N` segments, and no heap allocation once the [`SolverWorkspace`] exists.

use super::hessian::Hessian;
use super::kkt::{LiftedKkt, NormalEquations};
use super::sparse::{dot, max_abs, BandCholesky, RowWindows, SymmetricBand};
use super::{IterationRecord, Problem, SolverOptions, SolverReport, Termination};

/// Share of the radius the normal step may use.
const NORMAL_SHARE: f64 = 0.8;
/// Smallest acceptable ratio of actual to predicted merit reduction.
const ACCEPT_RATIO: f64 = 1e-8;
/// Radius below which (relative to `1 + |x|`) no further progress is possible.
const MIN_RADIUS: f64 = 1e-14;
/// `|J^T c| <= this * |J| |c|`: the violation is (nearly) stationary.
const STATIONARY_VIOLATION: f64 = 1e-3;
/// How far above the optimality tolerance a feasible point may stop when the trust region
/// collapses at the floor of floating point (ill-conditioned constraints).
const FLOOR_FACTOR: f64 = 1e3;
/// The first and the largest shift of `W + delta I` for a Newton step on a Hessian with
/// negative curvature, relative to the Hessian's scale.
const SHIFT_START: f64 = 1e-3;
const SHIFT_END: f64 = 1.0;
/// A shifted Newton step shorter than this share of the radius counts as short.
const SHIFTED_MIN_SHARE: f64 = 0.1;
/// A predicted merit reduction below this times `max(1, |merit|)` is roundoff: nothing left
/// to gain in floating point.
const NEGLIGIBLE_DECREASE: f64 = 1e-14;
/// Iterations without a 0.1 % drop of the violation, at a stationary point of the violation,
/// before an infeasibility verdict.
const STALL_ITERATIONS: usize = 12;
/// A step to the boundary with a ratio of actual to predicted merit reduction above this
/// doubles the radius ...
const GROWTH_RATIO: f64 = 0.75;
/// ... or above this one, for problems that take the faster steps
/// ([`Problem::shifted_newton`]): noisy vision frames at N = 100 otherwise crawled along
/// the prior's valley at ratios of 0.6-0.72 with a fixed radius for a hundred iterations
/// (46.5 -> 31.3 iterations per frame on average).
const EAGER_GROWTH_RATIO: f64 = 0.5;
/// A step whose ratio is below this cuts the radius below the step's length: to
/// [`REJECTED_SHRINK`] of it when the step is rejected, to [`POOR_STEP_SHRINK`] when it is
/// accepted.
const SHRINK_RATIO: f64 = 0.25;
/// The radius after a rejected step, as a share of that step's length.
const REJECTED_SHRINK: f64 = 0.25;
/// The radius after an accepted step with a poor ratio, as a share of that step's length.
/// Noisy tracked frames with markers creep along the prior's curved valley in steps whose
/// ratios fall to 0.1-0.4 and rise again; cutting the radius to a quarter after each such
/// step (as after a rejection) cost them the iterations to grow it back: with a half,
/// noisy vision frames at N = 50-200 take 5-8 % fewer iterations at the default noise
/// (N = 100: 18.9 -> 17.5; N = 25 3 % more), fusion 0-7 % fewer; at twice the noise vision
/// 1-7 %, at half of it 0-4 % (`docs/performance-history.md`, stop 24).
const POOR_STEP_SHRINK: f64 = 0.5;
/// The smallest share of the cold radius `1 + |x|_inf` a warm start begins with.
const WARM_RADIUS_FLOOR: f64 = 1e-3;
/// Second-order corrections tried on a rejected step, for problems that take the faster
/// steps (one for the others, and for an accepted step with a poor ratio).
const SOC_STEPS: usize = 3;
/// A composite step (not the full Newton step) whose trial violation exceeds this many
/// times its linearized one (and the tolerance) takes a second-order correction however
/// good its ratio, for problems that take the faster steps: the noisy frames' first steps
/// are accepted with ratios near 1 and violations of `1e-3`-`4e-2`, which the next,
/// longer step then failed on. Noisy tracked N = 100 vision frames 8.38 -> 8.03
/// iterations, N = 25 6.36 -> 6.20 (against the condition left out); exact frames unchanged (their steps are full Newton
/// steps; corrected, those made N = 100 frames take three iterations for more
/// instructions, `docs/performance-history.md`, stop 29).
const CURVED_VIOLATION: f64 = 10.0;

/// The largest angle (radians) a step may turn a part of the unknowns by, through the
/// problem's retraction ([`Problem::retract`]): the model's `theta^2 / 2` for a rotation's
/// `1 - cos theta` is 9 % off at one radian, 41 % at two, and grows without bound where the
/// rotation is periodic. A step that turns further is scaled back to it. Noisy frames at
/// N = 100 asked for turns of 2-18 radians on their first steps, which the ratio then
/// rejected; with the cut noisy tracked frames take 2-20 % fewer iterations at N = 25-200
/// (`docs/performance-history.md`).
const MAX_STEP_ROTATION: f64 = 1.0;

/// A chord step (the last Hessian and KKT factorization reused at the next iterate) is
/// taken when it is predicted to leave at most this multiple of the tolerances.
///
/// After three accepted full Newton steps `d_{k-2}, d_{k-1}, d_k` whose constants
/// `C = |d_{k-1}| / |d_{k-2}|^2` and `|d_k| / |d_{k-1}|^2` agree within
/// [`CHORD_CONSISTENCY`] (Newton's quadratic phase, seen twice), a step from the
/// factorization `|d_k|` away contracts the residuals by about `C |d_k|` instead of squaring
/// them; when the residuals times that factor are below this multiple of the tolerances, the
/// chord step is taken, for no Hessian and no factorization (12 % of the instructions of an
/// exact N = 3 tracked vision frame). The prediction takes the larger constant, and
/// Newton's constant falls as a solve settles: an exact tracked N = 3 fusion frame's chord,
/// predicted to leave 1.4 times the tolerances, converged (stop 20). A chord that falls
/// short is followed by a Newton step. Where Newton's constant grows along a solve (exact
/// tracked frames at N >= 12: 0.001, 0.3, 0.8 at N = 100 vision) the prediction takes the
/// next constant as grown as much again, `C_k^2 / C_{k-1}`: one predicted from the last two
/// steps alone fell short there, the extrapolated one ends tracked N = 100 vision frames
/// (after the warm chord and two Newton steps), N = 50 vision, N = 12 and 25 fusion with a
/// chord in as many iterations (13.2 instead of 15.5 M instructions at N = 100 vision).
/// Where it falls (the constants of a solve's first steps, far from its quadratic phase) no
/// chord is tried.
const CHORD_PREDICTION: f64 = 3.0;
/// The largest linearized violation of the new rows, as a share of the constraint
/// tolerance, that a full-space chord step may leave; above it the chord's tangential part
/// is projected onto the new rows ([`full_newton_step`]).
const CHORD_MARGIN: f64 = 0.1;
/// The largest ratio of the two Newton constants that counts as agreement.
const CHORD_CONSISTENCY: f64 = 3.0;
/// A full Newton step accepted with a ratio above [`SETTLED_RATIO`] and shorter than this
/// share of the radius it was taken in leaves the iterate *settled*: the model follows the
/// problem as far as the steps go, and the radius does not bind. The next full-space step
/// then keeps the KKT system's local gauge row instead of the whole orbit
/// ([`LiftedKkt::solve_with_local_gauge`]), sparing the orbit's Woodbury correction (two of
/// each factorization's three solves): the two steps differ by a move along the gauge,
/// which changes no shape, and the orbit's use, keeping long steps from drifting along it,
/// is past. Tracked N = 100 vision frames: 26.4 -> 24.7 M instructions, the same
/// iterations (`docs/performance-history.md`, stop 23).
const SETTLED_STEP: f64 = 0.1;
/// See [`SETTLED_STEP`].
const SETTLED_RATIO: f64 = 0.9;

/// A warm chord (the first step of a warm start, from the last solve's factorization) has
/// worked when the next accepted step is at most this share of it and every later one
/// shorter than the one before. Where the data enter the Hessian weakly (markers) it
/// leaves less than a first Newton step does: tracked exact N = 100 vision frames' next
/// steps are 0.004 of it (the Newton step's 0.007-0.018), as it brings the last solution's
/// multipliers; where they enter it strongly (IMUs alone, whose direction forms move with
/// the data) the soft directions' curvature is off: at N = 100 the next step was 0.5-1.2
/// of it, at N = 200 a tenth of it and the one after six times longer (3.5 instead of 3
/// iterations per frame, without the second rule).
const WARM_CHORD_CONTRACTION: f64 = 0.25;
/// The warm starts without the warm chord after its first failure ...
const WARM_CHORD_PAUSE: u32 = 8;
/// ... and after many in a row.
const WARM_CHORD_MAX_PAUSE: u32 = 1024;

/// A workspace's record of its warm chords ([`WARM_CHORD_CONTRACTION`]).
#[derive(Debug, Default)]
struct WarmChord {
    /// Warm starts left to go without the warm chord, and the length of the last pause.
    skip: u32,
    pause: u32,
    /// The last solve's warm chord was accepted, and no step after it grew.
    held: bool,
}

impl WarmChord {
    /// Whether a warm start takes the warm chord, `possible` when there is a factorization to
    /// take it from (a paused chord counts down).
    fn take(&mut self, possible: bool) -> bool {
        if std::mem::replace(&mut self.held, false) {
            self.pause = 0;
        }
        if !possible {
            return false;
        }
        if self.skip > 0 {
            self.skip -= 1;
            return false;
        }
        true
    }

    /// The warm chord fell short: the next warm starts go without it, twice as many as
    /// after the last failure (from [`WARM_CHORD_PAUSE`], at most [`WARM_CHORD_MAX_PAUSE`]).
    fn failed(&mut self) {
        self.held = false;
        self.pause = (2 * self.pause).clamp(WARM_CHORD_PAUSE, WARM_CHORD_MAX_PAUSE);
        self.skip = self.pause;
    }
}

/// Vectors of one length, for the steps.
#[derive(Debug)]
struct Vectors {
    v: Vec<f64>,
    t: Vec<f64>,
    d: Vec<f64>,
    linear: Vec<f64>,
    product: Vec<f64>,
    residual: Vec<f64>,
    direction: Vec<f64>,
    projected: Vec<f64>,
    spare: Vec<f64>,
}

impl Vectors {
    fn new(n: usize) -> Self {
        let z = || vec![0.0; n];
        Self {
            v: z(),
            t: z(),
            d: z(),
            linear: z(),
            product: z(),
            residual: z(),
            direction: z(),
            projected: z(),
            spare: z(),
        }
    }
}

/// All buffers of a solve, sized once for a problem shape and reused across solves.
#[derive(Debug)]
pub struct SolverWorkspace {
    x: Vec<f64>,
    multipliers: Vec<f64>,
    /// `grad f + [J; G]^T y` at `x` for the iterate's multipliers `y` (the least-squares
    /// ones, or after a full Newton step of a warm-chord solve the step's).
    lagrangian_gradient: Vec<f64>,
    gradient: Vec<f64>,
    constraints: Vec<f64>,
    jacobian: RowWindows,
    gauge_rows: RowWindows,
    /// `[J; G]`, the gauge as the constraint: the whole orbit when the problem has one.
    rows: RowWindows,
    /// `[J; G]` with the problem's local gauge rows, for the banded KKT factorization.
    kkt_rows: RowWindows,
    /// The whole gauge orbit direction, when the problem gives one ([`Problem::gauge_orbit`]).
    orbit: Option<Vec<f64>>,
    hessian: Hessian,
    normal: NormalEquations,
    /// Whether `normal` is updated for the current `rows` ([`current_normal`]): after a
    /// full Newton step the iterate's multipliers come from the step, and the normal
    /// equations wait until a step or a correction asks for them.
    normal_current: bool,
    kkt: LiftedKkt,
    /// Whether `kkt` holds a valid factorization for the current iterate.
    kkt_factored: bool,
    warm_chord: WarmChord,
    /// The shift `delta` of the factored KKT system's `W + delta I` (0: `W` itself).
    kkt_shift: f64,
    /// Whether this solve's problem takes the faster steps ([`Problem::shifted_newton`]:
    /// shifted Newton steps, eager radius growth), read when the solve starts (a workspace
    /// may serve several problems of one shape).
    fast_steps: bool,
    /// Shifted Newton steps in a row that were short ([`SHIFTED_MIN_SHARE`]).
    short_shifted: usize,
    /// Whether the last tangential step was the full Newton step (inside the radius);
    /// `vectors.product` then holds `W t`, or, after a full-space step, `step_curvature`
    /// its `t^T W t`.
    newton_full: bool,
    /// Whether the last accepted step left the iterate settled ([`SETTLED_STEP`]).
    gauge_settled: bool,
    /// `t^T W t` of the last full-space step ([`full_newton_step`]).
    step_curvature: f64,
    /// The trust radius of the last solve's final iteration (0 before any solve).
    last_radius: f64,
    /// The unknowns' natural units ([`Problem::unknown_units`]), read when the solve starts;
    /// `scaled`: some unit is not 1.
    units: Vec<f64>,
    scaled: bool,
    /// The rows in natural units (each column divided by its unit) and their normal
    /// equations, for the least-squares multipliers of the convergence test
    /// ([`natural_stationarity`]); made when the problem the workspace is built for scales
    /// its unknowns.
    natural: Option<(RowWindows, NormalEquations)>,
    trial_x: Vec<f64>,
    trial_constraints: Vec<f64>,
    correction_constraints: Vec<f64>,
    /// Scratch of the row count of `[J; G]`, two of them.
    row_scratch: Vec<f64>,
    row_values: Vec<f64>,
    /// Scratch of the constraint count.
    constraint_scratch: Vec<f64>,
    vectors: Vectors,
    restoration: SymmetricBand,
    restoration_factor: BandCholesky,
    history: Vec<IterationRecord>,
}

/// The parts of a workspace whose buffers are the largest (a one-shot N = 100 solve's
/// band factorizations and their plans, a few MB), handed from one workspace to the next
/// by [`SolverWorkspace::renew`].
#[derive(Default)]
struct LargeParts {
    normal: NormalEquations,
    natural: NormalEquations,
    kkt: LiftedKkt,
    restoration_factor: BandCholesky,
}

impl SolverWorkspace {
    /// Buffers for `problem`'s dimensions and sparsity.
    pub fn new(problem: &impl Problem) -> Self {
        Self::with_parts(problem, LargeParts::default())
    }

    /// A workspace for `problem` in this one's largest buffers: what [`Self::new`] makes,
    /// solving as a new one does (no factorization, plan or start of this one's solves is
    /// kept; a row ordering only where the rows' windows are the same), without the
    /// allocations. One-shot solves take it: allocating and freeing those buffers cost
    /// them page faults, up to half their time at N = 100.
    pub fn renew(self, problem: &impl Problem) -> Self {
        let mut parts = LargeParts {
            normal: self.normal,
            natural: self.natural.map(|(_, natural)| natural).unwrap_or_default(),
            kkt: self.kkt,
            restoration_factor: self.restoration_factor,
        };
        parts.normal.forget_factorization();
        parts.natural.forget_factorization();
        parts.kkt.forget();
        Self::with_parts(problem, parts)
    }

    fn with_parts(problem: &impl Problem, parts: LargeParts) -> Self {
        let LargeParts {
            mut normal,
            natural: mut natural_normal,
            mut kkt,
            mut restoration_factor,
        } = parts;
        let (n, m, g) = (
            problem.num_variables(),
            problem.num_constraints(),
            problem.num_gauge_rows(),
        );
        let jacobian = problem.jacobian_pattern();
        let gauge_rows = problem.gauge_pattern();
        assert_eq!(
            (jacobian.nrows(), gauge_rows.nrows()),
            (m, g),
            "patterns of another shape"
        );
        let orbit = (g == 1 && problem.has_gauge_orbit()).then(|| vec![0.0; n]);
        let windows = |whole_orbit: bool| {
            (0..m)
                .map(|i| (jacobian.window(i).0, jacobian.window(i).1.len()))
                .chain((0..g).map(|i| {
                    if whole_orbit {
                        (0, n)
                    } else {
                        (gauge_rows.window(i).0, gauge_rows.window(i).1.len())
                    }
                }))
                .collect::<Vec<_>>()
        };
        let rows = RowWindows::new(n, windows(orbit.is_some()));
        let kkt_rows = RowWindows::new(n, windows(false));
        let restoration_band = kkt_rows.max_window().saturating_sub(1);
        let hessian = problem.hessian_pattern();
        normal.prepare(&rows, usize::from(orbit.is_some()));
        let mut units = vec![1.0; n];
        problem.unknown_units(&mut units);
        let natural = units.iter().any(|&u| u != 1.0).then(|| {
            natural_normal.prepare_as(&normal, &rows, usize::from(orbit.is_some()));
            (rows.clone(), natural_normal)
        });
        kkt.prepare(&hessian, &kkt_rows, orbit.is_some());
        let restoration = SymmetricBand::zeros(n, restoration_band);
        restoration_factor.prepare(&restoration);
        Self {
            x: vec![0.0; n],
            multipliers: vec![0.0; m],
            lagrangian_gradient: vec![0.0; n],
            gradient: vec![0.0; n],
            constraints: vec![0.0; m],
            jacobian,
            gauge_rows,
            rows,
            kkt_rows,
            orbit,
            hessian,
            normal,
            normal_current: false,
            kkt,
            kkt_factored: false,
            warm_chord: WarmChord::default(),
            kkt_shift: 0.0,
            fast_steps: false,
            short_shifted: 0,
            newton_full: false,
            gauge_settled: false,
            step_curvature: 0.0,
            last_radius: 0.0,
            units,
            scaled: false,
            natural,
            trial_x: vec![0.0; n],
            trial_constraints: vec![0.0; m],
            correction_constraints: vec![0.0; m],
            row_scratch: vec![0.0; m + g],
            row_values: vec![0.0; m + g],
            constraint_scratch: vec![0.0; m],
            vectors: Vectors::new(n),
            restoration_factor,
            restoration,
            history: Vec::new(),
        }
    }

    /// Whether the buffers fit `problem`.
    pub fn fits(&self, problem: &impl Problem) -> bool {
        self.x.len() == problem.num_variables()
            && self.constraints.len() == problem.num_constraints()
            && self.gauge_rows.nrows() == problem.num_gauge_rows()
            && self.hessian.chain.rows().nrows() == problem.num_chain_rows()
            && self.hessian.band.bandwidth()
                >= problem
                    .hessian_bandwidth()
                    .min(self.x.len().saturating_sub(1))
    }

    /// The final iterate of the last solve.
    pub fn solution(&self) -> &[f64] {
        &self.x
    }

    /// The Lagrange multipliers of the last solve.
    pub fn multipliers(&self) -> &[f64] {
        &self.multipliers
    }

    /// The iterations of the last solve, when [`SolverOptions::record_history`] was set.
    pub fn history(&self) -> &[IterationRecord] {
        &self.history
    }
}

impl SolverWorkspace {
    /// `|v_i / u_i|_inf`: the largest entry of a gradient in the unknowns' natural units.
    fn natural_gradient_max(&self, v: &[f64]) -> f64 {
        if !self.scaled {
            return max_abs(v);
        }
        v.iter()
            .zip(&self.units)
            .fold(0.0f64, |m, (v, u)| m.max((v / u).abs()))
    }

    /// `|u_i d_i|_2`: the length of a step in the unknowns' natural units.
    fn natural_step_norm(&self, d: &[f64]) -> f64 {
        d.iter()
            .zip(&self.units)
            .map(|(d, u)| (d * u).powi(2))
            .sum::<f64>()
            .sqrt()
    }
}

fn norm(v: &[f64]) -> f64 {
    dot(v, v).sqrt()
}

/// Index of the largest absolute entry.
fn iamax(v: &[f64]) -> usize {
    let mut best = 0;
    for (i, x) in v.iter().enumerate() {
        if x.abs() > v[best].abs() {
            best = i;
        }
    }
    best
}

/// The `s >= 0` with `|t + s p| = radius`.
fn to_boundary(t: &[f64], p: &[f64], radius: f64) -> f64 {
    let (a, b, c) = (dot(p, p), 2.0 * dot(t, p), dot(t, t) - radius * radius);
    if a == 0.0 {
        return 0.0;
    }
    (-b + (b * b - 4.0 * a * c).max(0.0).sqrt()) / (2.0 * a)
}

/// Brings the normal equations up to the iterate's rows when [`evaluate`] left them (a
/// full Newton step's multipliers stood in for their least-squares ones).
fn current_normal(ws: &mut SolverWorkspace) {
    if !ws.normal_current {
        ws.normal.update(&ws.rows, usize::from(ws.orbit.is_some()));
        ws.normal_current = true;
    }
}

/// The dogleg normal step for `min |c + J v|` within `radius`, into `ws.vectors.v`.
fn normal_step(ws: &mut SolverWorkspace, radius: f64) {
    ws.vectors.v.fill(0.0);
    if ws.constraints.is_empty() || max_abs(&ws.constraints) == 0.0 {
        return;
    }
    current_normal(ws);
    let vec = &mut ws.vectors;
    ws.normal
        .min_norm_correction(&ws.rows, &ws.constraints, &mut vec.v, &mut ws.row_scratch);
    let newton_norm = norm(&vec.v);
    let linearized = |jv: &[f64], scale: f64| -> f64 {
        jv.iter()
            .zip(&ws.constraints)
            .map(|(j, c)| (c + scale * j).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    ws.jacobian.mul_vec(&vec.v, &mut ws.constraint_scratch);
    let newton_violation = linearized(&ws.constraint_scratch, 1.0);
    let norm_c = norm(&ws.constraints);
    if newton_norm <= radius && newton_violation <= 0.5 * norm_c {
        return;
    }
    // Steepest descent of |c + J v|^2 / 2 and its Cauchy point.
    let steepest = &mut vec.spare;
    steepest.fill(0.0);
    ws.jacobian.tr_mul_vec_add(&ws.constraints, 1.0, steepest);
    ws.jacobian.mul_vec(steepest, &mut ws.constraint_scratch);
    let denominator = dot(&ws.constraint_scratch, &ws.constraint_scratch);
    if denominator == 0.0 {
        vec.v.fill(0.0);
        return;
    }
    let scale = -dot(steepest, steepest) / denominator;
    let cauchy_norm = scale.abs() * norm(steepest);
    // The regularized minimum-norm step loses its accuracy when `J` is rank deficient (its
    // range-complement part cancels in roundoff); it is kept only when it beats the Cauchy
    // point on the linearized violation. (`constraint_scratch` still holds `J` times the
    // steepest descent direction.)
    let cauchy_violation = linearized(&ws.constraint_scratch, scale.max(-radius / norm(steepest)));
    let newton_is_better = newton_violation < cauchy_violation;
    if newton_norm <= radius && newton_is_better {
        return;
    }
    if cauchy_norm >= radius || !newton_is_better {
        let cauchy_norm = cauchy_norm.max(radius);
        let s = scale * radius / cauchy_norm;
        for (v, g) in vec.v.iter_mut().zip(steepest.iter()) {
            *v = s * g;
        }
        return;
    }
    // Point on cauchy + s (newton - cauchy) at the boundary; `direction` = newton - cauchy.
    for ((diff, newton), g) in vec.direction.iter_mut().zip(&vec.v).zip(steepest.iter()) {
        *diff = newton - scale * g;
    }
    for (cauchy, g) in vec.projected.iter_mut().zip(steepest.iter()) {
        *cauchy = scale * g;
    }
    let s = to_boundary(&vec.projected, &vec.direction, radius);
    for ((v, c), diff) in vec.v.iter_mut().zip(&vec.projected).zip(&vec.direction) {
        *v = c + s * diff;
    }
}

/// The Newton step of `min r0^T t + t^T W t / 2` on the null space of `A` (the lifted KKT
/// system), into `ws.vectors.t`, when the curvature along it is positive (the common case
/// near a solution); `false` otherwise, for Steihaug's method.
///
/// A Newton step longer than `radius` is cut back along the dogleg from the null-space
/// Cauchy point: along a flat valley the Newton step is long and the Cauchy point short, and
/// truncated conjugate gradients would crawl (hundreds of short steps at N = 50).
///
/// `refactor` is false after a rejected step: the iterate, hence the factorization, is the
/// same. `projected`: the step will be projected onto the null space of the rows with the
/// whole orbit (a chord step's, [`solve`]), which removes its move along the orbit; the
/// system's local gauge row serves as well then, without the orbit's correction (two of
/// the three solves of a factorization's first use: 4 % of a tracked N = 100 vision
/// frame's instructions).
fn newton_tangential_step(
    ws: &mut SolverWorkspace,
    radius: f64,
    refactor: bool,
    projected: bool,
) -> bool {
    if refactor {
        ws.kkt_shift = 0.0;
        ws.kkt_factored = ws
            .kkt
            .factor(&ws.hessian, &ws.kkt_rows, ws.orbit.as_deref());
    }
    let t_norm = loop {
        if !ws.kkt_factored {
            return false;
        }
        let vec = &mut ws.vectors;
        for (r, l) in vec.residual.iter_mut().zip(&vec.linear) {
            *r = -l;
        }
        let solved = if projected && ws.kkt_shift == 0.0 {
            ws.kkt
                .solve_with_local_gauge(&vec.residual, &[], &mut vec.t)
        } else {
            ws.kkt.solve(&vec.residual, &mut vec.t)
        };
        if !solved {
            return false;
        }
        ws.hessian.mul_vec(&vec.t, &mut vec.product);
        let t_sq = dot(&vec.t, &vec.t);
        let true_curvature = dot(&vec.t, &vec.product);
        let curvature = true_curvature + ws.kkt_shift * t_sq;
        let t_norm = t_sq.sqrt();
        // With positive curvature the solve gives `linear . t = -t^T W t < 0`; at a step too
        // short to matter (near convergence) the sign is roundoff, and Steihaug would find the
        // same.
        let negligible = t_norm <= 1e-9 * (1.0 + radius);
        let descent = dot(&vec.linear, &vec.t) < 0.0 || negligible;
        if descent && curvature > 0.0 {
            if ws.kkt_shift > 0.0 && t_norm < SHIFTED_MIN_SHARE * radius {
                // A shifted step far inside the radius: once in a while that is right, twice
                // running the shift is holding the solve back (it crawled for hundreds of
                // iterations on some noisy frames at N = 100), and Steihaug's method uses the
                // room and the negative curvature.
                ws.short_shifted += 1;
                if ws.short_shifted >= 2 {
                    ws.short_shifted = 0;
                    return false;
                }
            } else if ws.kkt_shift > 0.0 {
                ws.short_shifted = 0;
            }
            if ws.kkt_shift > 0.0 && true_curvature <= 0.0 && t_norm > 0.0 {
                // A descent direction of negative curvature: the model falls all the way
                // to the boundary (as Steihaug's method would go).
                let s = radius / t_norm;
                for t in vec.t.iter_mut() {
                    *t *= s;
                }
                return true;
            }
            break t_norm;
        }
        // Negative curvature on the null space: the step of `W + delta I` (Levenberg-
        // Marquardt), delta growing tenfold from a thousandth of `W`'s scale, instead of
        // Steihaug's many projected products.
        let scale = ws.hessian.scale();
        let shift = if ws.kkt_shift == 0.0 {
            SHIFT_START * scale
        } else {
            10.0 * ws.kkt_shift
        };
        if !ws.fast_steps || shift.is_nan() || shift > SHIFT_END * scale {
            return false;
        }
        let n = ws.hessian.dim();
        for i in 0..n {
            ws.hessian.band.add_lower(i, i, shift);
        }
        ws.kkt_factored = ws
            .kkt
            .factor(&ws.hessian, &ws.kkt_rows, ws.orbit.as_deref());
        for i in 0..n {
            ws.hessian.band.add_lower(i, i, -shift);
        }
        ws.kkt_shift = shift;
    };
    let shift = ws.kkt_shift;
    if t_norm <= radius {
        ws.newton_full = true;
        return true;
    }
    // The Cauchy point: steepest descent of the model within the null space.
    current_normal(ws);
    let vec = &mut ws.vectors;
    ws.normal.project(
        &ws.rows,
        &vec.linear,
        &mut vec.residual,
        &mut ws.row_scratch,
    );
    ws.hessian.mul_vec(&vec.residual, &mut vec.product);
    let rr = dot(&vec.residual, &vec.residual);
    let rwr = dot(&vec.residual, &vec.product) + shift * rr;
    if !(rwr > 0.0 && rr > 0.0) {
        return false;
    }
    let cauchy_scale = -rr / rwr;
    let cauchy_norm = cauchy_scale.abs() * rr.sqrt();
    if cauchy_norm >= radius {
        let s = cauchy_scale * radius / cauchy_norm;
        for (t, r) in vec.t.iter_mut().zip(&vec.residual) {
            *t = s * r;
        }
        return true;
    }
    for ((diff, t), r) in vec.direction.iter_mut().zip(&vec.t).zip(&vec.residual) {
        *diff = t - cauchy_scale * r;
    }
    for (c, r) in vec.projected.iter_mut().zip(&vec.residual) {
        *c = cauchy_scale * r;
    }
    let s = to_boundary(&vec.projected, &vec.direction, radius);
    for ((t, c), diff) in vec.t.iter_mut().zip(&vec.projected).zip(&vec.direction) {
        *t = c + s * diff;
    }
    true
}

/// The full-space Newton step, `[W A^T; A 0] [d; y] = -[g; c]` (the gauge rows' part zero),
/// into `ws.vectors` as a tangential step `t = d` after a zero normal step, with its model
/// curvature `d^T W d` in `ws.step_curvature`, when it is the step the composite one would
/// be: the KKT system's
/// inertia certifies that `W` is positive definite on the null space of the rows, and `d`
/// fits the radius. The normal step `v` (the minimum-norm solution of `A v = -c`) is the
/// range-space part of `d` and the Newton tangential step its null-space part, so the
/// composite step is `d` whenever neither is cut; `d` inside the radius is the exact
/// minimizer of the model on the linearized constraints. One KKT solve instead of the
/// normal equations' two and the tangential step's one.
///
/// Factors the KKT system (for the composite step's reuse when `false`).
///
/// With `chord_tolerance`, a chord step instead: the last factorization (of the previous
/// iterate) for `[-grad L; -c]`, `grad L` the Lagrangian gradient at this iterate (see the
/// composite chord step in [`solve`]). Its `d` meets the old rows' linearization; it is
/// taken when the new rows' linearized violation `|c + J d|_inf` is below
/// `chord_tolerance`, as the composite chord step's projection would make it.
fn full_newton_step(ws: &mut SolverWorkspace, radius: f64, chord_tolerance: Option<f64>) -> bool {
    if chord_tolerance.is_none() {
        ws.kkt_shift = 0.0;
        ws.kkt_factored = ws
            .kkt
            .factor(&ws.hessian, &ws.kkt_rows, ws.orbit.as_deref());
    }
    if !ws.kkt_factored || ws.kkt_shift != 0.0 {
        return false;
    }
    let base = match chord_tolerance {
        Some(_) => &ws.lagrangian_gradient,
        None => &ws.gradient,
    };
    let vec = &mut ws.vectors;
    for (r, g) in vec.residual.iter_mut().zip(base) {
        *r = -g;
    }
    for (r, c) in ws.constraint_scratch.iter_mut().zip(&ws.constraints) {
        *r = -c;
    }
    let solved = if ws.gauge_settled {
        ws.kkt
            .solve_with_local_gauge(&vec.residual, &ws.constraint_scratch, &mut vec.t)
    } else {
        ws.kkt
            .solve_with_rows(&vec.residual, &ws.constraint_scratch, &mut vec.t)
    };
    if !solved || !ws.kkt.minimizes_on_null_space() || norm(&vec.t) > radius {
        return false;
    }
    if let Some(tolerance) = chord_tolerance {
        ws.jacobian.mul_vec(&vec.t, &mut ws.constraint_scratch);
        let violation = ws
            .constraint_scratch
            .iter()
            .zip(&ws.constraints)
            .fold(0.0f64, |m, (jd, c)| m.max((c + jd).abs()));
        if violation > tolerance || !violation.is_finite() {
            return false;
        }
    }
    vec.v.fill(0.0);
    // `rhs . t - y . rows` ([`LiftedKkt::rows_work`]): no product with `W`.
    ws.step_curvature = -dot(base, &vec.t) - ws.kkt.rows_work();
    if let (Some(orbit), true) = (&ws.orbit, ws.gauge_settled && ws.kkt.orbit_deferred()) {
        // The local gauge's step less its move along the orbit `o`, so that the steps (and
        // the Newton constants the chords are decided by) stay those of the orbit's gauge.
        // The linearized constraints and the slope are invariant along `o` (`A o = 0`,
        // `grad f . o = 0`); the curvature kept is the local step's, which leaves out
        // `2 alpha (o . l) mu + alpha^2 o^T W o` (`alpha` the move, `l` the local row, `mu`
        // its multiplier): second order near a solution, where `mu` vanishes.
        let along = dot(orbit, &vec.t) / dot(orbit, orbit).max(f64::MIN_POSITIVE);
        for (t, o) in vec.t.iter_mut().zip(orbit) {
            *t -= along * o;
        }
    }
    ws.newton_full = true;
    true
}

/// Steihaug's projected CG for `min r0^T t + t^T W t / 2` on the null space within `radius`,
/// into `ws.vectors.t`.
fn tangential_step(ws: &mut SolverWorkspace, radius: f64) {
    let n = ws.x.len();
    current_normal(ws);
    let vec = &mut ws.vectors;
    vec.t.fill(0.0);
    if radius <= 0.0 {
        return;
    }
    // The residual is kept projected (Gould, Hribar and Nocedal's residual update): its
    // range-space part is irrelevant to a null-space step and would otherwise swamp the
    // projected residual in roundoff.
    ws.normal.project(
        &ws.rows,
        &vec.linear,
        &mut vec.residual,
        &mut ws.row_scratch,
    );
    let mut rz = dot(&vec.residual, &vec.residual);
    if rz == 0.0 {
        return;
    }
    let tolerance = 1e-24 * rz;
    for (p, r) in vec.direction.iter_mut().zip(&vec.residual) {
        *p = -r;
    }
    let curvature_floor = 1e-14 * ws.hessian.scale().max(1e-300);
    for _ in 0..2 * n + 10 {
        ws.hessian.mul_vec(&vec.direction, &mut vec.product);
        let curvature = dot(&vec.direction, &vec.product);
        let p_sq = dot(&vec.direction, &vec.direction);
        let boundary = |t: &mut [f64], p: &[f64]| {
            let s = to_boundary(t, p, radius);
            for (t, p) in t.iter_mut().zip(p) {
                *t += s * p;
            }
        };
        if curvature <= curvature_floor * p_sq {
            boundary(&mut vec.t, &vec.direction);
            return;
        }
        let alpha = rz / curvature;
        let next_sq: f64 = vec
            .t
            .iter()
            .zip(&vec.direction)
            .map(|(t, p)| (t + alpha * p).powi(2))
            .sum();
        if next_sq.sqrt() >= radius {
            boundary(&mut vec.t, &vec.direction);
            return;
        }
        for (t, p) in vec.t.iter_mut().zip(&vec.direction) {
            *t += alpha * p;
        }
        for (r, wp) in vec.residual.iter_mut().zip(&vec.product) {
            *r += alpha * wp;
        }
        ws.normal.project(
            &ws.rows,
            &vec.residual,
            &mut vec.projected,
            &mut ws.row_scratch,
        );
        std::mem::swap(&mut vec.residual, &mut vec.projected);
        let rz_next = dot(&vec.residual, &vec.residual);
        if rz_next <= tolerance {
            break;
        }
        let beta = rz_next / rz;
        for (p, r) in vec.direction.iter_mut().zip(&vec.residual) {
            *p = -r + beta * *p;
        }
        rz = rz_next;
    }
}

/// Evaluates `f`, `grad f`, `c`, `J`, the gauge rows and the least-squares multipliers at
/// `ws.x` (`f` and `c` only without `known`: after an accepted step they are the trial's,
/// already in `ws.constraints`) and factors the normal equations of `[J; G]` (unless they
/// are those of the last factorization: [`NormalEquations::update`]); returns
/// `(f, |c|_inf, |grad f + J^T lambda + G^T mu|_inf)`.
fn evaluate<P: Problem>(
    problem: &P,
    ws: &mut SolverWorkspace,
    known: Option<f64>,
    step_multipliers: bool,
) -> (f64, f64, f64) {
    let x = &ws.x;
    let f = match known {
        Some(f) => f,
        None => {
            problem.constraints(x, &mut ws.constraints);
            problem.objective(x)
        }
    };
    problem.objective_gradient(x, &mut ws.gradient);
    problem.constraint_jacobian(x, &mut ws.jacobian);
    problem.gauge_rows(x, &mut ws.gauge_rows);
    let m = ws.multipliers.len();
    ws.rows.copy_rows_from(&ws.jacobian, 0);
    ws.kkt_rows.copy_rows_from(&ws.jacobian, 0);
    ws.kkt_rows.copy_rows_from(&ws.gauge_rows, m);
    match &mut ws.orbit {
        Some(orbit) => {
            problem.gauge_orbit(x, orbit);
            ws.rows.window_mut(m).1.copy_from_slice(orbit);
        }
        None => ws.rows.copy_rows_from(&ws.gauge_rows, m),
    }
    ws.normal_current = false;
    let optimality = if step_multipliers {
        // The full Newton step's multipliers, set by the caller (off the solution by the
        // square of the step, as the least-squares ones), for no factorization of the
        // normal equations.
        let stationarity = &mut ws.lagrangian_gradient;
        stationarity.copy_from_slice(&ws.gradient);
        ws.jacobian
            .tr_mul_vec_add(&ws.multipliers, 1.0, stationarity);
        ws.natural_gradient_max(&ws.lagrangian_gradient)
    } else {
        least_squares_stationarity(ws)
    };
    (f, max_abs(&ws.constraints), optimality)
}

/// [`least_squares_stationarity`] with the least squares in the unknowns' natural units,
/// `argmin |U^{-1} (grad f + [J; G]^T y)|`, for the convergence test of a feasible iterate:
/// the trust region's units weigh the position unknowns of a lifted problem apart, and its
/// least-squares multipliers are not the natural ones (an exact N = 25 vision frame's
/// stationarity came out at 1.02e-9 with them against a tolerance of 1e-9, 7.3e-10 in
/// natural units, and the frame took a fourth step). Factors a second system of normal
/// equations; where the problem does not scale its unknowns, the same as
/// [`least_squares_stationarity`].
fn natural_stationarity(ws: &mut SolverWorkspace) -> f64 {
    let Some((natural_rows, natural)) = ws.natural.as_mut().filter(|_| ws.scaled) else {
        return least_squares_stationarity(ws);
    };
    for row in 0..ws.rows.nrows() {
        let (start, values) = ws.rows.window(row);
        let (_, out) = natural_rows.window_mut(row);
        for ((o, v), u) in out.iter_mut().zip(values).zip(&ws.units[start..]) {
            *o = v / u;
        }
    }
    natural.update(natural_rows, usize::from(ws.orbit.is_some()));
    let gradient = &mut ws.vectors.spare;
    for ((g, v), u) in gradient.iter_mut().zip(&ws.gradient).zip(&ws.units) {
        *g = v / u;
    }
    let solved = natural.multipliers(natural_rows, gradient, &mut ws.row_values);
    take_row_values(ws, solved)
}

/// The least-squares multipliers `argmin |grad f + [J; G]^T y|` into `ws.multipliers` (the
/// rows' part), and the Lagrangian gradient with them into `ws.lagrangian_gradient`; returns
/// its largest entry. (Where the normal equations fail, the multipliers are left as they
/// were and the gradient is `grad f`.)
fn least_squares_stationarity(ws: &mut SolverWorkspace) -> f64 {
    current_normal(ws);
    let solved = ws
        .normal
        .multipliers(&ws.rows, &ws.gradient, &mut ws.row_values);
    take_row_values(ws, solved)
}

/// The multipliers of `[J; G]` that a least-squares solve left in `ws.row_values` (when
/// `solved` and finite): their rows' part into `ws.multipliers`, and `grad f + [J; G]^T y`
/// into `ws.lagrangian_gradient` (`grad f` otherwise); returns its largest entry in natural
/// units.
fn take_row_values(ws: &mut SolverWorkspace, solved: bool) -> f64 {
    let m = ws.multipliers.len();
    let stationarity = &mut ws.lagrangian_gradient;
    stationarity.copy_from_slice(&ws.gradient);
    if solved && ws.row_values.iter().all(|v| v.is_finite()) {
        ws.multipliers.copy_from_slice(&ws.row_values[..m]);
        ws.rows.tr_mul_vec_add(&ws.row_values, 1.0, stationarity);
    }
    ws.natural_gradient_max(&ws.lagrangian_gradient)
}

/// Levenberg-Marquardt on `|c(x)|^2 / 2` from `ws.x` (Gauss-Newton matrix `J^T J + G^T G`
/// with Nielsen's damping): the feasibility restoration of [`SolverOptions::restore_first`].
/// Returns the number of steps taken.
fn restore_feasibility<P: Problem>(
    problem: &P,
    ws: &mut SolverWorkspace,
    max_steps: usize,
    tolerance: f64,
) -> usize {
    let mut damping = 1e-6;
    let mut growth = 2.0;
    problem.constraints(&ws.x, &mut ws.constraints);
    let mut violation_sq = dot(&ws.constraints, &ws.constraints);
    let mut steps = 0;
    while steps < max_steps && max_abs(&ws.constraints) > tolerance {
        steps += 1;
        problem.constraint_jacobian(&ws.x, &mut ws.jacobian);
        problem.gauge_rows(&ws.x, &mut ws.gauge_rows);
        let vec = &mut ws.vectors;
        vec.linear.fill(0.0);
        ws.jacobian
            .tr_mul_vec_add(&ws.constraints, 1.0, &mut vec.linear);
        ws.restoration.clear();
        ws.jacobian.add_gram_to(1.0, &mut ws.restoration);
        ws.gauge_rows.add_gram_to(1.0, &mut ws.restoration);
        let scale = ws.restoration.max_diagonal().max(1e-300);
        let mut accepted = false;
        for _ in 0..40 {
            if !ws
                .restoration_factor
                .factor(&ws.restoration, damping * scale)
            {
                damping *= growth;
                growth *= 2.0;
                continue;
            }
            for (s, g) in vec.d.iter_mut().zip(&vec.linear) {
                *s = -g;
            }
            ws.restoration_factor.solve_in_place(&mut vec.d);
            ws.jacobian.mul_vec(&vec.d, &mut ws.constraint_scratch);
            let linearized: f64 = ws
                .constraint_scratch
                .iter()
                .zip(&ws.constraints)
                .map(|(jd, c)| (c + jd).powi(2))
                .sum();
            let predicted = violation_sq - linearized;
            for ((t, x), s) in ws.trial_x.iter_mut().zip(&ws.x).zip(&vec.d) {
                *t = x + s;
            }
            problem.constraints(&ws.trial_x, &mut ws.trial_constraints);
            let trial_sq = dot(&ws.trial_constraints, &ws.trial_constraints);
            let ratio = (violation_sq - trial_sq) / predicted;
            if trial_sq.is_finite() && predicted > 0.0 && ratio > 1e-4 {
                damping *= (1.0 - (2.0 * ratio - 1.0).powi(3)).max(1.0 / 3.0);
                growth = 2.0;
                std::mem::swap(&mut ws.x, &mut ws.trial_x);
                std::mem::swap(&mut ws.constraints, &mut ws.trial_constraints);
                violation_sq = trial_sq;
                accepted = true;
                break;
            }
            damping *= growth;
            growth *= 2.0;
        }
        if !accepted {
            break;
        }
    }
    steps
}

/// `(f, f + penalty |c|)` at `x`, the constraints left in `c`.
fn merit_at<P: Problem>(problem: &P, penalty: f64, x: &[f64], c: &mut [f64]) -> (f64, f64) {
    problem.constraints(x, c);
    let f = problem.objective(x);
    (f, f + penalty * norm(c))
}

/// Minimizes `problem` from `x0`. The solution and multipliers stay in `workspace`.
///
/// Never panics on numerical trouble: the report's termination says what happened. Once
/// `workspace` exists, a solve allocates nothing (unless history is recorded).
///
/// # Panics
/// If `workspace` was built for a problem of another shape or `x0` has the wrong length.
pub fn solve<P: Problem>(
    problem: &P,
    x0: &[f64],
    options: &SolverOptions,
    workspace: &mut SolverWorkspace,
) -> SolverReport {
    assert!(
        workspace.fits(problem),
        "solver workspace built for another problem shape"
    );
    assert_eq!(x0.len(), problem.num_variables(), "x0 has the wrong length");
    let m = problem.num_constraints();
    let ws = workspace;
    ws.x.copy_from_slice(x0);
    ws.history.clear();
    ws.gauge_settled = false;
    ws.short_shifted = 0;
    ws.fast_steps = problem.shifted_newton();
    ws.units.fill(1.0);
    problem.unknown_units(&mut ws.units);
    ws.scaled = ws.units.iter().any(|&u| u != 1.0);
    ws.multipliers.fill(0.0);
    let restoration_steps = if options.restore_first && m > 0 {
        restore_feasibility(
            problem,
            ws,
            options.max_iterations / 2,
            0.1 * options.constraint_tolerance,
        )
    } else {
        0
    };

    let mut radius = 1.0 + max_abs(&ws.x);
    if options.warm_start && ws.last_radius > 0.0 {
        // The previous frame's steps were alike: start where its solve ended (noisy vision
        // frames at N = 100 otherwise spent two rejected steps on the first radius), but not
        // at the floor where a solve that converged by `FLOOR_FACTOR` left it: from there
        // every later frame stalled at its first iteration.
        radius = radius.min(ws.last_radius.max(WARM_RADIUS_FLOOR * radius));
    }
    let mut penalty = 1.0f64;
    let mut best_violation = f64::INFINITY;
    let mut best_violation_iteration = restoration_steps;
    let mut report = SolverReport {
        termination: Termination::IterationLimit,
        iterations: 0,
        objective: f64::NAN,
        max_constraint_violation: f64::NAN,
        worst_constraint: None,
        optimality_residual: f64::NAN,
    };

    let (mut f, mut violation, mut optimality) = evaluate(problem, ws, None, false);
    // After a rejected step the iterate and its multipliers are unchanged: the Hessian and
    // the KKT factorization are reused, and only the steps for the smaller radius are solved.
    let mut fresh = true;
    // The next step is a chord step ([`CHORD_PREDICTION`]); the norms of the last two accepted
    // full Newton steps in a row, and the predicted contraction of a chord step after them.
    let mut chord = false;
    let mut newton_steps = [f64::INFINITY; 2];
    let mut contraction = f64::INFINITY;
    // The next fresh model (or chord step) tries the full-space Newton step first
    // ([`full_newton_step`]): at the start, and after an accepted step that was the full
    // Newton step (after a step the radius cut, the next would mostly not fit either, and
    // the attempt costs a KKT solve).
    let mut try_full = options.full_space_steps;
    // A warm start's first step is a chord step of the last solve's factorization when it
    // left one ([`SolverOptions::warm_start`]): that system is of an iterate a last step
    // (mostly a chord's, below the tolerances) away from this start, with the multipliers of
    // the last problem's solution, and the new data enter its right-hand side. Its step is
    // first order in the data's change as a Newton step is, for no Hessian and no
    // factorization. (Its full-space form would meet the new rows only to the size of the
    // step times the change of the rows: the composite form, projected onto them.)
    let mut warm_chord = ws.warm_chord.take(
        options.warm_start
            && options.chord_steps
            && restoration_steps == 0
            && ws.kkt_factored
            && ws.kkt_shift == 0.0,
    );
    if warm_chord {
        try_full = false;
    }
    // A solve set off by the warm chord takes its full Newton steps' multipliers (below).
    let newton_multipliers = warm_chord;
    // This iteration's step is the warm chord; after it was accepted, the longest next
    // step that keeps it in good standing ([`WARM_CHORD_CONTRACTION`]).
    let mut warm_step = false;
    let mut warm_watch: Option<f64> = None;
    // The iterate is still the start (its models take the start Hessian).
    let mut at_start = true;
    // The last accepted step met the shape tolerance ([`SolverOptions::shape_tolerance`]).
    let mut settled_converged = false;
    // The radius before the last step's update, and after the last update that a measurable
    // merit reduction decided (a step whose predicted reduction was above roundoff).
    let mut radius_before_step = radius;
    let mut measured_radius = radius;
    for iteration in restoration_steps..=options.max_iterations {
        ws.last_radius = radius;
        report.iterations = iteration;
        report.objective = f;
        report.max_constraint_violation = violation;
        report.worst_constraint = (m > 0).then(|| iamax(&ws.constraints));
        report.optimality_residual = optimality;
        if settled_converged {
            report.termination = Termination::Converged;
            return report;
        }
        if !(f.is_finite() && violation.is_finite() && optimality.is_finite()) {
            report.termination = Termination::NumericalFailure;
            return report;
        }
        if violation <= options.constraint_tolerance
            && optimality
                <= options.optimality_tolerance * ws.natural_gradient_max(&ws.gradient).max(1.0)
        {
            // The steps that got here say nothing of the next frame's radius: the last one's
            // ratio, at the last digits of the merit, may have been noise (a noisy N = 3 IMU
            // frame's last step of 1.9e-9 came out at 0.128 and cut the radius to 4.8e-10;
            // the next frame started at the warm floor and spent six steps growing it back),
            // and so is a rejection below roundoff (a noisy N = 3 P23 frame's step of 2.9e-8
            // cut it from 0.81 to 7.2e-9; the next frame took nine iterations instead of four).
            ws.last_radius = radius.max(radius_before_step).max(measured_radius);
            report.termination = Termination::Converged;
            return report;
        }
        if violation < 0.999 * best_violation {
            best_violation = violation;
            best_violation_iteration = iteration;
        }
        let stationary_violation = {
            let jtc = &mut ws.vectors.spare;
            jtc.fill(0.0);
            ws.jacobian.tr_mul_vec_add(&ws.constraints, 1.0, jtc);
            norm(jtc) <= STATIONARY_VIOLATION * ws.jacobian.frobenius_norm() * norm(&ws.constraints)
        };
        let infeasible = violation > options.constraint_tolerance;
        if infeasible
            && stationary_violation
            && iteration - best_violation_iteration >= STALL_ITERATIONS
        {
            report.termination = Termination::Infeasible;
            return report;
        }
        if radius < MIN_RADIUS * (1.0 + max_abs(&ws.x)) {
            // No step improves the merit any more.
            report.termination = if !infeasible
                && optimality
                    <= FLOOR_FACTOR
                        * options.optimality_tolerance
                        * ws.natural_gradient_max(&ws.gradient).max(1.0)
            {
                // Feasible and stationary to what floating point resolves here.
                Termination::Converged
            } else if infeasible && stationary_violation {
                Termination::Infeasible
            } else {
                Termination::Stalled
            };
            return report;
        }
        if iteration == options.max_iterations {
            break;
        }

        if fresh {
            // The residuals in units of their tolerances, which a chord step would
            // contract by `contraction`.
            let left = (violation / options.constraint_tolerance).max(
                optimality
                    / (options.optimality_tolerance
                        * ws.natural_gradient_max(&ws.gradient).max(1.0)),
            );
            chord = options.chord_steps && contraction * left <= CHORD_PREDICTION;
            warm_step = std::mem::replace(&mut warm_chord, false);
            chord |= warm_step;
        }
        if fresh && !chord {
            if at_start {
                problem.start_lagrangian_hessian(
                    &ws.x,
                    &ws.multipliers,
                    options.warm_start,
                    &mut ws.hessian,
                );
            } else {
                problem.lagrangian_hessian(&ws.x, &ws.multipliers, &mut ws.hessian);
            }
            // From a nearby problem's solution the first gradient is the change of the data,
            // not a position on the retraction's curve: that model leaves the term out.
            if !(options.warm_start && at_start) {
                problem.add_retraction_curvature(&ws.x, &ws.lagrangian_gradient, &mut ws.hessian);
            }
        }
        let refactor = std::mem::replace(&mut fresh, false) && !chord;
        ws.newton_full = false;
        let full = if chord {
            // (A tenth of the tolerance for the new rows' linearized violation: the step
            // leaves the rest of the constraints' residual to their curvature.)
            try_full
                && full_newton_step(
                    ws,
                    radius,
                    Some(CHORD_MARGIN * options.constraint_tolerance),
                )
        } else {
            refactor && try_full && full_newton_step(ws, radius, None)
        };
        if !full {
            normal_step(ws, NORMAL_SHARE * radius);
            let vec = &mut ws.vectors;
            ws.hessian.mul_vec(&vec.v, &mut vec.linear);
            // A chord step's system has the last iterate's rows: its right-hand side is the
            // Lagrangian gradient, small near a solution, and not `grad f`, whose multiplier
            // part the old rows would turn into an error of the order of the multipliers.
            // (The new rows give the same Newton step for either.)
            let base = if chord {
                &ws.lagrangian_gradient
            } else {
                &ws.gradient
            };
            for (l, g) in vec.linear.iter_mut().zip(base) {
                *l += g;
            }
            let v_sq = dot(&vec.v, &vec.v);
            let t_radius = (radius * radius - v_sq).max(0.0).sqrt();
            // (A failed full-space step has factored the system already.)
            if !newton_tangential_step(ws, t_radius, refactor && !try_full, chord) {
                tangential_step(ws, t_radius);
            }
        }
        if chord && !full {
            // The old factorization's step is tangent to the old constraints, and the
            // change of their Jacobian turns it into a linearized violation `|d_{k-1}| |t|`
            // (the lifted markers' links are strongly curved: a cold N = 25 vision solve
            // took one more iteration for it). Projected onto the null space of the new
            // rows, `c + J d` is zero as after a Newton step.
            current_normal(ws);
            let vec = &mut ws.vectors;
            ws.normal
                .project(&ws.rows, &vec.t, &mut vec.projected, &mut ws.row_scratch);
            std::mem::swap(&mut vec.t, &mut vec.projected);
            if ws.newton_full {
                ws.hessian.mul_vec(&vec.t, &mut vec.product);
            }
        }
        let vec = &mut ws.vectors;
        for ((d, v), t) in vec.d.iter_mut().zip(&vec.v).zip(&vec.t) {
            *d = v + t;
        }
        // The trial point, and how far it turns the problem's parts: a step that turns by
        // more than the model can follow is scaled back along its own direction (a descent
        // direction of the model) to `MAX_STEP_ROTATION`, and the radius with it. Its
        // predicted reduction below is the shorter step's.
        let turn = problem.retract(&ws.x, &vec.d, &mut ws.trial_x);
        if turn > MAX_STEP_ROTATION {
            let s = MAX_STEP_ROTATION / turn;
            for d in vec.d.iter_mut() {
                *d *= s;
            }
            ws.newton_full = false;
            radius = radius.min(norm(&vec.d));
            problem.retract(&ws.x, &vec.d, &mut ws.trial_x);
        }
        let vec = &mut ws.vectors;

        // Merit f + nu |c| and the predicted reduction of its model.
        let norm_c = norm(&ws.constraints);
        ws.jacobian.mul_vec(&vec.d, &mut ws.constraint_scratch);
        let linearized = ws
            .constraint_scratch
            .iter()
            .zip(&ws.constraints)
            .map(|(jd, c)| (c + jd).powi(2))
            .sum::<f64>()
            .sqrt();
        let curvature = if full && ws.newton_full {
            // The full-space step's `d^T W d`, from its multipliers.
            ws.step_curvature
        } else {
            if ws.newton_full {
                // `W d = W v + W t`: `linear` less the gradient it was built on is `W v`,
                // and the full Newton step left `W t` in `product`.
                let base = if chord {
                    &ws.lagrangian_gradient
                } else {
                    &ws.gradient
                };
                for ((p, l), g) in vec.product.iter_mut().zip(&vec.linear).zip(base) {
                    *p += l - g;
                }
            } else {
                ws.hessian.mul_vec(&vec.d, &mut vec.product);
            }
            dot(&vec.d, &vec.product)
        };
        let quadratic = dot(&ws.gradient, &vec.d) + 0.5 * curvature;
        let feasibility_gain = norm_c - linearized;
        if feasibility_gain > 1e-14 * norm_c.max(1e-300) {
            penalty = penalty.max(1.1 * quadratic / (0.9 * feasibility_gain));
        }
        let predicted = -quadratic + penalty * feasibility_gain;
        let merit = f + penalty * norm_c;
        if !infeasible
            && predicted <= NEGLIGIBLE_DECREASE * merit.abs().max(1.0)
            && optimality
                <= FLOOR_FACTOR
                    * options.optimality_tolerance
                    * ws.natural_gradient_max(&ws.gradient).max(1.0)
        {
            // Feasible, stationary to what floating point resolves here, and the model
            // promises nothing a double can hold: the radius would only shrink to the floor.
            report.termination = Termination::Converged;
            return report;
        }

        let (mut trial_f, trial_merit) =
            merit_at(problem, penalty, &ws.trial_x, &mut ws.trial_constraints);
        // What rounding can move the merit by: 1e-14 of it, and the penalty times the floor
        // of the violation, a hundredth of the constraint tolerance per row (noisy N = 3
        // frames with a penalty of 110 rejected their last Newton step over a violation of
        // 1e-16 rising to 1e-15, and stalled with the radius at the floor).
        let roundoff = 1e-14 * merit.abs().max(1e-300)
            + penalty * 1e-2 * options.constraint_tolerance * (m as f64).sqrt();
        let ratio_of = |trial: f64| {
            if predicted <= roundoff {
                // Nothing left to gain in floating point: accept steps that do not hurt.
                if trial <= merit + roundoff {
                    1.0
                } else {
                    -1.0
                }
            } else {
                (merit - trial) / predicted
            }
        };
        let mut ratio = if trial_merit.is_finite() {
            ratio_of(trial_merit)
        } else {
            -1.0
        };
        let mut corrected = false;
        // A second-order correction, back onto the constraints along the range of J^T, for a
        // rejected step, or (problems that take the faster steps) one too poor to grow the
        // radius: the constraints' curvature is what the linear model misses. Kept if it
        // improves the ratio; a rejected step's is repeated (with the same factorization)
        // while the violation keeps halving. Each correction is solved with this iterate's
        // rows and carried to the trial point ([`Problem::transport`]: a noisy frame's steps
        // turn the coefficient pairs by up to a radian, and the rows turn with them).
        let poor = ws.fast_steps && ratio < EAGER_GROWTH_RATIO;
        // ... and (problems that take the faster steps) a composite step whose violation is
        // mostly the constraints' curvature ([`CURVED_VIOLATION`]), however good its ratio.
        let curved = ws.fast_steps
            && !ws.newton_full
            && norm(&ws.trial_constraints)
                > CURVED_VIOLATION * linearized.max(options.constraint_tolerance);
        if (ratio < ACCEPT_RATIO || poor || curved) && m > 0 && trial_merit.is_finite() {
            let corrections = if ws.fast_steps && ratio < ACCEPT_RATIO {
                SOC_STEPS
            } else {
                1
            };
            current_normal(ws);
            let vec = &mut ws.vectors;
            let point = &mut vec.spare;
            point.copy_from_slice(&ws.trial_x);
            ws.correction_constraints
                .copy_from_slice(&ws.trial_constraints);
            let mut violation_at = norm(&ws.correction_constraints);
            for _ in 0..corrections {
                ws.normal.min_norm_correction(
                    &ws.rows,
                    &ws.correction_constraints,
                    &mut vec.residual,
                    &mut ws.row_scratch,
                );
                problem.transport(&ws.x, &vec.d, &mut vec.residual);
                for (p, c) in point.iter_mut().zip(&vec.residual) {
                    *p += c;
                }
                let (soc_f, soc_merit) =
                    merit_at(problem, penalty, point, &mut ws.correction_constraints);
                if !soc_merit.is_finite() {
                    break;
                }
                if ratio_of(soc_merit) >= ACCEPT_RATIO.max(ratio) {
                    ws.trial_x.copy_from_slice(point);
                    ws.trial_constraints
                        .copy_from_slice(&ws.correction_constraints);
                    trial_f = soc_f;
                    ratio = ratio_of(soc_merit);
                    corrected = true;
                    break;
                }
                let now = norm(&ws.correction_constraints);
                if now > 0.5 * violation_at {
                    break;
                }
                violation_at = now;
            }
        }
        let accepted = ratio >= ACCEPT_RATIO;
        let step_norm = norm(&ws.vectors.d);
        // (The Newton constants of the chord steps in natural units.)
        let natural_step = if ws.scaled {
            ws.natural_step_norm(&ws.vectors.d)
        } else {
            step_norm
        };
        let vec = &mut ws.vectors;
        let grow_at = if ws.fast_steps {
            EAGER_GROWTH_RATIO
        } else {
            GROWTH_RATIO
        };
        radius_before_step = radius;
        if ratio > grow_at && step_norm >= 0.8 * radius {
            radius *= 2.0;
        } else if ratio < SHRINK_RATIO {
            let share = if accepted {
                POOR_STEP_SHRINK
            } else {
                REJECTED_SHRINK
            };
            radius = share * step_norm.min(radius);
        }
        if predicted > roundoff {
            measured_radius = radius;
        }
        if options.record_history {
            ws.history.push(IterationRecord {
                objective: f,
                violation,
                optimality,
                radius,
                penalty,
                step_norm,
                ratio,
                accepted,
                second_order_correction: corrected,
                chord,
                full_space: full,
            });
        }
        if !accepted && chord {
            // The old model failed here: a new one at the same point.
            fresh = true;
        }
        contraction = f64::INFINITY;
        // The warm chord is judged by the steps after it: a solve it set off well takes a
        // much shorter one next (Newton's contraction) and shorter ones after that; else
        // the next warm starts go without it.
        let warm_now = std::mem::replace(&mut warm_step, false);
        let warm_accepted = warm_now && accepted;
        if warm_accepted {
            warm_watch = Some(WARM_CHORD_CONTRACTION * natural_step);
            ws.warm_chord.held = true;
        } else if warm_now || (accepted && warm_watch.is_some_and(|limit| natural_step > limit)) {
            warm_watch = None;
            ws.warm_chord.failed();
        } else if accepted && warm_watch.is_some() {
            warm_watch = Some(natural_step);
        }
        // (An accepted warm chord counts as a Newton step of this solve: its model is the
        // last iterate's, a step away, and it sets off the same quadratic phase.)
        if accepted
            && ws.newton_full
            && !corrected
            && ws.kkt_shift == 0.0
            && (!chord || warm_accepted)
        {
            let [older, last] = newton_steps;
            if older.is_finite() && last.is_finite() {
                let (before, now) = (last / (older * older), natural_step / (last * last));
                if now <= CHORD_CONSISTENCY * before && before <= CHORD_CONSISTENCY * now {
                    contraction = before.max(now) * natural_step;
                } else if now > before {
                    // A growing constant, extrapolated by its last growth.
                    contraction = (now * now / before) * natural_step;
                }
            }
            newton_steps = [last, natural_step];
        } else if accepted || chord {
            newton_steps = [f64::INFINITY; 2];
        }
        ws.gauge_settled = accepted
            && ws.newton_full
            && !corrected
            && ratio > SETTLED_RATIO
            && step_norm < SETTLED_STEP * radius_before_step;
        // In a solve the warm chord set off, a full Newton step's multipliers are the next
        // iterate's. (Elsewhere they are a step behind the least-squares ones: a cold N = 3
        // vision solve took 7 iterations with them instead of 6, the public shapes'
        // noise-aware solves 238 instead of 221, warm one-shot solves at N = 6 and 25 and
        // the first tracked frames after `Tracker::new` one more.)
        let step_multipliers =
            newton_multipliers && accepted && full && ws.newton_full && !corrected;
        let chord_step = std::mem::replace(&mut chord, false);
        if accepted {
            at_start = false;
            try_full = ws.newton_full && options.full_space_steps;
            // A full Newton step that barely moved the solution: the last one needed.
            let settled = options.shape_tolerance > 0.0
                && ws.newton_full
                && problem
                    .shape_change(&ws.x, &vec.d)
                    .is_some_and(|change| change <= options.shape_tolerance);
            // The trial's objective and constraints are those of the new iterate.
            std::mem::swap(&mut ws.x, &mut ws.trial_x);
            std::mem::swap(&mut ws.constraints, &mut ws.trial_constraints);
            if step_multipliers {
                let y = ws.kkt.row_multipliers(ws.x.len(), m);
                if chord_step {
                    // (A chord step solves for the change of the multipliers.)
                    for (l, y) in ws.multipliers.iter_mut().zip(y) {
                        *l += y;
                    }
                } else {
                    ws.multipliers.copy_from_slice(y);
                }
            }
            (f, violation, optimality) = evaluate(problem, ws, Some(trial_f), step_multipliers);
            if step_multipliers
                && violation <= options.constraint_tolerance
                && optimality
                    > options.optimality_tolerance * ws.natural_gradient_max(&ws.gradient).max(1.0)
            {
                // Feasible: the least-squares multipliers, the smallest stationarity, say
                // whether the iterate is the solution (the Newton step's are a step behind:
                // an exact N = 3 fusion frame took a fourth step to pass with them).
                optimality = natural_stationarity(ws);
            }
            fresh = true;
            if settled {
                // Back onto the constraints (the step met them to first order only): a few
                // minimum-norm corrections, each with the normal equations at the new point.
                for _ in 0..3 {
                    if violation <= options.constraint_tolerance {
                        break;
                    }
                    current_normal(ws);
                    let correction = &mut ws.vectors.spare;
                    ws.normal.min_norm_correction(
                        &ws.rows,
                        &ws.constraints,
                        correction,
                        &mut ws.row_scratch,
                    );
                    for (x, c) in ws.x.iter_mut().zip(correction.iter()) {
                        *x += c;
                    }
                    (f, violation, optimality) = evaluate(problem, ws, None, false);
                }
            }
            settled_converged =
                settled && violation <= options.constraint_tolerance && optimality.is_finite();
        }
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    /// min x0^2 + x1^2 s.t. x0^2 - x1 = 1 (quadratic objective and constraint) or an
    /// inconsistent pair of constraints.
    struct Toy {
        inconsistent: bool,
    }

    impl Problem for Toy {
        fn num_variables(&self) -> usize {
            2
        }
        fn num_constraints(&self) -> usize {
            if self.inconsistent {
                2
            } else {
                1
            }
        }
        fn objective(&self, x: &[f64]) -> f64 {
            x[0] * x[0] + x[1] * x[1]
        }
        fn objective_gradient(&self, x: &[f64], g: &mut [f64]) {
            g[0] = 2.0 * x[0];
            g[1] = 2.0 * x[1];
        }
        fn constraints(&self, x: &[f64], c: &mut [f64]) {
            if self.inconsistent {
                c[0] = x[0] * x[0] + x[1] * x[1] - 1.0;
                c[1] = x[0] * x[0] + x[1] * x[1] - 4.0;
            } else {
                c[0] = x[0] * x[0] - x[1] - 1.0;
            }
        }
        fn constraint_jacobian(&self, x: &[f64], j: &mut RowWindows) {
            let rows: &[[f64; 2]] = if self.inconsistent {
                &[[2.0 * x[0], 2.0 * x[1]], [2.0 * x[0], 2.0 * x[1]]]
            } else {
                &[[2.0 * x[0], -1.0]]
            };
            for (r, values) in rows.iter().enumerate() {
                j.window_mut(r).1.copy_from_slice(values);
            }
        }
        fn lagrangian_hessian(&self, _x: &[f64], l: &[f64], h: &mut Hessian) {
            h.clear();
            if self.inconsistent {
                h.band.add_lower(0, 0, 2.0 + 2.0 * (l[0] + l[1]));
                h.band.add_lower(1, 1, 2.0 + 2.0 * (l[0] + l[1]));
            } else {
                h.band.add_lower(0, 0, 2.0 + 2.0 * l[0]);
                h.band.add_lower(1, 1, 2.0);
            }
        }
    }

    #[test]
    fn solves_a_nonconvex_equality_problem_from_far_starts() {
        // Minimizers: x1 = -1/2, x0^2 = 1/2 (f = 3/4), lambda = -1 (grad f + lambda grad c = 0).
        let problem = Toy {
            inconsistent: false,
        };
        let mut ws = SolverWorkspace::new(&problem);
        for start in [[3.0, 4.0], [-5.0, 0.1], [0.01, -3.0], [1e-9, 0.0]] {
            let report = solve(&problem, &start, &SolverOptions::default(), &mut ws);
            assert_eq!(
                report.termination,
                Termination::Converged,
                "{start:?}: {report:?}"
            );
            let x = ws.solution();
            assert!(
                (x[1] + 0.5).abs() < 1e-9 && (x[0].abs() - 0.5f64.sqrt()).abs() < 1e-9,
                "{x:?}"
            );
            assert!(
                (ws.multipliers()[0] + 1.0).abs() < 1e-8,
                "{:?}",
                ws.multipliers()
            );
            assert!(report.iterations < 30, "{report:?}");
        }
    }

    /// [`Toy`] with its second unknown scaled, `x1 = scale z1`, and its unit reported
    /// ([`Problem::unknown_units`]).
    struct ScaledToy {
        scale: f64,
    }

    impl Problem for ScaledToy {
        fn num_variables(&self) -> usize {
            2
        }
        fn num_constraints(&self) -> usize {
            1
        }
        fn objective(&self, z: &[f64]) -> f64 {
            z[0] * z[0] + (self.scale * z[1]).powi(2)
        }
        fn objective_gradient(&self, z: &[f64], g: &mut [f64]) {
            g[0] = 2.0 * z[0];
            g[1] = 2.0 * self.scale * self.scale * z[1];
        }
        fn constraints(&self, z: &[f64], c: &mut [f64]) {
            c[0] = z[0] * z[0] - self.scale * z[1] - 1.0;
        }
        fn constraint_jacobian(&self, z: &[f64], j: &mut RowWindows) {
            j.window_mut(0)
                .1
                .copy_from_slice(&[2.0 * z[0], -self.scale]);
        }
        fn lagrangian_hessian(&self, _z: &[f64], l: &[f64], h: &mut Hessian) {
            h.clear();
            h.band.add_lower(0, 0, 2.0 + 2.0 * l[0]);
            h.band.add_lower(1, 1, 2.0 * self.scale * self.scale);
        }
        fn unknown_units(&self, units: &mut [f64]) {
            units[1] = self.scale;
        }
    }

    /// The solver's tests read a scaled unknown in its natural units: the reported
    /// stationarity is `|U^{-1} (grad f + J^T lambda)|_inf`, and the scaled problem
    /// converges to the unscaled one's solution with its stationarity within the same
    /// tolerance.
    #[test]
    fn scaled_unknowns_are_tested_in_natural_units() {
        for scale in [1.0, 10.0, 0.1] {
            let problem = ScaledToy { scale };
            let mut ws = SolverWorkspace::new(&problem);
            let start = [3.0, 4.0 / scale];
            let first = SolverOptions {
                max_iterations: 0,
                ..SolverOptions::default()
            };
            let report = solve(&problem, &start, &first, &mut ws);
            let lambda = ws.multipliers()[0];
            let stationarity = [
                2.0 * start[0] + lambda * 2.0 * start[0],
                (2.0 * scale * scale * start[1] - lambda * scale) / scale,
            ];
            let natural = stationarity[0].abs().max(stationarity[1].abs());
            assert!(
                (report.optimality_residual - natural).abs() <= 1e-12 * natural,
                "scale {scale}: {} against {natural}",
                report.optimality_residual
            );
            let report = solve(&problem, &start, &SolverOptions::default(), &mut ws);
            assert_eq!(report.termination, Termination::Converged, "{report:?}");
            let z = ws.solution();
            assert!(
                (scale * z[1] + 0.5).abs() < 1e-9 && (z[0].abs() - 0.5f64.sqrt()).abs() < 1e-9,
                "scale {scale}: {z:?}"
            );
            assert!(report.optimality_residual <= 1e-9 * 2.0, "{report:?}");
        }
    }

    /// A warm start after a solve whose trust region collapsed (one that converged at the
    /// floor of floating point) begins from a usable radius: with the collapsed one it
    /// stalled at once, and so did every later frame of a tracker.
    #[test]
    fn a_warm_start_recovers_from_a_collapsed_radius() {
        let problem = Toy {
            inconsistent: false,
        };
        let mut ws = SolverWorkspace::new(&problem);
        let options = SolverOptions::default();
        assert_eq!(
            solve(&problem, &[3.0, 4.0], &options, &mut ws).termination,
            Termination::Converged
        );
        ws.last_radius = 1e-300;
        let warm = SolverOptions {
            warm_start: true,
            ..options
        };
        let report = solve(&problem, &[0.9, 0.2], &warm, &mut ws);
        assert_eq!(report.termination, Termination::Converged, "{report:?}");
        assert!((ws.solution()[1] + 0.5).abs() < 1e-9, "{:?}", ws.solution());
    }

    /// `min -x . t` on the unit circle, `t` at 3 radians, with a retraction that turns `x`
    /// by the step's tangential part: the angles of the points the solver evaluates.
    struct Circle {
        evaluated: std::cell::RefCell<Vec<f64>>,
    }

    const TARGET: f64 = 3.0;

    impl Problem for Circle {
        fn num_variables(&self) -> usize {
            2
        }
        fn num_constraints(&self) -> usize {
            1
        }
        fn objective(&self, x: &[f64]) -> f64 {
            self.evaluated.borrow_mut().push(x[1].atan2(x[0]));
            -(x[0] * TARGET.cos() + x[1] * TARGET.sin())
        }
        fn objective_gradient(&self, _x: &[f64], g: &mut [f64]) {
            g.copy_from_slice(&[-TARGET.cos(), -TARGET.sin()]);
        }
        fn constraints(&self, x: &[f64], c: &mut [f64]) {
            c[0] = x[0] * x[0] + x[1] * x[1] - 1.0;
        }
        fn constraint_jacobian(&self, x: &[f64], j: &mut RowWindows) {
            j.window_mut(0).1.copy_from_slice(&[2.0 * x[0], 2.0 * x[1]]);
        }
        fn lagrangian_hessian(&self, _x: &[f64], l: &[f64], h: &mut Hessian) {
            h.clear();
            h.band.add_lower(0, 0, 2.0 * l[0]);
            h.band.add_lower(1, 1, 2.0 * l[0]);
        }
        fn retract(&self, x: &[f64], d: &[f64], out: &mut [f64]) -> f64 {
            let normal = [-x[1], x[0]];
            let theta = (normal[0] * d[0] + normal[1] * d[1]) / (x[0] * x[0] + x[1] * x[1]);
            let (c, s) = (theta.cos(), theta.sin());
            for i in 0..2 {
                out[i] = c * x[i] + s * normal[i] + (d[i] - theta * normal[i]);
            }
            theta.abs()
        }
        fn shifted_newton(&self) -> bool {
            true
        }
    }

    /// Every point the solver evaluates is turned by at most [`MAX_STEP_ROTATION`] from one
    /// evaluated before it (the iterate its step started from). The first step, along
    /// negative curvature to a radius of 2, asks for two radians.
    #[test]
    fn a_step_turns_by_at_most_a_radian() {
        let problem = Circle {
            evaluated: Default::default(),
        };
        let mut ws = SolverWorkspace::new(&problem);
        let report = solve(&problem, &[1.0, 0.0], &SolverOptions::default(), &mut ws);
        assert_eq!(report.termination, Termination::Converged, "{report:?}");
        let x = ws.solution();
        assert!((x[1].atan2(x[0]) - TARGET).abs() < 1e-6, "{x:?}");
        let angles = problem.evaluated.borrow();
        assert!(angles.len() > 3, "{angles:?}");
        for (k, a) in angles.iter().enumerate().skip(1) {
            let nearest = angles[..k]
                .iter()
                .map(|b| (a - b).abs())
                .fold(f64::INFINITY, f64::min);
            assert!(nearest <= MAX_STEP_ROTATION + 1e-9, "{k}: {angles:?}");
        }
    }

    #[test]
    fn reports_inconsistent_constraints_as_infeasible() {
        let problem = Toy { inconsistent: true };
        let mut ws = SolverWorkspace::new(&problem);
        let report = solve(&problem, &[1.0, 1.0], &SolverOptions::default(), &mut ws);
        assert_eq!(report.termination, Termination::Infeasible, "{report:?}");
        // The least-squares compromise |x|^2 = 2.5 leaves 1.5 on each constraint.
        assert!(
            (report.max_constraint_violation - 1.5).abs() < 1e-3,
            "{report:?}"
        );
    }
}
