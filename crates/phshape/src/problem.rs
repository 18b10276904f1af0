//! The assembled reconstruction problem: bending energy and exact constraints from the
//! measurements, as quadratic forms, behind the solver's [`Problem`] trait.
//!
//! The problem is posed in scaled units: lengths divided by `unit_mm` (the mean segment
//! length), so the coefficients are of order one whatever the robot's size; physical
//! coefficients are the scaled ones times `sqrt(unit_mm)`.

use crate::constraints::{
    bending_energy, curve_energy_terms, direction_coefficients, displacement_and_gradients,
    displacement_between_knots, elastic_energy_nodes, knot_direction, segment_length,
    set_closed_forms, ElasticNode, TwistPrior,
};
use crate::layout::{Layout, Mode};
use crate::measurements::Measurements;
use crate::quadratic::LocalQuadratic;
use crate::solver::{Chain, Hessian, Problem, RowWindows, SymmetricBand, SymmetricSink};
use nalgebra::DMatrix;
use std::cell::RefCell;
use std::sync::Arc;

mod curvature;
mod formulation;
mod lifted;
pub(crate) use formulation::Formulation;
use lifted::LiftedProblem;

/// The local gauge row sits on the first coefficient pair whose norm is at least this share
/// of the largest ([`Problem::gauge_rows`]): a tie-break among nearly equal pairs, not a
/// looser choice (at one half, three exact-sensor P123 rows of the cases table that
/// converged no longer did).
const GAUGE_PAIR_SHARE: f64 = 0.999;

/// With the whole gauge orbit ([`Problem::has_gauge_orbit`]) the local gauge row only anchors
/// the banded factorization, and the orbit's correction makes the step independent of it: the
/// row stays on its pair while that pair's norm is at least this share of the largest.
const ORBIT_ANCHOR_SHARE: f64 = 0.5;

/// What one scalar constraint of the problem stands for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConstraintKind {
    /// `L_i = l_i` for a 0-based segment.
    Length {
        /// 0-based segment index.
        segment: usize,
    },
    /// One coordinate of `p_to - p_from` between two seen knots (0-based).
    Displacement {
        /// Nearer knot.
        from: usize,
        /// Farther knot.
        to: usize,
        /// 0, 1, 2 for x, y, z.
        axis: usize,
    },
    /// One part of the direction form `B alpha - A beta = 0` at a knot.
    Tangent {
        /// 0-based knot index.
        knot: usize,
        /// 0 real part, 1 imaginary part.
        part: usize,
    },
}

impl std::fmt::Display for ConstraintKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        const AXES: [&str; 3] = ["x", "y", "z"];
        match *self {
            ConstraintKind::Length { segment } => write!(f, "length of segment {}", segment + 1),
            ConstraintKind::Displacement { from, to, axis } => {
                write!(
                    f,
                    "{} displacement from knot {} to knot {}",
                    AXES[axis],
                    from + 1,
                    to + 1
                )
            }
            ConstraintKind::Tangent { knot, .. } => write!(f, "tangent at knot {}", knot + 1),
        }
    }
}

/// The data-independent forms of a layout, built once per thread and reused: the segment
/// lengths, displacements and energy terms (assembly dominated the cost of small solves).
/// The forms problems only read are shared with them: the energy terms, and the
/// displacement of every segment, a marker link's when its knot and the one before are
/// seen (building the links' forms was a tenth of a one-shot N = 100 vision solve).
struct Templates {
    lengths: Vec<LocalQuadratic>,
    displacements: Vec<Arc<[LocalQuadratic; 3]>>,
    energy: Arc<[LocalQuadratic]>,
}

impl Templates {
    fn build(layout: Layout) -> Self {
        let segments = 1..=layout.num_segments;
        Self {
            lengths: segments
                .clone()
                .map(|i| segment_length(layout, i))
                .collect(),
            displacements: segments
                .clone()
                .map(|i| Arc::new(displacement_between_knots(layout, i - 1, i)))
                .collect(),
            energy: segments.map(|i| bending_energy(layout, i)).collect(),
        }
    }

    /// The templates of `layout` (cached per thread).
    fn of(layout: Layout) -> std::rc::Rc<Templates> {
        thread_local! {
            static CACHE: std::cell::RefCell<Vec<(Layout, std::rc::Rc<Templates>)>> = const { std::cell::RefCell::new(Vec::new()) };
        }
        CACHE.with(|cache| {
            let mut cache = cache.borrow_mut();
            if let Some((_, t)) = cache.iter().find(|(l, _)| *l == layout) {
                return std::rc::Rc::clone(t);
            }
            let templates = std::rc::Rc::new(Templates::build(layout));
            if cache.len() >= 16 {
                cache.remove(0);
            }
            cache.push((layout, std::rc::Rc::clone(&templates)));
            templates
        })
    }

    /// `p_to - p_from` as three forms: the sum of the segment templates in between (the
    /// template itself for one segment).
    fn displacement(&self, layout: Layout, from: usize, to: usize) -> Arc<[LocalQuadratic; 3]> {
        if to == from + 1 {
            return Arc::clone(&self.displacements[from]);
        }
        let block = layout.mode.block_size();
        let window = |_| LocalQuadratic::zeros(from * block, (to - from + 2) * block);
        let mut forms: [LocalQuadratic; 3] = std::array::from_fn(window);
        for segment in from..to {
            for (form, part) in forms.iter_mut().zip(self.displacements[segment].iter()) {
                form.add_scaled(1.0, part);
            }
        }
        set_closed_forms(layout, to - from, &mut forms);
        Arc::new(forms)
    }
}

/// Which measurements become constraints.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Selection {
    pub positions: bool,
    pub tangents: bool,
}

/// The bending energy used as the prior of the noise-aware estimate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Energy {
    /// Eq. 13, `sum |a_{i-1} - 2 a_i + a_{i+1}|^2 + |b_{i-1} - 2 b_i + b_{i+1}|^2`: an energy of
    /// the coefficients (the paper's).
    #[default]
    Coefficients,
    /// `integral |r''(t)|^2 dt` over every segment: an energy of the curve
    /// ([`crate::constraints::curve_energy_terms`]).
    Curve,
    /// The elastic energy `integral kappa^2 ds` of the curve (a rational function of the
    /// coefficients, by quadrature: [`crate::constraints::elastic_energy_nodes`]), in units
    /// of the inverse mean segment length.
    Elastic,
}

/// One sensor (or nominal segment length) of the noise-aware estimate: what a residual
/// stands for, what the outlier test judges and what can be rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Sensor {
    /// The camera marker at a 0-based knot.
    Marker {
        /// 0-based knot index.
        knot: usize,
    },
    /// The IMU (tangent) at a 0-based knot.
    Imu {
        /// 0-based knot index.
        knot: usize,
    },
    /// The nominal length of a 0-based segment, when segments are extensible.
    Length {
        /// 0-based segment index.
        segment: usize,
    },
}

impl Sensor {
    /// `"marker"`, `"imu"` or `"length"`.
    pub const fn kind(&self) -> &'static str {
        match self {
            Sensor::Marker { .. } => "marker",
            Sensor::Imu { .. } => "imu",
            Sensor::Length { .. } => "length",
        }
    }

    /// The 0-based knot (markers and IMUs) or segment (lengths).
    pub const fn index(&self) -> usize {
        match *self {
            Sensor::Marker { knot } | Sensor::Imu { knot } => knot,
            Sensor::Length { segment } => segment,
        }
    }
}

impl std::fmt::Display for Sensor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Sensor::Marker { knot } => write!(f, "marker at knot {}", knot + 1),
            Sensor::Imu { knot } => write!(f, "IMU at knot {}", knot + 1),
            Sensor::Length { segment } => write!(f, "length of segment {}", segment + 1),
        }
    }
}

/// Measurement noise of the noise-aware (MAP) estimate, one standard deviation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseModel {
    /// Marker position noise per coordinate, mm.
    pub sigma_position_mm: f64,
    /// IMU tangent direction noise, degrees.
    pub sigma_tangent_deg: f64,
    /// Weight of the bending energy (in units of the mean segment length) against the
    /// whitened squared residuals.
    pub energy_weight: f64,
    /// Which bending energy.
    pub energy: Energy,
    /// Weight `mu` of the twist prior `(mu N / 2) sum_{k=0..N} tau_k^2`, with
    /// `tau_k = Im(conj(a_k) a_{k+1} + conj(b_k) b_{k+1})` the twist between neighbouring
    /// coefficient pairs ([`crate::constraints::pair_twist`]), in the units of the whitened
    /// residuals; `0` leaves it out. For pairs of unit norm (the scaled units) `tau_k` is the
    /// phase step between them, so the sum is a discrete `(mu L / 2) integral (dphi/ds)^2 ds`
    /// of the phase's rate along the backbone, the same for every `N`. The spatial model's
    /// pairs can turn by a phase ramp that hardly changes the curve, and without this term
    /// noisy frames spent most of their iterations turning them (`docs/noise-aware.md`, "The
    /// twist prior"). Real coefficients (planar curves) have no twist.
    pub twist_weight: f64,
    /// Segment length noise, mm: `None` keeps every length hard (an inextensible backbone);
    /// `Some(sigma)` makes each length an estimate around its nominal value (extensible
    /// segments), the nominal length a residual like any sensor.
    pub sigma_length_mm: Option<f64>,
}

