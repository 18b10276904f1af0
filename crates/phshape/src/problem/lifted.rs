//! The noise-aware problem with the seen knots' positions as unknowns (nonlinear lifting).
//!
//! In [`ReconstructionProblem`] a marker residual `r_j = sum_{l <= j} g_l(x) - t_j` is a
//! quadratic form of the coefficients (`g_l` the displacement between consecutive seen
//! knots), so the objective is quartic and its minimum lies at the bottom of a narrow curved
//! valley: `r = 0` is a curved manifold and the walls rise with `1 / sigma^2`. A
//! trust-region step along the valley leaves it to second order, the quadratic model cannot
//! see that, and the radius stays small: vision-only solves took 53 iterations at N = 100
//! from a warm start. Lifted, the unknowns are `y = (x, p)`, `p_l` the position of the
//! `l`-th seen knot (relative to the anchor, `p_0 = 0`):
//!
//! `min E(x) + sum_l w |p_l - t_l|^2 / 2   s.t.   lengths(x) = L,   g_l(x) - (p_l - p_{l-1}) = 0`
//!
//! The objective is quadratic in `p`, and the curvature of the valley sits in local equality
//! constraints, which the SQP follows with its merit function (violations weighed by the
//! multipliers, not by `1 / sigma^2`) and its second-order correction: on exact markers
//! 4-5 iterations at every N, on noisy ones about half the coefficient form's
//! (`docs/performance-history.md`). The minimizers are the same: at a feasible `y` both
//! objectives agree, the length multipliers too, and the links' multipliers are the
//! weighted suffix sums of the marker residuals.
//!
//! The `p_l` sit in `y` right after the coefficient block of their knot, so every window
//! stays short and the Newton-KKT system banded. No method the solver calls per iteration
//! allocates.

use super::curvature::CurvaturePlan;
use super::{Markers, ReconstructionProblem};
use crate::measurements::Measurements;
use crate::solver::{Chain, Hessian, Problem, RowWindows, SymmetricBand, SymmetricSink};
use std::cell::RefCell;

/// The buffers of the coefficient-space problem.
struct Scratch {
    x: Vec<f64>,
    gradient: Vec<f64>,
    jacobian: RowWindows,
    gauge: RowWindows,
    orbit: Vec<f64>,
    /// A step's coefficient part, and the retracted coefficients.
    step: Vec<f64>,
    retracted: Vec<f64>,
}

/// Symmetric updates in coefficient indices, written into the band of `y`.
struct Mapped<'a> {
    band: &'a mut SymmetricBand,
    to_y: &'a [usize],
    /// Where each stored entry of a band shaped as the inner problem's goes
    /// ([`LiftedProblem::constant_targets`]).
    band_targets: &'a [usize],
}

impl SymmetricSink for Mapped<'_> {
    fn add_entry(&mut self, i: usize, j: usize, value: f64) {
        self.band.add_entry(self.to_y[i], self.to_y[j], value);
    }

    fn add_pair(&mut self, i: usize, j: usize, value: f64) {
        self.band.add_pair(self.to_y[i], self.to_y[j], value);
    }

    /// The inner problem's constant objective Hessian, by stored index.
    ///
    /// # Panics
    /// If `band` is not shaped as the inner problem's.
    fn add_band(&mut self, band: &SymmetricBand) {
        assert_eq!(
            band.values().len(),
            self.band_targets.len(),
            "a band of another shape"
        );
        let out = self.band.values_mut();
        for (&v, &target) in band.values().iter().zip(self.band_targets) {
            if target != OUTSIDE {
                out[target] += v;
            }
        }
    }
}