impl NoiseModel {
    /// `Err` naming the first field that cannot weigh anything: the sigmas (markers, IMUs,
    /// and extensible lengths when set) and the energy weight must be positive and finite,
    /// the twist weight finite and not negative.
    pub fn validate(&self) -> Result<(), crate::Error> {
        // (field, value, whether 0 is allowed)
        let checks = [
            ("sigma_position_mm", self.sigma_position_mm, false),
            ("sigma_tangent_deg", self.sigma_tangent_deg, false),
            ("energy_weight", self.energy_weight, false),
            (
                "sigma_length_mm",
                self.sigma_length_mm.unwrap_or(1.0),
                false,
            ),
            ("twist_weight", self.twist_weight, true),
        ];
        for (what, value, zero_allowed) in checks {
            if !(value.is_finite() && (value > 0.0 || (zero_allowed && value == 0.0))) {
                return Err(crate::Error::InvalidNoiseModel {
                    what,
                    value,
                    expected: if zero_allowed {
                        "a finite number of at least 0"
                    } else {
                        "a positive finite number"
                    },
                });
            }
        }
        Ok(())
    }
}

impl Default for NoiseModel {
    /// 1 mm markers, 2.5 degree IMUs (the BNO055 of the paper), energy weight 10, twist
    /// weight 1.
    ///
    /// The energy is a Gaussian prior on the coefficients whose one hyperparameter, the
    /// weight, was chosen for noisy data (`docs/noise-aware.md`): under the paper's noise with
    /// matched sigmas, weights of 10-100 lower the median error of vision-only and P23
    /// estimates by about a fifth against weight 1, and at weight 10 adding markers to the
    /// IMUs never raises the mean error in any occlusion subset (at weight 1 a single interior
    /// marker on S shapes did, by up to 15 %); 1000 over-smooths S shapes, and below 0.1 some
    /// solves stop converging. The price is bias on exact data: the worst public case goes from 2.8 to
    /// 3.9 mm RMS.
    fn default() -> Self {
        Self {
            sigma_position_mm: 1.0,
            sigma_tangent_deg: 2.5,
            energy_weight: 10.0,
            energy: Energy::Coefficients,
            twist_weight: 1.0,
            sigma_length_mm: None,
        }
    }
}

/// A squared residual term `weight * q(x)^2 / 2` of the noise-aware objective: a sensor's
/// whitened residual, or (without a sensor) a term of the prior.
#[derive(Clone)]
struct Residual {
    form: LocalQuadratic,
    weight: f64,
    sensor: Option<Sensor>,
    /// False once the sensor is rejected as an outlier: the term leaves the objective.
    active: bool,
}

/// Appends `r`'s whitened value and gradient (as the next row of `jacobian`) to `out`.
fn push_whitened(
    r: &Residual,
    x: &[f64],
    jacobian: &mut DMatrix<f64>,
    out: &mut Vec<(Sensor, f64)>,
) {
    let i = out.len();
    let scale = r.weight.sqrt();
    let mut row = vec![0.0; x.len()];
    r.form.add_gradient(x, scale, &mut row);
    for (c, g) in row.iter().enumerate() {
        jacobian[(i, c)] = *g;
    }
    out.push((
        r.sensor.expect("a sensor's residual"),
        scale * r.form.value(x),
    ));
}

/// The camera markers of the noise-aware estimate, as a chain.
///
/// The residual of the marker at knot `k_j` is `p_{k_j}(x) - t_j`, the sum of the segment
/// displacements before it: a form on every earlier coefficient, whose Gauss-Newton term
/// would fill the Hessian. It is written instead through the *links* `g_l(x)`, the
/// displacement between consecutive active markers (local forms): `r_j = sum_{l <= j} g_l -
/// t_j`, so that value, gradient (by a suffix sum of the weighted residuals) and Hessian
/// (band plus [`Chain`]) cost `O(N)`.
#[derive(Clone)]
struct Markers {
    layout: Layout,
    /// Seen knots past the anchor, in order.
    knots: Vec<usize>,
    /// Their positions relative to the anchor, scaled.
    targets: Vec<[f64; 3]>,
    active: Vec<bool>,
    /// `(unit / sigma)^2`, every coordinate.
    weight: f64,
    /// Coordinates per marker: 2 planar, 3 spatial.
    axes: usize,
    /// Per active marker: its index in `knots` and the displacement forms from the previous
    /// active marker's knot (or the curve's start).
    links: Vec<(usize, Arc<[LocalQuadratic; 3]>)>,
    /// The residuals per link and coordinate, then their weighted suffix sums.
    scratch: RefCell<Vec<f64>>,
    /// The links' values at the last point they were evaluated at.
    values: RefCell<LinkValues>,
}

/// The link values `g_l(x)` and gradients per link and coordinate, and the window of `x`
/// they were evaluated on (`window`: the links' columns). A solve asks for them at a trial
/// point (its objective), then, once the step is accepted, at the same point for the
/// gradient and the Hessian (the chain's rows are the link gradients; the lifted problem's
/// link constraints and their Jacobian): each link is evaluated once per point, its three
/// coordinates together in closed form ([`displacement_and_gradients`]). The targets are
/// not part of it (a tracked frame's new targets keep the values).
#[derive(Clone, Debug, Default)]
struct LinkValues {
    values: Vec<f64>,
    /// The link gradients on their windows, one after the other (row `axes * l + a` from
    /// `starts[axes * l + a]`).
    gradients: Vec<f64>,
    starts: Vec<usize>,
    /// `x[window]` when `values` were computed; empty: none are.
    at: Vec<f64>,
    window: std::ops::Range<usize>,
}

impl LinkValues {
    /// Row `row`'s link gradient (its form's window, `len` long).
    fn gradient(&self, row: usize, len: usize) -> &[f64] {
        &self.gradients[self.starts[row]..self.starts[row] + len]
    }
}

impl Markers {
    fn new(layout: Layout, knots: Vec<usize>, targets: Vec<[f64; 3]>, weight: f64) -> Self {
        let axes = match layout.mode {
            Mode::Planar => 2,
            Mode::Spatial => 3,
        };
        let mut markers = Self {
            layout,
            active: vec![true; knots.len()],
            knots,
            targets,
            weight,
            axes,
            links: Vec::new(),
            scratch: RefCell::new(Vec::new()),
            values: RefCell::new(LinkValues::default()),
        };
        markers.relink();
        markers
    }

    fn empty(layout: Layout) -> Self {
        Self::new(layout, Vec::new(), Vec::new(), 0.0)
    }

    /// Rebuilds the links over the active markers (after a rejection or readmission).
    fn relink(&mut self) {
        let templates = Templates::of(self.layout);
        let mut from = 0;
        self.links.clear();
        for (j, &k) in self.knots.iter().enumerate() {
            if self.active[j] {
                self.links
                    .push((j, templates.displacement(self.layout, from, k)));
                from = k;
            }
        }
        self.scratch.borrow_mut().resize(self.links.len() * 3, 0.0);
        let forms = || self.links.iter().flat_map(|(_, forms)| forms.iter());
        let first = forms().map(LocalQuadratic::offset).min();
        let end = forms().map(|f| f.offset() + f.len()).max();
        let values = self.values.get_mut();
        values.window = first.unwrap_or(0)..end.unwrap_or(0);
        values.values.resize(self.links.len() * 3, 0.0);
        values.starts.clear();
        let mut total = 0;
        for (_, forms) in &self.links {
            for form in &forms[..self.axes] {
                values.starts.push(total);
                total += form.len();
            }
        }
        values.gradients.resize(total, 0.0);
        values.at.clear();
        values.at.reserve(values.window.len());
    }

    /// The link values and gradients at `x`, computed unless they are at `x` already.
    fn link_values(&self, x: &[f64]) -> std::cell::RefMut<'_, LinkValues> {
        let a = self.axes;
        let mut cache = self.values.borrow_mut();
        let LinkValues {
            values,
            gradients,
            starts,
            at,
            window,
        } = &mut *cache;
        let seen = &x[window.clone()];
        if at.is_empty() || at.as_slice() != seen {
            for (l, (_, forms)) in self.links.iter().enumerate() {
                let (start, len) = (forms[0].offset(), forms[0].len());
                let rows = &mut gradients[starts[a * l]..starts[a * l] + a * len];
                displacement_and_gradients(
                    self.layout.mode,
                    self.segments(l),
                    &x[start..start + len],
                    &mut values[a * l..a * (l + 1)],
                    rows,
                );
            }
            at.clear();
            at.extend_from_slice(seen);
        }
        cache
    }

    /// How many segments link `l` spans.
    fn segments(&self, l: usize) -> usize {
        self.links[l].1[0].len() / self.layout.mode.block_size() - 2
    }

    /// `sum_l sum_a scales[axes l + a] hess g_la` into `sink`: the links' curvature, with a
    /// weight per link and coordinate.
    fn add_link_curvature(&self, scales: &[f64], sink: &mut impl SymmetricSink) {
        // (Through the forms' nonzeros: the three coordinates' Hessians together have as
        // many entries as one at a time, and a closed form of the sum was slower.)
        let a = self.axes;
        for (l, (_, forms)) in self.links.iter().enumerate() {
            for (form, &scale) in forms[..a].iter().zip(&scales[a * l..a * (l + 1)]) {
                if scale != 0.0 {
                    form.add_hessian(scale, sink);
                }
            }
        }
    }

    /// The positions of `frame`'s markers (the same seen knots) as the targets.
    fn retarget(&mut self, frame: &Measurements, unit_mm: f64) {
        let anchor = frame.base_position_mm();
        for (target, &k) in self.targets.iter_mut().zip(&self.knots) {
            let t = (frame.position_mm(k).expect("same markers") - anchor) / unit_mm;
            *target = [t.x, t.y, if self.axes == 3 { t.z } else { 0.0 }];
        }
    }

    /// Scalar residual rows in the chain.
    fn num_rows(&self) -> usize {
        self.links.len() * self.axes
    }

    /// The residuals at `x` into `r` (row `axes * l + a`); returns `sum |r|^2`.
    fn residuals(&self, x: &[f64], r: &mut [f64]) -> f64 {
        let a = self.axes;
        let cache = self.link_values(x);
        let values = &cache.values;
        let mut position = [0.0; 3];
        let mut total = 0.0;
        for (l, (j, _)) in self.links.iter().enumerate() {
            for axis in 0..a {
                position[axis] += values[a * l + axis];
                let residual = position[axis] - self.targets[*j][axis];
                r[a * l + axis] = residual;
                total += residual * residual;
            }
        }
        total
    }

    /// The weighted suffix sums `s_l = w sum_{j >= l} r_j` at `x` into `r`: the scale of each
    /// link's gradient in the objective's gradient.
    fn suffix_sums(&self, x: &[f64], r: &mut [f64]) {
        self.residuals(x, r);
        let a = self.axes;
        let rows = self.num_rows();
        for i in (0..rows).rev() {
            r[i] *= self.weight;
            if i + a < rows {
                r[i] += r[i + a];
            }
        }
    }

    /// `sum_j w |r_j|^2 / 2`.
    fn objective(&self, x: &[f64]) -> f64 {
        let mut r = self.scratch.borrow_mut();
        0.5 * self.weight * self.residuals(x, &mut r)
    }

    fn add_gradient(&self, x: &[f64], gradient: &mut [f64]) {
        let mut s = self.scratch.borrow_mut();
        self.suffix_sums(x, &mut s);
        let cache = self.link_values(x);
        for (l, (_, forms)) in self.links.iter().enumerate() {
            for (axis, form) in forms[..self.axes].iter().enumerate() {
                let row = self.axes * l + axis;
                let scale = s[row];
                for (g, v) in gradient[form.offset()..form.offset() + form.len()]
                    .iter_mut()
                    .zip(cache.gradient(row, form.len()))
                {
                    *g += scale * v;
                }
            }
        }
    }

    /// The chain's rows (the link gradients) and weights into `hessian.chain`, and, when
    /// `curvature` (the exact Hessian; the Gauss-Newton one leaves it out), the links'
    /// curvature `sum_l s_l hess g_l` into the band.
    fn add_hessian(&self, x: &[f64], hessian: &mut Hessian, curvature: bool) {
        if curvature {
            let mut s = self.scratch.borrow_mut();
            self.suffix_sums(x, &mut s);
            self.add_link_curvature(&s, &mut hessian.band);
        }
        let chain = &mut hessian.chain;
        chain.weights_mut().fill(self.weight);
        let rows = chain.rows_mut();
        let cache = self.link_values(x);
        for (l, (_, forms)) in self.links.iter().enumerate() {
            for (axis, form) in forms.iter().take(self.axes).enumerate() {
                let row = self.axes * l + axis;
                let (start, window) = rows.window_mut(row);
                window.fill(0.0);
                let at = form.offset() - start;
                window[at..at + form.len()].copy_from_slice(cache.gradient(row, form.len()));
            }
        }
    }

    /// The chain's shape: one row per link and coordinate, on the link's window.
    fn chain_pattern(&self, n: usize) -> Chain {
        let windows = self
            .links
            .iter()
            .flat_map(|(_, forms)| forms[..self.axes].iter().map(|f| (f.offset(), f.len())))
            .collect();
        Chain::new(n, windows, self.axes)
    }

    /// Widest link window.
    fn max_window(&self) -> usize {
        self.links
            .iter()
            .map(|(_, f)| f[0].len())
            .max()
            .unwrap_or(0)
    }
}

/// The reconstruction problem: the exact-constraint problem of method section 2 (corrected
/// as in section 3), or the noise-aware one of section 3.3 with the lengths hard and the
/// measurements as whitened residuals.
#[derive(Clone)]
pub(crate) struct ReconstructionProblem {
    layout: Layout,
    /// The terms of eq. 13, shared with the layout's templates.
    energy: Arc<[LocalQuadratic]>,
    energy_weight: f64,
    /// Quadrature nodes of the elastic energy `integral kappa^2 ds` and their common weight
    /// ([`Energy::Elastic`]; empty otherwise).
    elastic: Vec<ElasticNode>,
    elastic_weight: f64,
    /// The twist prior ([`NoiseModel::twist_weight`]; `None` for the exact estimator and the
    /// planar model). Apart from the residuals: it is a prior, not a sensor, and its Hessian
    /// depends on `x` where theirs (IMUs only) may not.
    twist: Option<TwistPrior>,
    residuals: Vec<Residual>,
    markers: Markers,
    constraints: Vec<LocalQuadratic>,
    kinds: Vec<ConstraintKind>,
    /// Whether the solver's path decides which solution this problem's solve reports (the
    /// exact estimator: its measurement constraints have several branches): the solver then
    /// keeps plain steps ([`Problem::retract`], [`Problem::shifted_newton`]).
    pub(crate) branch_sensitive: bool,
    /// The local objective Hessian when it does not depend on `x`.
    constant_hessian: RefCell<ConstantHessian>,
}

/// The prior's Hessian and the residuals' Gauss-Newton terms, summed once for every model
/// while they do not depend on `x`: without the elastic energy, and with affine residual
/// forms (the IMU directions are linear in `x`), whose curvature is zero and whose gradients
/// are constant. Made at the first model after the data or the active sensors change
/// ([`ReconstructionProblem::retarget`], [`ReconstructionProblem::reject`]); a tracked
/// N = 3 P23 frame summed the same forms three times.
#[derive(Clone, Debug)]
struct ConstantHessian {
    /// The sum, when `constant` (sized with the problem: a tracked frame allocates nothing).
    band: SymmetricBand,
    constant: bool,
    /// Whether `constant` and `band` are current.
    valid: bool,
}

impl ConstantHessian {
    fn new() -> Self {
        Self {
            band: SymmetricBand::zeros(0, 0),
            constant: false,
            valid: false,
        }
    }
}

impl ReconstructionProblem {
    /// `min f (eq. 13) s.t. lengths, displacements between consecutive seen knots, and the
    /// direction form at every measured tangent`, in units of `unit_mm`.
    pub fn exact(
        layout: Layout,
        measurements: &Measurements,
        unit_mm: f64,
        selection: Selection,
    ) -> Self {
        let n = layout.num_segments;
        let templates = Templates::of(layout);
        let energy = Arc::clone(&templates.energy);
        debug_assert_eq!(energy.len(), n);
        let mut constraints = Vec::new();
        let mut kinds = Vec::new();
        for (segment, &l) in measurements.segment_lengths_mm().iter().enumerate() {
            let mut form = templates.lengths[segment].clone();
            form.add_constant(-l / unit_mm);
            constraints.push(form);
            kinds.push(ConstraintKind::Length { segment });
        }
        if selection.positions {
            let axes = match layout.mode {
                Mode::Planar => 2,
                Mode::Spatial => 3,
            };
            let seen: Vec<usize> = measurements.seen_knots().collect();
            for pair in seen.windows(2) {
                let (from, to) = (pair[0], pair[1]);
                let chord = (measurements.position_mm(to).expect("seen")
                    - measurements.position_mm(from).expect("seen"))
                    / unit_mm;
                let forms = Arc::unwrap_or_clone(templates.displacement(layout, from, to));
                for (axis, mut form) in forms.into_iter().enumerate().take(axes) {
                    form.add_constant(-chord[axis]);
                    constraints.push(form);
                    kinds.push(ConstraintKind::Displacement { from, to, axis });
                }
            }
        }
        if selection.tangents {
            for knot in measurements.tangent_knots() {
                let tangent = measurements.tangent(knot).expect("measured");
                let forms = knot_direction(layout, knot, &tangent).expect("validated unit tangent");
                for (part, form) in forms.into_iter().enumerate() {
                    constraints.push(form);
                    kinds.push(ConstraintKind::Tangent { knot, part });
                }
            }
        }
        let mut problem = Self {
            layout,
            energy,
            energy_weight: 1.0,
            elastic: Vec::new(),
            elastic_weight: 0.0,
            twist: None,
            residuals: Vec::new(),
            markers: Markers::empty(layout),
            constraints,
            kinds,
            branch_sensitive: true,
            constant_hessian: RefCell::new(ConstantHessian::new()),
        };
        problem.size_constant_hessian();
        problem
    }