/// A noise-aware [`ReconstructionProblem`] with its active markers lifted into unknowns.
pub(crate) struct LiftedProblem {
    /// The problem without markers (lengths, prior, IMUs).
    inner: ReconstructionProblem,
    /// The lifted markers: one position per link.
    markers: Markers,
    /// Index in `y` of each coefficient unknown.
    to_y: Vec<usize>,
    /// Index in `y` of each link's first position coordinate.
    positions: Vec<usize>,
    n: usize,
    /// The lengths' and the links' curvature, by plan: a segment's length and its link's
    /// coordinates share a window.
    curvature: CurvaturePlan,
    /// Where each entry of the inner problem's constant objective Hessian goes in the band
    /// of `y` (by storage index; [`OUTSIDE`] past its matrix).
    constant_targets: Vec<usize>,
    scratch: RefCell<Scratch>,
    /// The unknowns of the positions are `p / position_scale` ([`position_scale_for`]), so
    /// that the trust region weighs a move of the positions, which the model (quadratic in
    /// `p`, the links linear in it) follows exactly, `position_scale` times less than a move
    /// of the coefficients of the same size, whose curvature it does not see. The
    /// solver's tests read the positions in natural units ([`Problem::unknown_units`]).
    position_scale: f64,
}

/// The scale of the lifted positions' unknowns for a chain of `segments`:
/// `max(1, POSITION_SCALE_PER_ROOT_SEGMENT sqrt(N))` (see [`LiftedProblem::position_scale`]).
fn position_scale_for(segments: usize) -> f64 {
    (POSITION_SCALE_PER_ROOT_SEGMENT * (segments as f64).sqrt()).max(1.0)
}

/// [`position_scale_for`]'s factor. Measured on the noisy tracked frames of the benchmark
/// rod (the iterations of `tracking_loop noisy-sum`, before stop 29's curvature
/// corrections; `docs/performance-history.md`, stop 29): 240.6 unscaled, 215.4 at a scale
/// of 3 for every N (but cold N = 6 and 12 solves one iteration more), 215.2, 214.0 and
/// 211.3 for 0.3, 0.4 and 0.5 `sqrt(N)` (0.5: a cold N = 6 solve one more). The best scale
/// grows with N (about 2 at N = 25, 5 at N = 200).
const POSITION_SCALE_PER_ROOT_SEGMENT: f64 = 0.4;

/// A storage slot of a band past the end of its matrix.
const OUTSIDE: usize = usize::MAX;

impl LiftedProblem {
    /// Lifts the active markers of `problem` ([`Self::into_inner`] gives it back).
    pub fn new(mut problem: ReconstructionProblem) -> Self {
        let layout = problem.layout;
        let markers = std::mem::replace(&mut problem.markers, Markers::empty(layout));
        // (Without its markers the problem's band is narrower: its constant Hessian is sized
        // anew, and made at the first model.)
        problem.size_constant_hessian();
        let block = layout.mode.block_size();
        let nx = layout.num_variables();
        let mut to_y = Vec::with_capacity(nx);
        let mut positions = Vec::with_capacity(markers.links.len());
        let mut links = markers
            .links
            .iter()
            .map(|(j, _)| markers.knots[*j])
            .peekable();
        let mut y = 0;
        // Block k of x, then the positions of the links that end at knot k.
        for k in 0..layout.num_coefficients() {
            to_y.extend(y..y + block);
            y += block;
            while links.next_if(|&knot| knot == k).is_some() {
                positions.push(y);
                y += markers.axes;
            }
        }
        let scratch = RefCell::new(Scratch {
            x: vec![0.0; nx],
            gradient: vec![0.0; nx],
            jacobian: problem.jacobian_pattern(),
            gauge: problem.gauge_pattern(),
            orbit: vec![0.0; nx],
            step: vec![0.0; nx],
            retracted: vec![0.0; nx],
        });
        let mut lifted = Self {
            inner: problem,
            markers,
            to_y,
            positions,
            n: y,
            curvature: CurvaturePlan::default(),
            constant_targets: Vec::new(),
            scratch,
            position_scale: position_scale_for(layout.num_segments),
        };
        // The multipliers are the inner problem's, then the links' (`axes` per link).
        let inner = lifted.inner.constraints.iter().zip(0..);
        let first_link = lifted.inner.num_constraints();
        let axes = lifted.markers.axes;
        let links = lifted
            .markers
            .links
            .iter()
            .enumerate()
            .flat_map(|(l, (_, forms))| forms[..axes].iter().zip(first_link + axes * l..));
        let band = lifted.hessian_pattern().band;
        lifted.curvature = CurvaturePlan::new(inner.chain(links), &lifted.to_y, &band);
        // The constant Hessian's band stores column `j` from `(j, j)` on, in `bx + 1` slots
        // (`bx` at most `nx - 1`, as `SymmetricBand` keeps it).
        let bx = lifted.inner.hessian_bandwidth().min(nx - 1);
        let to_y = &lifted.to_y;
        lifted.constant_targets = (0..nx)
            .flat_map(|j| (j..=j + bx).map(move |i| (i, j)))
            .map(|(i, j)| {
                if i < nx {
                    band.storage_index(to_y[i], to_y[j])
                } else {
                    OUTSIDE
                }
            })
            .collect();
        lifted
    }