    /// The noise-aware (MAP) problem: `min w f + sum_k (r_k / sigma_k)^2 / 2` subject to the
    /// segment lengths, with `r_k` each coordinate of `p_k(x) - measured p_k` for every seen
    /// knot but the anchor (the curve starts at the anchor) and each part of the direction
    /// form at every measured tangent, whitened as `sqrt(speed) sin(theta / 2) ~
    /// sqrt(l) theta / 2` (see [`knot_direction`]) so that its square is `(theta / sigma)^2`.
    pub fn map(
        layout: Layout,
        measurements: &Measurements,
        unit_mm: f64,
        selection: Selection,
        noise: &NoiseModel,
    ) -> Self {
        let mut problem = Self::exact(
            layout,
            measurements,
            unit_mm,
            Selection {
                positions: false,
                tangents: false,
            },
        );
        problem.branch_sensitive = false;
        if let Some(sigma_length_mm) = noise.sigma_length_mm {
            // Extensible segments: each nominal length is a measurement, not a constraint.
            let weight = (unit_mm / sigma_length_mm).powi(2);
            problem.kinds.clear();
            for (segment, form) in problem.constraints.drain(..).enumerate() {
                problem.residuals.push(Residual {
                    form,
                    weight,
                    sensor: Some(Sensor::Length { segment }),
                    active: true,
                });
            }
        }
        match noise.energy {
            Energy::Coefficients => problem.energy_weight = noise.energy_weight,
            Energy::Elastic => {
                // As for the curve energy, a trace of eq. 13 keeps the Hessian regular.
                problem.energy_weight = 1e-3 * noise.energy_weight;
                problem.elastic_weight = noise.energy_weight;
                problem.elastic = (1..=layout.num_segments)
                    .flat_map(|segment| elastic_energy_nodes(layout, segment))
                    .collect();
            }
            Energy::Curve => {
                // A trace of eq. 13 keeps the Hessian regular along parametrizations the curve
                // energy cannot see.
                problem.energy_weight = 1e-3 * noise.energy_weight;
                for segment in 1..=layout.num_segments {
                    for (form, weight) in curve_energy_terms(layout, segment) {
                        problem.residuals.push(Residual {
                            form,
                            weight: 2.0 * noise.energy_weight * weight,
                            sensor: None,
                            active: true,
                        });
                    }
                }
            }
        }
        if noise.twist_weight > 0.0 {
            problem.twist =
                TwistPrior::new(layout, noise.twist_weight * layout.num_segments as f64);
        }
        let axes = match layout.mode {
            Mode::Planar => 2,
            Mode::Spatial => 3,
        };
        if selection.positions {
            let position_weight = (unit_mm / noise.sigma_position_mm).powi(2);
            let anchor = measurements.base_position_mm();
            let knots: Vec<usize> = measurements.seen_knots().filter(|&k| k > 0).collect();
            let targets = knots
                .iter()
                .map(|&k| {
                    let t = (measurements.position_mm(k).expect("seen") - anchor) / unit_mm;
                    [t.x, t.y, if axes == 3 { t.z } else { 0.0 }]
                })
                .collect();
            problem.markers = Markers::new(layout, knots, targets, position_weight);
        }
        if selection.tangents {
            let half_sigma = 0.5 * noise.sigma_tangent_deg.to_radians();
            let lengths = measurements.segment_lengths_mm();
            for knot in measurements.tangent_knots() {
                let tangent = measurements.tangent(knot).expect("measured");
                let adjacent: Vec<f64> =
                    [knot.checked_sub(1), (knot < lengths.len()).then_some(knot)]
                        .into_iter()
                        .flatten()
                        .map(|i| lengths[i] / unit_mm)
                        .collect();
                let speed = adjacent.iter().sum::<f64>() / adjacent.len() as f64;
                let weight = 1.0 / (speed * half_sigma * half_sigma);
                for form in knot_direction(layout, knot, &tangent).expect("validated unit tangent")
                {
                    problem.residuals.push(Residual {
                        form,
                        weight,
                        sensor: Some(Sensor::Imu { knot }),
                        active: true,
                    });
                }
            }
        }
        problem.size_constant_hessian();
        problem
    }

    /// The bending energy of eq. 13 at `x` (scaled units), without its weight.
    pub fn bending_energy(&self, x: &[f64]) -> f64 {
        self.energy.iter().map(|q| q.value(x)).sum()
    }

    /// What constraint `index` stands for.
    pub fn kind(&self, index: usize) -> ConstraintKind {
        self.kinds[index]
    }

    /// Unknowns left after the gauge is fixed.
    pub fn degrees_of_freedom(&self) -> usize {
        self.layout.num_variables() - self.num_gauge_rows()
    }

    /// The layout of the unknowns.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// Each sensor with residuals in the objective, in order (lengths, markers, IMUs), and
    /// its number of scalar residuals.
    pub fn sensor_dimensions(&self) -> Vec<(Sensor, usize)> {
        let mut out: Vec<(Sensor, usize)> = Vec::new();
        let mut push = |s: Sensor| match out.last_mut() {
            Some((last, d)) if *last == s => *d += 1,
            _ => out.push((s, 1)),
        };
        let sensors = |kind: &'static str| {
            self.residuals
                .iter()
                .filter_map(|r| r.sensor)
                .filter(move |s| s.kind() == kind)
        };
        sensors("length").for_each(&mut push);
        for &knot in &self.markers.knots {
            for _ in 0..self.markers.axes {
                push(Sensor::Marker { knot });
            }
        }
        sensors("imu").for_each(&mut push);
        out
    }

    /// Takes `sensor`'s residuals out of the objective (an outlier); `false` if it has none.
    pub fn reject(&mut self, sensor: Sensor) -> bool {
        self.set_active(sensor, false)
    }

    /// Puts a rejected `sensor` back into the objective.
    pub fn readmit(&mut self, sensor: Sensor) {
        self.set_active(sensor, true);
    }

    fn set_active(&mut self, sensor: Sensor, active: bool) -> bool {
        if let Sensor::Marker { knot } = sensor {
            let Some(j) = self.markers.knots.iter().position(|&k| k == knot) else {
                return false;
            };
            if self.markers.active[j] != active {
                self.markers.active[j] = active;
                self.markers.relink();
            }
            return true;
        }
        let mut found = false;
        for r in self
            .residuals
            .iter_mut()
            .filter(|r| r.sensor == Some(sensor))
        {
            r.active = active;
            found = true;
        }
        self.constant_hessian.get_mut().valid = false;
        found
    }

    /// The whitened sensor residuals at `x`, rejected ones included, in the order of
    /// [`Self::sensor_dimensions`]: for each scalar residual its sensor, its value
    /// `sqrt(w) q(x)` (unit variance under the noise model) and its gradient as row `i` of
    /// `jacobian` (resized to `rows x n`).
    pub fn whitened_sensor_residuals(
        &self,
        x: &[f64],
        jacobian: &mut DMatrix<f64>,
    ) -> Vec<(Sensor, f64)> {
        let n = self.num_variables();
        let of_kind = |kind: &'static str| {
            self.residuals
                .iter()
                .filter(move |r| r.sensor.is_some_and(|s| s.kind() == kind))
        };
        let rows = of_kind("length").count()
            + self.markers.knots.len() * self.markers.axes
            + of_kind("imu").count();
        *jacobian = DMatrix::zeros(rows, n);
        let mut out = Vec::with_capacity(rows);
        for r in of_kind("length") {
            push_whitened(r, x, jacobian, &mut out);
        }
        // Markers (all, rejected ones too): prefix sums of the segment displacements.
        let markers = &self.markers;
        if !markers.knots.is_empty() {
            let templates = Templates::of(self.layout);
            let scale = markers.weight.sqrt();
            let mut position = [0.0; 3];
            let mut gradient = vec![vec![0.0; n]; markers.axes];
            let mut segment = 0;
            for (j, &knot) in markers.knots.iter().enumerate() {
                while segment < knot {
                    for axis in 0..markers.axes {
                        let form = &templates.displacements[segment][axis];
                        position[axis] += form.value(x);
                        form.add_gradient(x, 1.0, &mut gradient[axis]);
                    }
                    segment += 1;
                }
                for axis in 0..markers.axes {
                    let i = out.len();
                    for (c, g) in gradient[axis].iter().enumerate() {
                        jacobian[(i, c)] = scale * g;
                    }
                    let value = scale * (position[axis] - markers.targets[j][axis]);
                    out.push((Sensor::Marker { knot }, value));
                }
            }
        }
        for r in of_kind("imu") {
            push_whitened(r, x, jacobian, &mut out);
        }
        out
    }

    /// The local terms of the objective's Hessian into `hessian`'s band: the prior and the
    /// active residuals' Gauss-Newton terms, with their curvature `w q hess q` when
    /// `curvature`; and the markers' chain.
    fn add_objective_hessian(&self, x: &[f64], hessian: &mut Hessian, curvature: bool) {
        self.add_local_objective_hessian(x, &mut hessian.band, curvature);
        self.markers.add_hessian(x, hessian, curvature);
    }

    /// The objective's Hessian without the markers into `sink`: the prior and the active
    /// residuals' Gauss-Newton terms, with their curvature `w q hess q` when `curvature`.
    fn add_local_objective_hessian(
        &self,
        x: &[f64],
        sink: &mut impl SymmetricSink,
        curvature: bool,
    ) {
        let mut cache = self.constant_hessian.borrow_mut();
        if !cache.valid {
            cache.valid = true;
            cache.constant = self.elastic.is_empty()
                && self
                    .residuals
                    .iter()
                    .all(|r| !r.active || r.form.is_affine());
            if cache.constant {
                cache
                    .band
                    .reshape(self.num_variables(), self.hessian_bandwidth());
                self.add_local_objective_terms(x, &mut cache.band, false);
            }
        }
        // (Affine residual forms have no curvature term: `curvature` changes nothing then.)
        // The band is `num_variables() x hessian_bandwidth()` (a sink that maps it, as the
        // lifted problem's, relies on that).
        if cache.constant {
            sink.add_band(&cache.band);
        } else {
            self.add_local_objective_terms(x, sink, curvature);
        }
        if let Some(twist) = &self.twist {
            twist.add_hessian(x, sink, curvature);
        }
    }

    /// Sizes [`ConstantHessian`]'s band for this problem (its constructors' last step).
    fn size_constant_hessian(&mut self) {
        let (n, b) = (self.num_variables(), self.hessian_bandwidth());
        let cache = self.constant_hessian.get_mut();
        cache.band.reshape(n, b);
        cache.valid = false;
    }

    /// [`Self::add_local_objective_hessian`]'s terms, summed.
    fn add_local_objective_terms(&self, x: &[f64], sink: &mut impl SymmetricSink, curvature: bool) {
        for q in self.energy.iter() {
            q.add_hessian(self.energy_weight, sink);
        }
        for e in &self.elastic {
            e.add_hessian(x, self.elastic_weight, sink);
        }
        for r in self.residuals.iter().filter(|r| r.active) {
            r.form.add_gradient_outer_product(x, r.weight, sink);
            if curvature {
                r.form.add_hessian(r.weight * r.form.value(x), sink);
            }
        }
    }

    /// The Hessian of the Lagrangian without the markers' terms into `sink` (the lifted
    /// problem adds the constraints' curvature by its own plan, with its links').
    fn add_local_lagrangian_hessian(
        &self,
        x: &[f64],
        multipliers: &[f64],
        sink: &mut impl SymmetricSink,
    ) {
        self.add_local_objective_hessian(x, sink, true);
        for (q, &lambda) in self.constraints.iter().zip(multipliers) {
            if lambda != 0.0 {
                q.add_hessian(lambda, sink);
            }
        }
    }

    /// Puts the measured values of `frame` in place of the current ones, without allocating:
    /// the marker targets and the IMU direction forms. `frame` must have the same seen
    /// markers and tangents as the measurements the problem was built from (the caller
    /// checks), and for the planar mode no z components.
    pub fn retarget(&mut self, frame: &Measurements, unit_mm: f64) {
        self.markers.retarget(frame, unit_mm);
        self.constant_hessian.get_mut().valid = false;
        let mut previous = None;
        for r in &mut self.residuals {
            let Some(Sensor::Imu { knot }) = r.sensor else {
                continue;
            };
            // The first form of a knot is the real part, the second the imaginary part.
            let imaginary = previous == Some(knot);
            previous = Some(knot);
            let tangent = frame.tangent(knot).expect("same tangents");
            let (values, len) = direction_coefficients(self.layout.mode, &tangent, imaginary)
                .expect("validated unit tangent");
            r.form.set_linear(&values[..len]);
        }
    }

    /// The knot positions at `x` (scaled units) in mm, from the anchor `base_mm`, into
    /// `out` (`N + 1` entries), without allocating.
    pub fn knot_positions_mm(
        &self,
        x: &[f64],
        unit_mm: f64,
        base_mm: nalgebra::Vector3<f64>,
        out: &mut [nalgebra::Vector3<f64>],
    ) {
        let templates = Templates::of(self.layout);
        let mut p = base_mm;
        out[0] = p;
        for (segment, forms) in templates.displacements.iter().enumerate() {
            for (axis, form) in forms.iter().enumerate() {
                p[axis] += unit_mm * form.value(x);
            }
            out[segment + 1] = p;
        }
    }

    /// The Gauss-Newton Hessian of the objective at `x`: the prior's Hessian and the active
    /// sensors' `sum w grad q grad q^T` (the information of the data), without the residual
    /// curvature terms `w q hess q`. Positive semidefinite everywhere.
    pub fn gauss_newton_hessian(&self, x: &[f64], hessian: &mut Hessian) {
        hessian.clear();
        self.add_objective_hessian(x, hessian, false);
    }
}

impl ReconstructionProblem {
    /// The curvature of [`Problem::retract`]'s phase rotation, into `sink`.
    ///
    /// A pair `v` turned by `theta = psi . s / |v|^2` (`psi = i v`) lands at
    /// `v cos theta + psi sin theta + (s - theta psi) = v + s - theta^2 v / 2 + O(theta^3)`,
    /// so the Lagrangian along the retraction gains `-theta^2 (G . v) / 2`: the rank-one term
    /// `-(G . v) / |v|^4 psi psi^T` on each pair's block, `G` the Lagrangian's gradient. It
    /// vanishes at a KKT point; away from one it is what the straight-line model misses
    /// along the phases (with it, noisy tracked frames at N = 100 took 30-45 % fewer
    /// iterations: `docs/performance-history.md`).
    pub(crate) fn add_retraction_curvature_to(
        &self,
        x: &[f64],
        lagrangian_gradient: &[f64],
        sink: &mut impl SymmetricSink,
    ) {
        if self.branch_sensitive || self.layout.mode == Mode::Planar {
            return;
        }
        let pairs = x.chunks_exact(4).zip(lagrangian_gradient.chunks_exact(4));
        for (k, (v, g)) in pairs.enumerate() {
            let norm_sq: f64 = v.iter().map(|c| c * c).sum();
            if norm_sq == 0.0 {
                continue;
            }
            let radial: f64 = v.iter().zip(g).map(|(v, g)| v * g).sum();
            let scale = -radial / (norm_sq * norm_sq);
            let psi = [-v[1], v[0], -v[3], v[2]];
            for i in 0..4 {
                for j in 0..=i {
                    sink.add_entry(4 * k + i, 4 * k + j, scale * psi[i] * psi[j]);
                }
            }
        }
    }

    /// Every local form whose curvature or outer product enters the Hessian band.
    fn band_forms(&self) -> impl Iterator<Item = &LocalQuadratic> {
        self.energy
            .iter()
            .chain(self.residuals.iter().map(|r| &r.form))
            .chain(&self.constraints)
    }
}

/// `i (a, b)` of a coefficient pair `(Re a, Im a, Re b, Im b)`: the direction in which its
/// phase turns.
fn phase_direction(v: &[f64]) -> [f64; 4] {
    [-v[1], v[0], -v[3], v[2]]
}

/// The angle by which the step `s` turns the phase of the pair `v`: its component along
/// [`phase_direction`] over `|v|^2` (0 for a zero pair).
fn phase_of_step(v: &[f64], s: &[f64]) -> f64 {
    let norm_sq: f64 = v.iter().map(|c| c * c).sum();
    if norm_sq > 0.0 {
        phase_direction(v)
            .iter()
            .zip(s)
            .map(|(o, s)| o * s)
            .sum::<f64>()
            / norm_sq
    } else {
        0.0
    }
}

impl Problem for ReconstructionProblem {
    fn num_variables(&self) -> usize {
        self.layout.num_variables()
    }

    fn num_constraints(&self) -> usize {
        self.constraints.len()
    }

    fn objective(&self, x: &[f64]) -> f64 {
        self.energy_weight * self.bending_energy(x)
            + self.elastic_weight * self.elastic.iter().map(|e| e.value(x)).sum::<f64>()
            + self.twist.as_ref().map_or(0.0, |t| t.value(x))
            + self
                .residuals
                .iter()
                .filter(|r| r.active)
                .map(|r| 0.5 * r.weight * r.form.value(x).powi(2))
                .sum::<f64>()
            + self.markers.objective(x)
    }

    fn objective_gradient(&self, x: &[f64], gradient: &mut [f64]) {
        gradient.fill(0.0);
        for q in self.energy.iter() {
            q.add_gradient(x, self.energy_weight, gradient);
        }
        for e in &self.elastic {
            e.add_gradient(x, self.elastic_weight, gradient);
        }
        if let Some(twist) = &self.twist {
            twist.add_gradient(x, gradient);
        }
        for r in self.residuals.iter().filter(|r| r.active) {
            r.form.add_gradient(x, r.weight * r.form.value(x), gradient);
        }
        self.markers.add_gradient(x, gradient);
    }

    fn constraints(&self, x: &[f64], values: &mut [f64]) {
        for (v, q) in values.iter_mut().zip(&self.constraints) {
            *v = q.value(x);
        }
    }

    fn jacobian_pattern(&self) -> RowWindows {
        let n = self.num_variables();
        RowWindows::new(n, self.constraints.iter().map(|q| (q.offset(), q.len())))
    }