    /// The problem in coefficient space, markers back in its objective.
    pub fn into_inner(self) -> ReconstructionProblem {
        let mut problem = self.inner;
        problem.markers = self.markers;
        problem.size_constant_hessian();
        problem
    }

    /// Where each coefficient sits in `y`.
    #[cfg(test)]
    pub(crate) fn coefficient_indices(&self) -> &[usize] {
        &self.to_y
    }

    /// The coefficient unknowns of `y` into `x`.
    pub fn coefficients(&self, y: &[f64], x: &mut [f64]) {
        for (xi, &i) in x.iter_mut().zip(&self.to_y) {
            *xi = y[i];
        }
    }

    /// The lifted point of the coefficients `x` into `y`: the positions those of the curve
    /// (so that `y` is as feasible as `x`).
    pub fn lift(&self, x: &[f64], y: &mut [f64]) {
        for (&xi, &i) in x.iter().zip(&self.to_y) {
            y[i] = xi;
        }
        let mut p = [0.0; 3];
        for ((_, forms), &at) in self.markers.links.iter().zip(&self.positions) {
            for (a, form) in forms.iter().take(self.markers.axes).enumerate() {
                p[a] += form.value(x);
                y[at + a] = p[a] / self.position_scale;
            }
        }
    }

    /// The measured values of `frame` in place of the current ones (see
    /// [`ReconstructionProblem::retarget`]).
    pub fn retarget(&mut self, frame: &Measurements, unit_mm: f64) {
        self.inner.retarget(frame, unit_mm);
        self.markers.retarget(frame, unit_mm);
    }

    /// The problem without the markers (for what does not depend on them).
    pub fn inner(&self) -> &ReconstructionProblem {
        &self.inner
    }

    /// The `y` window of the coefficient window `(start, len)`.
    fn window(&self, start: usize, len: usize) -> (usize, usize) {
        let first = self.to_y[start];
        (first, self.to_y[start + len - 1] + 1 - first)
    }

    /// Link `l`'s marker residual, coordinate `a`, at `y`.
    fn residual<'a>(&'a self, y: &'a [f64], l: usize) -> impl Iterator<Item = f64> + 'a {
        let at = self.positions[l];
        let target = self.markers.targets[self.markers.links[l].0];
        (0..self.markers.axes).map(move |a| self.position_scale * y[at + a] - target[a])
    }

    fn num_links(&self) -> usize {
        self.positions.len()
    }
}

impl Problem for LiftedProblem {
    fn num_variables(&self) -> usize {
        self.n
    }

    /// The inner constraints (lengths), then the links, `axes` rows each.
    fn num_constraints(&self) -> usize {
        self.inner.num_constraints() + self.markers.num_rows()
    }

    fn objective(&self, y: &[f64]) -> f64 {
        let s = &mut *self.scratch.borrow_mut();
        self.coefficients(y, &mut s.x);
        let squares: f64 = (0..self.num_links())
            .flat_map(|l| self.residual(y, l))
            .map(|r| r * r)
            .sum();
        self.inner.objective(&s.x) + 0.5 * self.markers.weight * squares
    }