    fn constraint_jacobian(&self, x: &[f64], jacobian: &mut RowWindows) {
        for (row, q) in self.constraints.iter().enumerate() {
            let (start, window) = jacobian.window_mut(row);
            window.fill(0.0);
            q.add_gradient_to_window(x, 1.0, start, window);
        }
    }

    fn hessian_bandwidth(&self) -> usize {
        self.band_forms()
            .map(LocalQuadratic::len)
            .chain(self.elastic.iter().map(ElasticNode::window_len))
            .chain([self.markers.max_window()])
            .max()
            .unwrap_or(1)
            .saturating_sub(1)
    }

    fn num_chain_rows(&self) -> usize {
        self.markers.num_rows()
    }

    fn hessian_pattern(&self) -> Hessian {
        let n = self.num_variables();
        Hessian {
            band: SymmetricBand::zeros(n, self.hessian_bandwidth()),
            chain: self.markers.chain_pattern(n),
            diagonal: Vec::new(),
        }
    }

    fn lagrangian_hessian(&self, x: &[f64], multipliers: &[f64], hessian: &mut Hessian) {
        hessian.clear();
        self.add_local_lagrangian_hessian(x, multipliers, &mut hessian.band);
        self.markers.add_hessian(x, hessian, true);
    }

    /// The markers' Gauss-Newton Hessian, without their residuals' curvature
    /// `sum_l s_l hess g_l` (weight `1 / sigma^2`): at a start that did not see the markers
    /// (a cold start's guess, the previous frame's solution) the residuals are mostly
    /// what the solve removes, and the solution's misfit is unknown. With the start's
    /// residuals the first step of an exact tracked N = 3 vision frame went from 0.015 to
    /// 0.047 away from the solution. The IMU residuals are linear in `x`: their
    /// Gauss-Newton terms are their whole Hessian.
    ///
    /// A warm start also leaves out the constraints' curvature `sum_i lambda_i hess c_i`:
    /// its least-squares multipliers are fitted to a gradient that is mostly the change of
    /// the data. Noisy tracked frames took 6-20 % fewer iterations (IMU N = 3-200, P23
    /// N = 3 and 50-200, vision N = 3), exact ones as many or fewer; on cold starts the
    /// multipliers help (P23 at N = 25-200 took 1-3 more iterations without them).
    fn start_lagrangian_hessian(
        &self,
        x: &[f64],
        multipliers: &[f64],
        warm: bool,
        hessian: &mut Hessian,
    ) {
        hessian.clear();
        if warm {
            self.add_local_objective_hessian(x, &mut hessian.band, true);
        } else {
            self.add_local_lagrangian_hessian(x, multipliers, &mut hessian.band);
        }
        self.markers.add_hessian(x, hessian, false);
    }

    fn num_gauge_rows(&self) -> usize {
        match self.layout.mode {
            Mode::Planar => 0,
            Mode::Spatial => 1,
        }
    }

    fn gauge_pattern(&self) -> RowWindows {
        let n = self.num_variables();
        RowWindows::new(n, (0..self.num_gauge_rows()).map(|_| (0, 4)))
    }

    /// The whole orbit `i (a_k, b_k)` for the noise-aware problem (only lengths hard): its
    /// steps then never drift along the gauge, which halved the iterations of vision-only
    /// and fusion solves at N >= 12 (`docs/performance-history.md`). The exact problem keeps the
    /// local gauge row: its measurement constraints have several solution branches, the path
    /// decides which one a solve reaches, and with the whole orbit one public case
    /// (spatial_two_plane P234) reached a branch of five times the bending energy.
    fn has_gauge_orbit(&self) -> bool {
        let lengths_only = self
            .kinds
            .iter()
            .all(|k| matches!(k, ConstraintKind::Length { .. }));
        self.layout.mode == Mode::Spatial && lengths_only
    }

    fn gauge_orbit(&self, x: &[f64], orbit: &mut [f64]) {
        for (o, v) in orbit.chunks_exact_mut(4).zip(x.chunks_exact(4)) {
            o.copy_from_slice(&[-v[1], v[0], -v[3], v[2]]);
        }
    }

    /// Spatial, unless branch-sensitive: the step's component along the local phase
    /// `i (a_k, b_k)` of each coefficient pair taken as a rotation `e^{i theta_k}`, the rest
    /// added. Between noisy frames most of a step is such a phase (the prior alone decides
    /// it, the knots hardly depend on it), and along a straight line a rotation changes
    /// `|(a_k, b_k)|`, hence the lengths, to second order. The exact estimator keeps `x + d`:
    /// its path decides its solution branch (as for the gauge orbit). Returns the largest
    /// `|theta_k|`.
    fn retract(&self, x: &[f64], d: &[f64], out: &mut [f64]) -> f64 {
        if self.branch_sensitive || self.layout.mode == Mode::Planar {
            for ((o, x), d) in out.iter_mut().zip(x).zip(d) {
                *o = x + d;
            }
            return 0.0;
        }
        let mut largest = 0.0f64;
        for ((o, v), s) in out
            .chunks_exact_mut(4)
            .zip(x.chunks_exact(4))
            .zip(d.chunks_exact(4))
        {
            let orbit = phase_direction(v);
            let theta = phase_of_step(v, s);
            largest = largest.max(theta.abs());
            let (c, sn) = (theta.cos(), theta.sin());
            for i in 0..4 {
                o[i] = c * v[i] + sn * orbit[i] + (s[i] - theta * orbit[i]);
            }
        }
        largest
    }

    /// Each coefficient pair's part of `v` turned by its pair's phase in [`Self::retract`]:
    /// the constraints and the objective depend on the pairs' phases only through their
    /// differences (the whole orbit is the gauge), so a Jacobian at `x` serves the trial
    /// point with its pairs' columns turned the same way. Most of a noisy frame's step turns
    /// the pairs by up to a radian with differences of a few hundredths, and a correction
    /// solved with `x`'s rows and added unturned missed by the turn (`docs/performance-history.md`,
    /// stop 27).
    fn transport(&self, x: &[f64], d: &[f64], v: &mut [f64]) {
        if self.branch_sensitive || self.layout.mode == Mode::Planar {
            return;
        }
        for ((w, p), s) in v
            .chunks_exact_mut(4)
            .zip(x.chunks_exact(4))
            .zip(d.chunks_exact(4))
        {
            let theta = phase_of_step(p, s);
            if theta != 0.0 {
                let (c, sn) = (theta.cos(), theta.sin());
                let turned = phase_direction(w);
                for (w, t) in w.iter_mut().zip(turned) {
                    *w = c * *w + sn * t;
                }
            }
        }
    }

    /// The phase rotation's term ([`Self::add_retraction_curvature_to`]), where
    /// [`Problem::retract`] rotates.
    fn add_retraction_curvature(
        &self,
        x: &[f64],
        lagrangian_gradient: &[f64],
        hessian: &mut Hessian,
    ) {
        self.add_retraction_curvature_to(x, lagrangian_gradient, &mut hessian.band);
    }

    /// Unless branch-sensitive (the exact estimator keeps Steihaug's method, whose path
    /// decides its solution branch).
    fn shifted_newton(&self) -> bool {
        !self.branch_sensitive
    }

    /// The largest first-order displacement of a knot under the step `d`: the knots are
    /// the prefix sums of the segment displacements, each a quadratic form.
    fn shape_change(&self, x: &[f64], d: &[f64]) -> Option<f64> {
        let templates = Templates::of(self.layout);
        let mut moved = [0.0; 3];
        let mut largest = 0.0f64;
        for forms in &templates.displacements {
            for (m, form) in moved.iter_mut().zip(forms.iter()) {
                *m += form.directional_derivative(x, d);
            }
            largest = largest.max(moved.iter().map(|m| m * m).sum::<f64>());
        }
        Some(largest.sqrt())
    }