    fn objective_gradient(&self, y: &[f64], gradient: &mut [f64]) {
        let s = &mut *self.scratch.borrow_mut();
        self.coefficients(y, &mut s.x);
        self.inner.objective_gradient(&s.x, &mut s.gradient);
        for (&g, &i) in s.gradient.iter().zip(&self.to_y) {
            gradient[i] = g;
        }
        for l in 0..self.num_links() {
            let at = self.positions[l];
            for (a, r) in self.residual(y, l).enumerate() {
                gradient[at + a] = self.position_scale * self.markers.weight * r;
            }
        }
    }

    fn constraints(&self, y: &[f64], values: &mut [f64]) {
        let s = &mut *self.scratch.borrow_mut();
        self.coefficients(y, &mut s.x);
        let (inner, links) = values.split_at_mut(self.inner.num_constraints());
        self.inner.constraints(&s.x, inner);
        let axes = self.markers.axes;
        let cache = self.markers.link_values(&s.x);
        for l in 0..self.num_links() {
            for a in 0..axes {
                let previous = if l == 0 {
                    0.0
                } else {
                    y[self.positions[l - 1] + a]
                };
                let value = cache.values[axes * l + a];
                links[axes * l + a] =
                    value - self.position_scale * (y[self.positions[l] + a] - previous);
            }
        }
    }

    fn jacobian_pattern(&self) -> RowWindows {
        let inner = self.inner.jacobian_pattern();
        let inner_rows = (0..inner.nrows()).map(|r| {
            let (start, w) = inner.window(r);
            self.window(start, w.len())
        });
        // A link's window runs from its first knot's block (after which the previous
        // position sits) past its last knot's block (after which its own position sits).
        let link_rows = self.markers.links.iter().flat_map(|(_, forms)| {
            forms
                .iter()
                .take(self.markers.axes)
                .map(|f| self.window(f.offset(), f.len()))
        });
        RowWindows::new(self.n, inner_rows.chain(link_rows).collect::<Vec<_>>())
    }

    fn constraint_jacobian(&self, y: &[f64], jacobian: &mut RowWindows) {
        let s = &mut *self.scratch.borrow_mut();
        self.coefficients(y, &mut s.x);
        self.inner.constraint_jacobian(&s.x, &mut s.jacobian);
        let m0 = self.inner.num_constraints();
        for r in 0..m0 {
            let (start, w) = s.jacobian.window(r);
            let (y_start, out) = jacobian.window_mut(r);
            out.fill(0.0);
            for (i, &v) in w.iter().enumerate() {
                out[self.to_y[start + i] - y_start] = v;
            }
        }
        let axes = self.markers.axes;
        let cache = self.markers.link_values(&s.x);
        for (l, (_, forms)) in self.markers.links.iter().enumerate() {
            for (a, form) in forms.iter().take(axes).enumerate() {
                let row = cache.gradient(axes * l + a, form.len());
                let (y_start, out) = jacobian.window_mut(m0 + axes * l + a);
                out.fill(0.0);
                for (i, &v) in row.iter().enumerate() {
                    out[self.to_y[form.offset() + i] - y_start] = v;
                }
                out[self.positions[l] + a - y_start] = -self.position_scale;
                if l > 0 {
                    out[self.positions[l - 1] + a - y_start] = self.position_scale;
                }
            }
        }
    }

    fn hessian_bandwidth(&self) -> usize {
        // Every coefficient term spans at most `bx + 1` coefficient unknowns; the positions
        // only touch themselves.
        let bx = self
            .inner
            .hessian_bandwidth()
            .max(self.markers.max_window().saturating_sub(1));
        let last = self.to_y.len() - 1;
        (0..=last)
            .map(|i| self.to_y[(i + bx).min(last)] - self.to_y[i])
            .max()
            .unwrap_or(0)
    }