    /// The gauge `(a_k, b_k) -> e^{i phi} (a_k, b_k)` (method section 3.2): the step is kept
    /// orthogonal to the orbit direction `i (a_j, b_j)` of the largest coefficient pair `j`,
    /// the first of those within [`GAUGE_PAIR_SHARE`] of it: the pairs of a uniform bend
    /// are equal up to roundoff, and the strict largest jumped between the first and the
    /// last at every iterate, reordering the KKT system each time (3 % of a tracked N = 100
    /// vision frame).
    fn gauge_rows(&self, x: &[f64], rows: &mut RowWindows) {
        if self.layout.mode == Mode::Planar {
            return;
        }
        let size = |k: usize| x[4 * k..4 * k + 4].iter().map(|v| v * v).sum::<f64>();
        let count = self.layout.num_coefficients();
        let largest = (0..count).map(size).fold(0.0f64, f64::max);
        let last = rows.window(0).0 / 4;
        let block = if self.has_gauge_orbit()
            && last < count
            && size(last) >= ORBIT_ANCHOR_SHARE * ORBIT_ANCHOR_SHARE * largest
        {
            last
        } else {
            (0..count)
                .find(|&k| size(k) >= GAUGE_PAIR_SHARE * GAUGE_PAIR_SHARE * largest)
                .expect("at least three coefficients")
        };
        let v = &x[4 * block..4 * block + 4];
        rows.set_start(0, 4 * block);
        rows.window_mut(0)
            .1
            .copy_from_slice(&[-v[1], v[0], -v[3], v[2]]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::{check_derivatives, Problem};
    use nalgebra::Vector3;
    use rand::{Rng, SeedableRng};

    /// Every measurement used.
    const ALL_SENSORS: Selection = Selection {
        positions: true,
        tangents: true,
    };

    /// The spatial layout of `n` segments.
    fn spatial(n: usize) -> Layout {
        Layout {
            mode: Mode::Spatial,
            num_segments: n,
        }
    }

    fn measurements(n: usize, planar: bool, seed: u64) -> Measurements {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let z = |rng: &mut rand::rngs::StdRng| {
            if planar {
                0.0
            } else {
                rng.gen_range(-1.0..1.0)
            }
        };
        let mut m = Measurements::new((0..n).map(|_| rng.gen_range(0.5..2.0)).collect()).unwrap();
        m = m.with_position(0, Vector3::zeros()).unwrap();
        for k in 1..=n {
            if k != 2 {
                let p = Vector3::new(k as f64, rng.gen_range(-1.0..1.0), z(&mut rng));
                m = m.with_position(k, p).unwrap();
            }
        }
        for k in 0..=n {
            let t = Vector3::new(1.0, rng.gen_range(-1.0..1.0), z(&mut rng));
            m = m.with_tangent(k, t).unwrap();
        }
        m
    }

    /// The markers' link values are kept for the last point, and the constant part of the
    /// Hessian (prior, IMU Gauss-Newton terms) for the data: alternating points, a point
    /// that differs in one coordinate of the links' window, new targets and tangents (a
    /// tracked frame) and a rejected IMU give the objective, gradient and Hessian of a
    /// problem evaluated there first.
    #[test]
    fn kept_marker_values_follow_the_point_and_the_targets() {
        let layout = spatial(3);
        let build = |m: &Measurements| {
            ReconstructionProblem::map(layout, m, 1.0, ALL_SENSORS, &NoiseModel::default())
        };
        let m = measurements(3, false, 5);
        let mut problem = build(&m);
        let n = problem.num_variables();
        let mut rng = rand::rngs::StdRng::seed_from_u64(8);
        let x: Vec<f64> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let mut y = x.clone();
        y[5] += 1e-3;
        let multipliers: Vec<f64> = (0..problem.num_constraints())
            .map(|i| 0.1 * i as f64 - 0.2)
            .collect();
        let hessian_at = |problem: &ReconstructionProblem, x: &[f64]| {
            let mut hessian = problem.hessian_pattern();
            problem.lagrangian_hessian(x, &multipliers, &mut hessian);
            hessian.to_dense()
        };
        let agree = |problem: &ReconstructionProblem, fresh: &ReconstructionProblem, x: &[f64]| {
            assert_eq!(problem.objective(x), fresh.objective(x));
            let (mut g, mut h) = (vec![0.0; n], vec![0.0; n]);
            problem.objective_gradient(x, &mut g);
            fresh.objective_gradient(x, &mut h);
            assert_eq!(g, h);
            assert_eq!(hessian_at(problem, x), hessian_at(fresh, x));
        };
        for point in [&x, &y, &y, &x] {
            agree(&problem, &build(&m), point);
        }
        assert_ne!(problem.objective(&x), problem.objective(&y));
        let moved = m
            .with_position(1, Vector3::new(0.8, 0.3, -0.2))
            .and_then(|m| m.with_position(3, Vector3::new(2.5, -0.4, 0.6)))
            .and_then(|m| m.with_tangent(2, Vector3::new(1.0, 0.5, -0.3)))
            .unwrap();
        let before = hessian_at(&problem, &x);
        problem.retarget(&moved, 1.0);
        agree(&problem, &build(&moved), &x);
        assert_ne!(hessian_at(&problem, &x), before, "the new tangent's terms");
        let imu = Sensor::Imu { knot: 1 };
        assert!(problem.reject(imu));
        let mut fresh = build(&moved);
        assert!(fresh.reject(imu));
        agree(&problem, &fresh, &y);
    }

    #[test]
    fn the_retraction_turns_phase_steps_and_agrees_to_first_order() {
        let layout = spatial(3);
        let m = measurements(3, false, 9);
        let noise_aware = Selection {
            positions: true,
            tangents: true,
        };
        let problem =
            ReconstructionProblem::map(layout, &m, 1.0, noise_aware, &NoiseModel::default());
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let n = problem.num_variables();
        let x: Vec<f64> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        // A pure local phase step, theta_k per coefficient pair: the pairs keep their norms.
        let mut d = vec![0.0; n];
        for (dk, v) in d.chunks_exact_mut(4).zip(x.chunks_exact(4)) {
            let theta = rng.gen_range(-0.5..0.5);
            dk.copy_from_slice(&[-v[1] * theta, v[0] * theta, -v[3] * theta, v[2] * theta]);
        }
        let mut out = vec![0.0; n];
        problem.retract(&x, &d, &mut out);
        for (o, v) in out.chunks_exact(4).zip(x.chunks_exact(4)) {
            let norm = |w: &[f64]| w.iter().map(|c| c * c).sum::<f64>();
            assert!((norm(o) - norm(v)).abs() < 1e-12);
        }
        // Any step: the retraction is x + d up to second order.
        let step: Vec<f64> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let mut gap = |h: f64| {
            let d: Vec<f64> = step.iter().map(|s| h * s).collect();
            problem.retract(&x, &d, &mut out);
            out.iter()
                .zip(&x)
                .zip(&d)
                .map(|((o, x), d)| (o - x - d).abs())
                .fold(0.0, f64::max)
        };
        let (coarse, fine) = (gap(1e-3), gap(1e-4));
        assert!(coarse < 1e-5 && fine < coarse / 50.0, "{coarse} {fine}");
        // The exact problem steps along the straight line.
        let exact = ReconstructionProblem::exact(layout, &m, 1.0, ALL_SENSORS);
        exact.retract(&x, &d, &mut out);
        assert!(out.iter().zip(&x).zip(&d).all(|((o, x), d)| *o == x + d));
        assert!(problem.shifted_newton() && !exact.shifted_newton());
    }

    /// The start Hessian is the Lagrangian's less exactly the markers' residual curvature
    /// (which matters where the markers are not met), and a warm start's also less the
    /// constraints' curvature.
    #[test]
    fn the_start_hessian_drops_exactly_the_marker_and_warm_constraint_curvature() {
        let layout = spatial(3);
        let m = measurements(3, false, 5);
        let problem =
            ReconstructionProblem::map(layout, &m, 1.0, ALL_SENSORS, &NoiseModel::default());
        let mut rng = rand::rngs::StdRng::seed_from_u64(21);
        let x: Vec<f64> = (0..problem.num_variables())
            .map(|_| rng.gen_range(-1.0..1.0))
            .collect();
        let lambda = [0.4, -0.9, 1.3];
        let dense = |fill: &dyn Fn(&mut Hessian)| {
            let mut h = problem.hessian_pattern();
            fill(&mut h);
            h.to_dense()
        };
        let full = dense(&|h| problem.lagrangian_hessian(&x, &lambda, h));
        let start = dense(&|h| problem.start_lagrangian_hessian(&x, &lambda, false, h));
        // The markers' residual curvature `sum_l s_l hess g_l`, assembled apart.
        let markers = &problem.markers;
        let curvature = dense(&|h| {
            h.clear();
            let mut s = vec![0.0; markers.num_rows()];
            markers.suffix_sums(&x, &mut s);
            for (l, (_, forms)) in markers.links.iter().enumerate() {
                for axis in 0..markers.axes {
                    forms[axis].add_hessian(s[markers.axes * l + axis], &mut h.band);
                }
            }
        });
        // A warm start also leaves out the constraints' curvature.
        let warm = dense(&|h| problem.start_lagrangian_hessian(&x, &lambda, true, h));
        let constraints = dense(&|h| {
            h.clear();
            for (q, &l) in problem.constraints.iter().zip(&lambda) {
                q.add_hessian(l, &mut h.band);
            }
        });
        let scale = full.amax();
        assert!((&full - &curvature - &start).amax() < 1e-12 * scale);
        assert!((&full - &curvature - &constraints - &warm).amax() < 1e-12 * scale);
        assert!(curvature.amax() > 1e-3 * scale, "the markers are met at x");
        assert!(
            constraints.amax() > 1e-6 * scale,
            "{} {scale}",
            constraints.amax()
        );
    }

    /// `add_retraction_curvature` is the retraction's second-order term: for any gradient
    /// `G` and step `d`, `G . (R(x, h d) - x - h d) = h^2 d^T C d / 2 + O(h^3)`, and the
    /// lifted problem puts the same term on its coefficient blocks.
    #[test]
    fn the_retraction_curvature_is_the_retractions_second_order_term() {
        let layout = spatial(3);
        let m = measurements(3, false, 5);
        let problem =
            ReconstructionProblem::map(layout, &m, 1.0, ALL_SENSORS, &NoiseModel::default());
        let mut rng = rand::rngs::StdRng::seed_from_u64(8);
        let n = problem.num_variables();
        let random = |rng: &mut rand::rngs::StdRng| -> Vec<f64> {
            (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect()
        };
        let (x, g, d) = (random(&mut rng), random(&mut rng), random(&mut rng));
        let mut hessian = problem.hessian_pattern();
        hessian.clear();
        problem.add_retraction_curvature(&x, &g, &mut hessian);
        let c = hessian.to_dense();
        let dv = nalgebra::DVector::from_column_slice(&d);
        let model = 0.5 * (dv.transpose() * &c * &dv)[(0, 0)];
        assert!(model.abs() > 1e-3, "a term to compare: {model}");
        let mut out = vec![0.0; n];
        let mut second_order = |h: f64| {
            let hd: Vec<f64> = d.iter().map(|v| h * v).collect();
            problem.retract(&x, &hd, &mut out);
            let gap: f64 = (0..n).map(|i| g[i] * (out[i] - x[i] - hd[i])).sum();
            gap / (h * h)
        };
        let (coarse, fine) = (second_order(1e-2), second_order(1e-3));
        assert!(
            (fine - model).abs() < 1e-2 * model.abs(),
            "{fine} vs {model}"
        );
        assert!((fine - model).abs() < (coarse - model).abs() / 5.0);
        // Where the retraction is the straight line, no term.
        let exact = ReconstructionProblem::exact(layout, &m, 1.0, ALL_SENSORS);
        hessian.clear();
        exact.add_retraction_curvature(&x, &g, &mut hessian);
        assert_eq!(hessian.to_dense().amax(), 0.0);
        // The lifted problem: the coefficient problem's term on the coefficient unknowns.
        let lifted = LiftedProblem::new(problem.clone());
        let mut y = vec![0.0; lifted.num_variables()];
        lifted.lift(&x, &mut y);
        let mut gy = vec![0.0; y.len()];
        for (i, &j) in lifted.coefficient_indices().iter().enumerate() {
            gy[j] = g[i];
        }
        let mut lifted_hessian = lifted.hessian_pattern();
        lifted_hessian.clear();
        lifted.add_retraction_curvature(&y, &gy, &mut lifted_hessian);
        let cy = lifted_hessian.to_dense();
        for (i, &yi) in lifted.coefficient_indices().iter().enumerate() {
            for (j, &yj) in lifted.coefficient_indices().iter().enumerate() {
                assert!((cy[(yi, yj)] - c[(i, j)]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn analytic_derivatives_match_finite_differences() {
        for (mode, planar) in [(Mode::Spatial, false), (Mode::Planar, true)] {
            for n in [1, 3, 5] {
                let layout = Layout {
                    mode,
                    num_segments: n,
                };
                let m = measurements(n, planar, 40 + n as u64);
                let problem = ReconstructionProblem::exact(layout, &m, 1.3, ALL_SENSORS);
                let mut rng = rand::rngs::StdRng::seed_from_u64(7 + n as u64);
                let x: Vec<f64> = (0..problem.num_variables())
                    .map(|_| rng.gen_range(-2.0..2.0))
                    .collect();
                let lambda: Vec<f64> = (0..problem.num_constraints())
                    .map(|_| rng.gen_range(-2.0..2.0))
                    .collect();
                let check = check_derivatives(&problem, &x, &lambda, 1e-5, 1.0);
                assert!(check.max_error() < 1e-8, "{mode:?} N={n}: {check:?}");
            }
        }
    }

    #[test]
    fn noise_aware_derivatives_match_finite_differences() {
        for (mode, planar) in [(Mode::Spatial, false), (Mode::Planar, true)] {
            for (sigma_length_mm, energy) in [
                (None, Energy::Coefficients),
                (None, Energy::Curve),
                (Some(2.0), Energy::Curve),
                (None, Energy::Elastic),
            ] {
                let layout = Layout {
                    mode,
                    num_segments: 3,
                };
                let m = measurements(3, planar, 77);
                let noise = NoiseModel {
                    sigma_position_mm: 0.5,
                    sigma_tangent_deg: 3.0,
                    energy_weight: 0.7,
                    energy,
                    // (The twist prior's derivatives are checked with the rest.)
                    twist_weight: 2.5,
                    sigma_length_mm,
                };
                let problem = ReconstructionProblem::map(layout, &m, 1.1, ALL_SENSORS, &noise);
                let hard = if sigma_length_mm.is_some() { 0 } else { 3 };
                assert_eq!(
                    problem.num_constraints(),
                    hard,
                    "only the lengths can be hard"
                );
                let mut rng = rand::rngs::StdRng::seed_from_u64(9);
                let x: Vec<f64> = (0..problem.num_variables())
                    .map(|_| rng.gen_range(-1.5..1.5))
                    .collect();
                let lambda = [0.3, -1.2, 0.8];
                let check = check_derivatives(&problem, &x, &lambda[..hard], 1e-5, 1.0);
                assert!(check.max_error() < 1e-7, "{mode:?}: {check:?}");
            }
        }
    }

    #[test]
    fn the_gauge_leaves_cost_and_constraint_norms_unchanged() {
        let layout = spatial(4);
        let m = measurements(4, false, 3);
        let problem = ReconstructionProblem::exact(layout, &m, 1.0, ALL_SENSORS);
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let x: Vec<f64> = (0..problem.num_variables())
            .map(|_| rng.gen_range(-2.0..2.0))
            .collect();
        let phase = nalgebra::Complex::from_polar(1.0, 0.7);
        let mut rotated = x.clone();
        for k in 0..layout.num_coefficients() {
            let (a, b) = layout.coefficient(&x, k);
            layout.set_coefficient(&mut rotated, k, a * phase, b * phase);
        }
        assert!((problem.objective(&x) - problem.objective(&rotated)).abs() < 1e-12);
        let (mut c, mut c_rotated) = (
            vec![0.0; problem.num_constraints()],
            vec![0.0; problem.num_constraints()],
        );
        problem.constraints(&x, &mut c);
        problem.constraints(&rotated, &mut c_rotated);
        // Lengths and displacements are invariant; each tangent pair rotates by the phase.
        for (i, kind) in problem.kinds.iter().enumerate() {
            match kind {
                ConstraintKind::Tangent { part: 0, .. } => {
                    let before = c[i].hypot(c[i + 1]);
                    let after = c_rotated[i].hypot(c_rotated[i + 1]);
                    assert!((before - after).abs() < 1e-12);
                }
                ConstraintKind::Tangent { .. } => {}
                _ => assert!((c[i] - c_rotated[i]).abs() < 1e-12, "{kind}"),
            }
        }
        // The gauge row is not orthogonal to the orbit.
        let mut rows = problem.gauge_pattern();
        problem.gauge_rows(&x, &mut rows);
        let rows = rows.to_dense();
        let orbit: Vec<f64> = (0..layout.num_coefficients())
            .flat_map(|k| {
                let (a, b) = layout.coefficient(&x, k);
                [-a.im, a.re, -b.im, b.re]
            })
            .collect();
        let dot: f64 = rows.row(0).iter().zip(&orbit).map(|(r, o)| r * o).sum();
        assert!(dot > 0.1);
        // The exact problem keeps the local row; the noise-aware one gives the whole orbit.
        assert!(!problem.has_gauge_orbit());
        let map = ReconstructionProblem::map(layout, &m, 1.0, ALL_SENSORS, &NoiseModel::default());
        assert!(map.has_gauge_orbit());
        let mut whole = vec![0.0; map.num_variables()];
        map.gauge_orbit(&x, &mut whole);
        assert_eq!(whole, orbit);
    }

    #[test]
    fn the_orbit_anchor_stays_on_its_pair_while_the_pair_is_large() {
        let layout = spatial(4);
        let m = measurements(4, false, 3);
        let exact = ReconstructionProblem::exact(layout, &m, 1.0, ALL_SENSORS);
        let map = ReconstructionProblem::map(layout, &m, 1.0, ALL_SENSORS, &NoiseModel::default());
        // Every pair of norm 1, except pair 2 of norm 1.2 and pair 0 of norm `first`.
        let point = |first: f64| {
            let mut x = vec![0.0; map.num_variables()];
            for k in 0..layout.num_coefficients() {
                let scale = match k {
                    0 => first,
                    2 => 1.2,
                    _ => 1.0,
                };
                let a = nalgebra::Complex::new(0.6 * scale, 0.0);
                let b = nalgebra::Complex::new(0.0, 0.8 * scale);
                layout.set_coefficient(&mut x, k, a, b);
            }
            x
        };
        let anchor = |problem: &ReconstructionProblem, rows: &mut RowWindows, x: &[f64]| {
            problem.gauge_rows(x, rows);
            rows.window(0).0 / 4
        };
        for problem in [&exact, &map] {
            let mut rows = problem.gauge_pattern();
            // (Pair 0 under half the largest: the pattern's first pair is not kept either.)
            assert_eq!(
                anchor(problem, &mut rows, &point(0.3)),
                2,
                "the largest pair"
            );
            // Pair 0 grows past pair 2: the exact problem's row follows the largest pair, the
            // orbit's anchor stays while pair 2 keeps half the largest norm ...
            let moved = anchor(problem, &mut rows, &point(2.3));
            assert_eq!(moved, if problem.has_gauge_orbit() { 2 } else { 0 });
            // ... and moves once it does not.
            assert_eq!(anchor(problem, &mut rows, &point(2.5)), 0);
        }
    }
}