    fn hessian_pattern(&self) -> Hessian {
        Hessian {
            band: SymmetricBand::zeros(self.n, self.hessian_bandwidth()),
            chain: Chain::empty(self.n),
            // The positions: `w` on the diagonal, nothing else.
            diagonal: self
                .positions
                .iter()
                .flat_map(|&at| at..at + self.markers.axes)
                .collect(),
        }
    }

    fn lagrangian_hessian(&self, y: &[f64], multipliers: &[f64], hessian: &mut Hessian) {
        let s = &mut *self.scratch.borrow_mut();
        self.coefficients(y, &mut s.x);
        hessian.clear();
        let mut sink = Mapped {
            band: &mut hessian.band,
            to_y: &self.to_y,
            band_targets: &self.constant_targets,
        };
        self.inner
            .add_local_objective_hessian(&s.x, &mut sink, true);
        self.curvature.add_to(multipliers, &mut hessian.band);
        let axes = self.markers.axes;
        for &at in &self.positions {
            for a in at..at + axes {
                hessian
                    .band
                    .add_lower(a, a, self.position_scale.powi(2) * self.markers.weight);
            }
        }
    }

    // The start Hessian stays the default. The lifted analogues of the coefficient form's
    // (zero links' multipliers, or those of the previous frame's residuals; zero length
    // multipliers on a warm start) took exact tracked frames at N = 12-50 from 4 to 3
    // iterations, but noisy ones at N = 200 from 27 to 32-41, and cold starts at N = 6-100
    // one to three more (`docs/performance-history.md`).

    fn num_gauge_rows(&self) -> usize {
        self.inner.num_gauge_rows()
    }

    fn gauge_pattern(&self) -> RowWindows {
        let inner = self.inner.gauge_pattern();
        let rows = (0..inner.nrows()).map(|r| {
            let (start, w) = inner.window(r);
            self.window(start, w.len())
        });
        RowWindows::new(self.n, rows.collect::<Vec<_>>())
    }

    fn gauge_rows(&self, y: &[f64], rows: &mut RowWindows) {
        let s = &mut *self.scratch.borrow_mut();
        self.coefficients(y, &mut s.x);
        self.inner.gauge_rows(&s.x, &mut s.gauge);
        for r in 0..s.gauge.nrows() {
            let (start, w) = s.gauge.window(r);
            rows.set_start(r, self.to_y[start]);
            let (y_start, out) = rows.window_mut(r);
            out.fill(0.0);
            for (i, &v) in w.iter().enumerate() {
                out[self.to_y[start + i] - y_start] = v;
            }
        }
    }

    /// The gauge moves only the coefficients: positions and links are invariant under it.
    fn has_gauge_orbit(&self) -> bool {
        self.inner.has_gauge_orbit()
    }

    fn shifted_newton(&self) -> bool {
        self.inner.shifted_newton()
    }

    /// The coefficient problem's retraction on the coefficients, the positions added.
    fn retract(&self, y: &[f64], d: &[f64], out: &mut [f64]) -> f64 {
        for ((o, y), d) in out.iter_mut().zip(y).zip(d) {
            *o = y + d;
        }
        let s = &mut *self.scratch.borrow_mut();
        self.coefficients(y, &mut s.x);
        self.coefficients(d, &mut s.step);
        let largest = self.inner.retract(&s.x, &s.step, &mut s.retracted);
        for (&v, &i) in s.retracted.iter().zip(&self.to_y) {
            out[i] = v;
        }
        largest
    }

    /// The coefficient problem's transport on the coefficient blocks (the positions move on
    /// a straight line).
    fn transport(&self, y: &[f64], d: &[f64], v: &mut [f64]) {
        let s = &mut *self.scratch.borrow_mut();
        self.coefficients(y, &mut s.x);
        self.coefficients(d, &mut s.step);
        self.coefficients(v, &mut s.retracted);
        self.inner.transport(&s.x, &s.step, &mut s.retracted);
        for (&w, &i) in s.retracted.iter().zip(&self.to_y) {
            v[i] = w;
        }
    }

    /// The coefficient problem's term, on the coefficient blocks (the positions move on a
    /// straight line).
    fn add_retraction_curvature(
        &self,
        y: &[f64],
        lagrangian_gradient: &[f64],
        hessian: &mut Hessian,
    ) {
        let s = &mut *self.scratch.borrow_mut();
        self.coefficients(y, &mut s.x);
        self.coefficients(lagrangian_gradient, &mut s.step);
        let mut sink = Mapped {
            band: &mut hessian.band,
            to_y: &self.to_y,
            band_targets: &self.constant_targets,
        };
        self.inner
            .add_retraction_curvature_to(&s.x, &s.step, &mut sink);
    }

    /// The coefficient problem's measure (the knots), on the step's coefficient part.
    fn shape_change(&self, y: &[f64], d: &[f64]) -> Option<f64> {
        let s = &mut *self.scratch.borrow_mut();
        self.coefficients(y, &mut s.x);
        self.coefficients(d, &mut s.step);
        self.inner.shape_change(&s.x, &s.step)
    }

    /// The positions' unknowns are `p / position_scale`.
    fn unknown_units(&self, units: &mut [f64]) {
        for &at in &self.positions {
            units[at..at + self.markers.axes].fill(self.position_scale);
        }
    }

    fn gauge_orbit(&self, y: &[f64], orbit: &mut [f64]) {
        let s = &mut *self.scratch.borrow_mut();
        self.coefficients(y, &mut s.x);
        self.inner.gauge_orbit(&s.x, &mut s.orbit);
        orbit.fill(0.0);
        for (&o, &i) in s.orbit.iter().zip(&self.to_y) {
            orbit[i] = o;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::benchmark::{estimate_only, rod, Sensors};
    use crate::layout::{Layout, Mode};
    use crate::problem::Selection;
    use crate::reconstruct::warm_start;
    use crate::solver::{check_derivatives, solve, SolverOptions, SolverWorkspace, Termination};
    use crate::study::noise::{perturbed, SensorNoise};
    use crate::NoiseModel;
    use rand::SeedableRng;

    fn problem(m: &Measurements, noise: &NoiseModel) -> ReconstructionProblem {
        let n = m.num_segments();
        let layout = Layout {
            mode: Mode::Spatial,
            num_segments: n,
        };
        let selection = Selection {
            positions: true,
            tangents: m.tangent_knots().next().is_some(),
        };
        let unit = m.total_length_mm() / n as f64;
        ReconstructionProblem::map(layout, m, unit, selection, noise)
    }

    #[test]
    fn lifted_derivatives_match_finite_differences() {
        // An unseen knot: one link spans two segments. At N = 12 the positions' unknowns
        // are scaled (`position_scale_for`), and the solver reads them in natural units.
        for (n, unseen, links) in [(4, 2, 3), (12, 5, 11)] {
            let m = rod(n, Sensors::Fusion, 1.0)
                .unwrap()
                .without_position(unseen)
                .unwrap();
            let noise = NoiseModel {
                sigma_position_mm: 20.0,
                ..NoiseModel::default()
            };
            // The coefficient problem's first model sums its constant Hessian in a band as
            // wide as its markers' links: lifted, that band is made anew, narrower.
            let coefficients = problem(&m, &noise);
            let x: Vec<f64> = (0..coefficients.num_variables())
                .map(|i| (i as f64 * 0.4).cos())
                .collect();
            let mut hessian = coefficients.hessian_pattern();
            let lambda = vec![0.5; coefficients.num_constraints()];
            coefficients.lagrangian_hessian(&x, &lambda, &mut hessian);
            let lifted = LiftedProblem::new(coefficients);
            assert_eq!(lifted.num_links(), links);
            let scale = position_scale_for(n);
            assert_eq!(lifted.position_scale, scale);
            assert_eq!(scale > 1.0, n == 12, "N = {n}: {scale}");
            let mut units = vec![1.0; lifted.num_variables()];
            lifted.unknown_units(&mut units);
            let scaled: Vec<usize> = (0..units.len()).filter(|&i| units[i] != 1.0).collect();
            let positions: Vec<usize> =
                lifted.positions.iter().flat_map(|&at| at..at + 3).collect();
            assert_eq!(
                scaled,
                if scale > 1.0 { positions } else { vec![] },
                "N = {n}"
            );
            let y: Vec<f64> = (0..lifted.num_variables())
                .map(|i| (i as f64 * 0.7).sin())
                .collect();
            let lambda: Vec<f64> = (0..lifted.num_constraints())
                .map(|i| (i as f64 * 0.3).cos())
                .collect();
            let check = check_derivatives(&lifted, &y, &lambda, 1e-5, 1.0);
            assert!(check.max_error() < 1e-7, "N = {n}: {check:?}");
        }
    }

    /// The constraints depend on the coefficient pairs' phases only through their
    /// differences: where every pair turns by one angle (the gauge), the lifted constraints
    /// keep their values, and their Jacobian there gives a transported direction what the
    /// start's Jacobian gives the direction itself. Untransported, it misses by the turn.
    #[test]
    fn transported_directions_meet_the_turned_jacobian() {
        let m = rod(6, Sensors::Fusion, 1.0).unwrap();
        let lifted = LiftedProblem::new(problem(&m, &NoiseModel::default()));
        let (n, rows) = (lifted.num_variables(), lifted.num_constraints());
        let y: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin() + 0.3).collect();
        let mut orbit = vec![0.0; n];
        lifted.gauge_orbit(&y, &mut orbit);
        let d: Vec<f64> = orbit.iter().map(|o| 0.8 * o).collect();
        let mut turned = vec![0.0; n];
        assert!((lifted.retract(&y, &d, &mut turned) - 0.8).abs() < 1e-12);
        let (mut before, mut after) = (vec![0.0; rows], vec![0.0; rows]);
        lifted.constraints(&y, &mut before);
        lifted.constraints(&turned, &mut after);
        let gap = |a: &[f64], b: &[f64]| {
            a.iter()
                .zip(b)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
        };
        assert!(gap(&before, &after) < 1e-12, "{}", gap(&before, &after));
        let product = |at: &[f64], v: &[f64]| {
            let mut jacobian = lifted.jacobian_pattern();
            lifted.constraint_jacobian(at, &mut jacobian);
            let mut out = vec![0.0; rows];
            jacobian.mul_vec(v, &mut out);
            out
        };
        let v: Vec<f64> = (0..n).map(|i| (i as f64 * 1.3).cos()).collect();
        let mut carried = v.clone();
        lifted.transport(&y, &d, &mut carried);
        let start = product(&y, &v);
        let scale = start.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(gap(&start, &product(&turned, &carried)) < 1e-12 * scale);
        assert!(gap(&start, &product(&turned, &v)) > 0.1 * scale);
    }

    /// The lifted problem has the coefficient problem's minimizer and length multipliers,
    /// and reaches it in fewer iterations, on noisy markers with an occluded one.
    #[test]
    fn lifting_keeps_the_minimizer_and_cuts_the_iterations() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let noise = SensorNoise::gaussian(1.0, 2.5);
        for (n, sensors, occluded) in [
            (6, Sensors::Vision, None),
            (12, Sensors::Fusion, Some(5)),
            (40, Sensors::Vision, Some(17)),
        ] {
            let mut truth = rod(n, sensors, 1.0).unwrap();
            if let Some(k) = occluded {
                truth = truth.without_position(k).unwrap();
            }
            let m = perturbed(&truth, &noise, &mut rng);
            let previous = crate::reconstruct(&rod(n, sensors, 0.99).unwrap(), &estimate_only())
                .unwrap()
                .spline;
            let coefficients = problem(&m, &NoiseModel::default());
            let unit = m.total_length_mm() / n as f64;
            let start = warm_start(coefficients.layout(), &previous, unit).unwrap();
            let options = SolverOptions::default();
            let mut workspace = SolverWorkspace::new(&coefficients);
            let plain = solve(&coefficients, &start, &options, &mut workspace);
            assert_eq!(plain.termination, Termination::Converged, "N = {n}");
            let lifted = LiftedProblem::new(coefficients.clone());
            let mut y = vec![0.0; lifted.num_variables()];
            lifted.lift(&start, &mut y);
            let mut lifted_workspace = SolverWorkspace::new(&lifted);
            let report = solve(&lifted, &y, &options, &mut lifted_workspace);
            assert_eq!(report.termination, Termination::Converged, "N = {n}");
            // Noisy markers make the links' multipliers (the chain's tension) large, and the
            // model of the constraint curvature fails sooner than on exact data: fewer
            // iterations (5, 9, 26 here), not a constant number.
            assert!(
                report.iterations <= plain.iterations,
                "N = {n}: {} lifted iterations, {} in coefficients",
                report.iterations,
                plain.iterations
            );
            let mut x = vec![0.0; start.len()];
            lifted.coefficients(lifted_workspace.solution(), &mut x);
            let (f_plain, f_lifted) = (
                coefficients.objective(workspace.solution()),
                coefficients.objective(&x),
            );
            assert!(
                (f_plain - f_lifted).abs() <= 1e-8 * f_plain,
                "N = {n}: {f_plain} vs {f_lifted}"
            );
            let mut knots = vec![nalgebra::Vector3::zeros(); n + 1];
            let mut plain_knots = knots.clone();
            let base = m.base_position_mm();
            coefficients.knot_positions_mm(&x, unit, base, &mut knots);
            coefficients.knot_positions_mm(workspace.solution(), unit, base, &mut plain_knots);
            for (k, (a, b)) in knots.iter().zip(&plain_knots).enumerate() {
                assert!(
                    (a - b).norm() < 1e-6,
                    "N = {n}, knot {k}: {} mm",
                    (a - b).norm()
                );
            }
            // The length multipliers enter the posterior: they must be the same.
            let lengths = coefficients.num_constraints();
            let scale = workspace
                .multipliers()
                .iter()
                .fold(1.0, |s: f64, v| s.max(v.abs()));
            for (a, b) in lifted_workspace.multipliers()[..lengths]
                .iter()
                .zip(workspace.multipliers())
            {
                assert!(
                    (a - b).abs() < 1e-6 * scale,
                    "N = {n}: multiplier {a} vs {b}"
                );
            }
        }
    }

    /// On exact markers the multipliers vanish at the solution, the model of the links is
    /// exact to second order there, and a warm start takes a few iterations whatever N (the
    /// coefficient form: 35 at N = 50).
    #[test]
    fn exact_markers_take_a_few_iterations_at_any_length() {
        for (n, sensors) in [(12, Sensors::Vision), (50, Sensors::Fusion)] {
            let previous = crate::reconstruct(&rod(n, sensors, 0.99).unwrap(), &estimate_only())
                .unwrap()
                .spline;
            let m = rod(n, sensors, 1.0).unwrap();
            let coefficients = problem(&m, &NoiseModel::default());
            let unit = m.total_length_mm() / n as f64;
            let start = warm_start(coefficients.layout(), &previous, unit).unwrap();
            let lifted = LiftedProblem::new(coefficients);
            let mut y = vec![0.0; lifted.num_variables()];
            lifted.lift(&start, &mut y);
            let mut workspace = SolverWorkspace::new(&lifted);
            let report = solve(&lifted, &y, &SolverOptions::default(), &mut workspace);
            assert_eq!(report.termination, Termination::Converged, "N = {n}");
            assert!(
                report.iterations <= 6,
                "N = {n}: {} iterations",
                report.iterations
            );
        }
    }
}
