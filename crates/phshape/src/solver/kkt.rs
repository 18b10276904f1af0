//! The two linear systems of an SQP iteration, banded.
//!
//! * [`NormalEquations`]: `(A A^T + eps I) y = r` for the constraint and gauge rows `A`, the
//!   projection onto their null space, minimum-norm corrections and least-squares
//!   multipliers. Rows sorted by their first column make `A A^T` a band (rows overlap only
//!   with near neighbours), factored by [`BandCholesky`].
//! * [`LiftedKkt`]: the Newton-KKT system `[[W, A^T], [A, 0]] [t; y] = [-r; 0]` with
//!   `W = B + G^T L^T D L G` ([`Hessian`]). The chain is lifted: with `u = L^T D L G t`,
//!   `G t = L^{-1} D^{-1} L^{-T} u = T u`, and `L^{-1}` is a block difference, so `T` is
//!   block tridiagonal (`T_jj = 1/w_j + 1/w_{j-1}`, `T_{j,j-1} = -1/w_{j-1}`). The system
//!   `[[B, A^T, G^T], [A, 0, 0], [G, 0, -T]]`, every unknown placed at the middle of the
//!   columns it touches, is a band whose width does not grow with the number of segments; it
//!   is symmetric and indefinite, factored as `L D L^T` in that order without pivoting
//!   ([`BandLu::factor_symmetric`]: a constraint row's pivot is `-sum a_j^2 / d_j` over the
//!   half of its window placed before it), checked by its first solve's residual, with
//!   [`BandLu`]'s LU with partial pivoting the fallback.
//!
//! The gauge (method note 3.2) can be a whole orbit, a dense row. The normal equations
//! border it onto the band (a Schur complement). The KKT system is factored with a local
//! stand-in row and corrected by Sherman-Morrison-Woodbury (a rank-two change: two extra
//! solves and a 2 x 2 system), or, for systems small enough to be stored densely, takes the
//! dense row directly. Short chains are likewise added densely instead of lifted.
//!
//! Unknowns with a diagonal Hessian ([`Hessian::diagonal`]: the lifted marker positions) are
//! eliminated before the factorization: `t_p = (r_p - sum_i A_ip y_i) / W_pp`, and the rows
//! that share such an unknown are coupled by `-A_ip A_jp / W_pp` (a Schur complement on a
//! diagonal block), which keeps the band of the lifted problem narrow.
//!
//! Both keep their ordering while the row windows stay put (the local gauge row moves only
//! when the largest coefficient pair changes) and reuse every buffer.

use super::hessian::Hessian;
use super::sparse::{dot, with_const_length, BandCholesky, BandLu, RowWindows, SymmetricBand};

/// Relative regularization of `A A^T` (rank-deficient constraint Jacobians), when its
/// factorization without one meets a pivot below [`UNSHIFTED_PIVOT_FLOOR`] of its diagonal
/// entry.
const PROJECTION_REGULARIZATION: f64 = 1e-13;
/// The smallest pivot of `A A^T`, relative to its diagonal entry, factored without the
/// regularization (smaller: the row is nearly a combination of the earlier ones).
const UNSHIFTED_PIVOT_FLOOR: f64 = 1e-10;
/// A regularized normal-equations solve whose residual after one refinement step (which
/// removes the regularization's bias, about `PROJECTION_REGULARIZATION` times the
/// conditioning) is below this share of its right-hand side is not refined further: what
/// is left is roundoff.
const REFINED_RESIDUAL: f64 = 1e-14;
/// Extra bandwidth reserved when a system is first ordered: the gauge row moves with the
/// largest coefficient pair and widens the band by a row or two, which then needs no new
/// memory.
const BAND_MARGIN: usize = 8;

/// `u . v` over the columns two row windows share.
fn overlap_dot(su: usize, u: &[f64], sv: usize, v: &[f64]) -> f64 {
    let (lo, hi) = (su.max(sv), (su + u.len()).min(sv + v.len()));
    if lo < hi {
        dot(&u[lo - su..hi - su], &v[lo - sv..hi - sv])
    } else {
        0.0
    }
}

/// One entry of the band of `J J^T` (sorted order) whose two rows overlap: the dot product
/// of `len` values of each, from `first` and `second` in the rows' value storage
/// ([`RowWindows::values`]), stored at `target` of the band's storage.
#[derive(Clone, Copy, Debug, Default)]
struct GramEntry {
    target: usize,
    first: usize,
    second: usize,
    len: usize,
}

/// The entries of `J J^T` listed in `entries`, each a product of `L` values of two rows.
fn gram_products<const L: usize>(entries: &[GramEntry], values: &[f64], stored: &mut [f64]) {
    for e in entries {
        let (u, v): (&[f64; L], &[f64; L]) = (
            values[e.first..e.first + L].try_into().expect("L values"),
            values[e.second..e.second + L].try_into().expect("L values"),
        );
        stored[e.target] = dot(u, v);
    }
}

/// Factored normal equations of the rows `A`.
#[derive(Debug, Default)]
pub(super) struct NormalEquations {
    /// Row indices of `A` sorted by first column.
    order: Vec<usize>,
    /// Starts and lengths of the rows when `order` was made.
    starts: Vec<usize>,
    lens: Vec<usize>,
    /// The overlapping pairs of rows within the band, found with `order`: forming `J J^T`
    /// is then one dot product per entry (at N = 100 the window arithmetic of every pair
    /// cost more than the products).
    gram: Vec<GramEntry>,
    /// `gram` sorted by the products' lengths: each length's entries end at its `usize`
    /// (the rows' windows have a few lengths, and a product of a fixed length is unrolled).
    gram_lengths: Vec<(usize, usize)>,
    /// The entries in the order they are found, and where each length's run starts, while
    /// `gram` is sorted.
    gram_found: Vec<GramEntry>,
    gram_run_starts: Vec<usize>,
    normal: Option<SymmetricBand>,
    cholesky: BandCholesky,
    ok: bool,
    /// A right-hand side in band (sorted) order.
    sorted: Vec<f64>,
    /// The residual of iterative refinement.
    rows: Vec<f64>,
    /// The right-hand side a projection, correction or multiplier estimate builds.
    input: Vec<f64>,
    /// `A^T y`.
    columns: Vec<f64>,
    /// Trailing rows of `A` that are dense (a whole gauge orbit), bordered onto the band:
    /// `J G^T` and its band solve, and the Schur complement `G G^T - G J^T (J J^T)^{-1} J G^T`.
    border: usize,
    coupling: Vec<f64>,
    coupling_solved: Vec<f64>,
    solution: Vec<f64>,
    schur: f64,
    /// The regularization of the last factorization (zero when the rows needed none).
    shift: f64,
    /// The rows' values the factorization is of ([`Self::update`]).
    factored_values: Vec<f64>,
}

impl NormalEquations {
    fn reorder(&mut self, a: &RowWindows, border: usize) {
        assert!(border <= 1, "at most one dense border row");
        self.border = border;
        let r = a.nrows() - border;
        let unchanged = self.starts.len() == r
            && self.normal.is_some()
            && (0..r).all(|i| {
                let (start, values) = a.window(i);
                start == self.starts[i] && values.len() == self.lens[i]
            });
        if unchanged {
            return;
        }
        self.starts.clear();
        self.starts.extend((0..r).map(|i| a.window(i).0));
        self.lens.clear();
        self.lens.extend((0..r).map(|i| a.window(i).1.len()));
        self.order.clear();
        self.order.extend(0..r);
        let starts = &self.starts;
        self.order.sort_unstable_by_key(|&i| (starts[i], i));
        // Rows p < q (sorted) overlap only if q starts before p ends.
        let mut bandwidth = 0;
        for p in 0..r {
            let (start, w) = a.window(self.order[p]);
            let end = start + w.len();
            let reach = self.order[p..].partition_point(|&i| self.starts[i] < end);
            bandwidth = bandwidth.max(reach.saturating_sub(1));
        }
        self.shape_band(r, bandwidth);
        // (The reshaped band is zero: the factorizations write only the entries below.)
        let normal = self.normal.as_ref().expect("shaped");
        self.gram_found.clear();
        for p in 0..r {
            let (sp, wp) = a.window(self.order[p]);
            for q in p..(p + bandwidth + 1).min(r) {
                let (sq, wq) = a.window(self.order[q]);
                let (lo, hi) = (sp.max(sq), (sp + wp.len()).min(sq + wq.len()));
                if lo < hi {
                    self.gram_found.push(GramEntry {
                        target: normal.storage_index(q, p),
                        first: a.value_offset(self.order[p]) + lo - sp,
                        second: a.value_offset(self.order[q]) + lo - sq,
                        len: hi - lo,
                    });
                }
            }
        }
        self.sort_gram_by_length();
        self.size_vectors(r, a.ncols());
    }

    /// The band of `J J^T`, zero, for `r` rows of the given bandwidth.
    fn shape_band(&mut self, r: usize, bandwidth: usize) {
        match &mut self.normal {
            Some(normal) => normal.reshape(r, bandwidth),
            slot => *slot = Some(SymmetricBand::zeros(r, bandwidth)),
        }
    }

    /// Room for the rows `a` as ordered with a bandwidth `BAND_MARGIN` wider, so that a
    /// moving gauge row does not allocate ([`Self::prepare`]: a workspace's tracked
    /// frames reorder only for it).
    fn reserve_margin(&mut self, a: &RowWindows) {
        fn reserve_total<T>(v: &mut Vec<T>, capacity: usize) {
            v.reserve(capacity.saturating_sub(v.len()));
        }
        let normal = self.normal.as_mut().expect("ordered");
        let entries = normal.dim() * (normal.bandwidth() + 1 + BAND_MARGIN);
        normal.reserve_bandwidth(BAND_MARGIN);
        reserve_total(&mut self.gram, entries);
        reserve_total(&mut self.gram_found, entries);
        reserve_total(&mut self.gram_lengths, a.max_window() + 1 + BAND_MARGIN);
        reserve_total(&mut self.gram_run_starts, a.max_window() + 2 + BAND_MARGIN);
    }

    /// The vectors of `r` band rows (`border` past them) and `ncols` columns.
    fn size_vectors(&mut self, r: usize, ncols: usize) {
        let border = self.border;
        self.sorted.resize(r, 0.0);
        self.rows.resize(r + border, 0.0);
        self.coupling.resize(r, 0.0);
        self.coupling_solved.resize(r, 0.0);
        self.solution.resize(r + border, 0.0);
        self.columns.resize(ncols, 0.0);
    }

    /// `gram_found` into `gram`, by the products' lengths, and `gram_lengths`: a counting
    /// sort, stable, so that each length's entries keep the increasing targets they were
    /// found in (the order of a comparison sort by length and target, which took 60 % of
    /// this ordering at N = 100). Each entry writes its own place: the order does not
    /// change the values.
    fn sort_gram_by_length(&mut self) {
        let longest = self.gram_found.iter().map(|e| e.len).max().unwrap_or(0);
        let starts = &mut self.gram_run_starts;
        starts.clear();
        starts.resize(longest + 2, 0);
        for e in &self.gram_found {
            starts[e.len + 1] += 1;
        }
        self.gram_lengths.clear();
        for len in 0..=longest {
            let count = starts[len + 1];
            starts[len + 1] += starts[len];
            if count > 0 {
                self.gram_lengths.push((len, starts[len + 1]));
            }
        }
        self.gram.clear();
        self.gram
            .resize(self.gram_found.len(), GramEntry::default());
        for e in &self.gram_found {
            self.gram[starts[e.len]] = *e;
            starts[e.len] += 1;
        }
    }

    /// Orders the rows `a` (the last `border` of them dense) and sizes every buffer for them
    /// (done by the first factorization otherwise).
    pub fn prepare(&mut self, a: &RowWindows, border: usize) {
        if a.nrows() > 0 {
            self.reorder(a, border);
            self.reserve_margin(a);
            self.size_factorization(a);
        }
    }

    /// [`Self::prepare`] for rows `a` of the windows `ordered` was prepared for (the same
    /// rows in other units): the order and the band's entries are copied, not found again
    /// (finding them was 4 % of a one-shot N = 100 vision solve).
    pub fn prepare_as(&mut self, ordered: &Self, a: &RowWindows, border: usize) {
        let r = a.nrows().saturating_sub(border);
        let Some(band) = ordered
            .normal
            .as_ref()
            .filter(|_| ordered.border == border && ordered.starts.len() == r)
        else {
            return self.prepare(a, border);
        };
        debug_assert!((0..r).all(|i| {
            let (start, values) = a.window(i);
            (start, values.len()) == (ordered.starts[i], ordered.lens[i])
        }));
        self.border = border;
        self.order.clone_from(&ordered.order);
        self.starts.clone_from(&ordered.starts);
        self.lens.clone_from(&ordered.lens);
        self.gram.clone_from(&ordered.gram);
        self.gram_lengths.clone_from(&ordered.gram_lengths);
        self.shape_band(band.dim(), band.bandwidth());
        self.reserve_margin(a);
        self.size_vectors(r, a.ncols());
        self.size_factorization(a);
    }

    /// Drops the last factorization (its order is kept: [`Self::prepare`] keeps it only for
    /// rows of the same windows).
    pub fn forget_factorization(&mut self) {
        self.ok = false;
        self.factored_values.clear();
        self.shift = 0.0;
    }

    /// The buffers of a factorization of the ordered rows `a`.
    fn size_factorization(&mut self, a: &RowWindows) {
        self.input.resize(a.nrows(), 0.0);
        self.factored_values.reserve(a.values().len());
        self.cholesky
            .prepare(self.normal.as_ref().expect("ordered"));
    }

    /// The normal equations for the rows `a` (the last `border` of them dense), factored
    /// unless the last factorization is of the same rows: a tracked frame starts where the
    /// last one ended (its rows do not depend on the data), a fifth of the factorizations
    /// of a tracked N = 100 vision frame.
    pub fn update(&mut self, a: &RowWindows, border: usize) {
        let unchanged = self.ok
            && border == self.border
            && a.nrows() == self.order.len() + border
            && (0..a.nrows() - border).all(|i| {
                let (start, values) = a.window(i);
                start == self.starts[i] && values.len() == self.lens[i]
            })
            && a.values() == self.factored_values.as_slice();
        if !unchanged {
            self.factor(a, border);
        }
    }

    /// Factors `A A^T` for the rows `a`, the last `border` (0 or 1) of them dense; plus
    /// `eps I` if its rows are nearly dependent.
    pub fn factor(&mut self, a: &RowWindows, border: usize) {
        self.ok = false;
        self.factored_values.clear();
        self.factored_values.extend_from_slice(a.values());
        if a.nrows() == 0 {
            return;
        }
        self.reorder(a, border);
        self.columns.resize(a.ncols(), 0.0);
        let normal = self.normal.as_mut().expect("ordered");
        let r = a.nrows() - border;
        let values = a.values();
        // Every entry the rows' overlaps can make nonzero is written (the others stay zero
        // from the reshape): no clearing.
        let stored = normal.values_mut();
        let mut start = 0;
        for &(len, end) in &self.gram_lengths {
            let entries = &self.gram[start..end];
            with_const_length!(
                len,
                [1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24],
                gram_products(entries, values, stored),
                for e in entries {
                    stored[e.target] = dot(
                        &values[e.first..e.first + len],
                        &values[e.second..e.second + len],
                    );
                }
            );
            start = end;
        }
        let border_norm = if border == 1 {
            let (_, g) = a.window(r);
            dot(g, g)
        } else {
            0.0
        };
        let diagonal = if r > 0 { normal.max_diagonal() } else { 0.0 };
        // Unregularized if the rows are clearly independent (no bias to refine away),
        // regularized otherwise.
        if !self.factor_shifted(a, border_norm, 0.0, UNSHIFTED_PIVOT_FLOOR) {
            let shift = PROJECTION_REGULARIZATION * diagonal.max(border_norm).max(1e-300);
            self.factor_shifted(a, border_norm, shift, 0.0);
        }
    }

    /// Factors the assembled `A A^T + shift I`, the border row (squared norm `border_norm`)
    /// by its Schur complement; `false` (and not `ok`) at a pivot, or a Schur complement,
    /// below `floor` of its diagonal entry.
    fn factor_shifted(&mut self, a: &RowWindows, border_norm: f64, shift: f64, floor: f64) -> bool {
        let r = a.nrows() - self.border;
        let normal = self.normal.as_ref().expect("ordered");
        self.shift = shift;
        self.ok = r == 0 || self.cholesky.factor_with_pivot_floor(normal, shift, floor);
        if self.ok && self.border == 1 {
            let (sg, g) = a.window(r);
            for i in 0..r {
                let (si, wi) = a.window(i);
                self.coupling[i] = overlap_dot(si, wi, sg, g);
            }
            let (coupling, mut solved) = (
                std::mem::take(&mut self.coupling),
                std::mem::take(&mut self.coupling_solved),
            );
            self.band_solve(&coupling, &mut solved);
            (self.coupling, self.coupling_solved) = (coupling, solved);
            self.schur = border_norm + shift - dot(&self.coupling, &self.coupling_solved);
            self.ok = self.schur > floor * (border_norm + shift)
                && self.schur > 0.0
                && self.schur.is_finite();
        }
        self.ok
    }

    /// Whether the last factorization succeeded.
    #[cfg(test)]
    pub fn is_ok(&self) -> bool {
        self.ok
    }

    /// `out = (J J^T + eps I)^{-1} rhs` for the banded rows, in their original order.
    fn band_solve(&mut self, rhs: &[f64], out: &mut [f64]) {
        if self.order.is_empty() {
            return;
        }
        for (p, &i) in self.order.iter().enumerate() {
            self.sorted[p] = rhs[i];
        }
        self.cholesky.solve_in_place(&mut self.sorted);
        for (p, &i) in self.order.iter().enumerate() {
            out[i] = self.sorted[p];
        }
    }

    /// `out (+)= (A A^T + eps I)^{-1} rhs`, the border by its Schur complement.
    fn solve_once(&mut self, rhs: &[f64], out: &mut [f64], accumulate: bool) {
        let r = self.order.len();
        let mut y = std::mem::take(&mut self.solution);
        y.resize(r + self.border, 0.0);
        self.band_solve(&rhs[..r], &mut y[..r]);
        if self.border == 1 {
            let y2 = (rhs[r] - dot(&self.coupling, &y[..r])) / self.schur;
            for (v, c) in y[..r].iter_mut().zip(&self.coupling_solved) {
                *v -= c * y2;
            }
            y[r] = y2;
        }
        for (o, v) in out.iter_mut().zip(&y) {
            if accumulate {
                *o += v;
            } else {
                *o = *v;
            }
        }
        self.solution = y;
    }

    /// `out = (A A^T)^{-1} rhs`; `false` if not factored.
    ///
    /// Unregularized, one solve: the Cholesky factorization is backward stable, and
    /// refinement in the same precision leaves the forward error at the conditioning times
    /// the roundoff where it was (stop 25: 41 of the 105 solves of 20 tracked N = 100
    /// vision frames were refined once; without, the frames take the same iterations and
    /// 4.7 % fewer instructions). Regularized, with up to two steps of iterative refinement
    /// that remove the bias of the regularization wherever `A A^T` is nonsingular (the
    /// second only if the residual after the first is above [`REFINED_RESIDUAL`]).
    pub fn solve(&mut self, a: &RowWindows, rhs: &[f64], out: &mut [f64]) -> bool {
        if !self.ok {
            return false;
        }
        self.solve_once(rhs, out, false);
        if self.shift == 0.0 {
            return true;
        }
        let mut residual = std::mem::take(&mut self.rows);
        let size = rhs.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for step in 0..2 {
            self.columns.fill(0.0);
            a.tr_mul_vec_add(out, 1.0, &mut self.columns);
            a.mul_vec(&self.columns, &mut residual);
            for (res, r) in residual.iter_mut().zip(rhs) {
                *res = r - *res;
            }
            if step > 0 && residual.iter().all(|v| v.abs() <= REFINED_RESIDUAL * size) {
                break;
            }
            self.solve_once(&residual, out, true);
        }
        self.rows = residual;
        true
    }

    /// `out = v - A^T (A A^T)^{-1} A v`; `rows` is scratch of `A`'s row count.
    pub fn project(&mut self, a: &RowWindows, v: &[f64], out: &mut [f64], rows: &mut [f64]) {
        out.copy_from_slice(v);
        if !self.ok {
            return;
        }
        let mut av = std::mem::take(&mut self.input);
        av.resize(a.nrows(), 0.0);
        a.mul_vec(v, &mut av);
        let solved = self.solve(a, &av, rows);
        self.input = av;
        if solved {
            a.tr_mul_vec_add(rows, -1.0, out);
        }
    }

    /// `out = -A^T (A A^T)^{-1} [c; 0]`, the minimum-norm `y` with `A y = -[c; 0]` (`c` for
    /// the first rows); `rows` is scratch of `A`'s row count.
    pub fn min_norm_correction(
        &mut self,
        a: &RowWindows,
        c: &[f64],
        out: &mut [f64],
        rows: &mut [f64],
    ) {
        out.fill(0.0);
        if !self.ok {
            return;
        }
        let mut full = std::mem::take(&mut self.input);
        full.resize(a.nrows(), 0.0);
        full.fill(0.0);
        full[..c.len()].copy_from_slice(c);
        let solved = self.solve(a, &full, rows);
        self.input = full;
        if solved {
            a.tr_mul_vec_add(rows, -1.0, out);
        }
    }

    /// The least-squares multipliers `argmin |g + A^T y|` into `out`; `false` if not factored.
    pub fn multipliers(&mut self, a: &RowWindows, g: &[f64], out: &mut [f64]) -> bool {
        if !self.ok {
            return false;
        }
        let mut ag = std::mem::take(&mut self.input);
        ag.resize(a.nrows(), 0.0);
        a.mul_vec(g, &mut ag);
        for v in &mut ag {
            *v = -*v;
        }
        let solved = self.solve(a, &ag, out);
        self.input = ag;
        solved
    }
}

/// Which block of the lifted KKT system an unknown belongs to, in placement order at a tie.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Block {
    Primal,
    Row,
    Chain,
}

/// The factored lifted Newton-KKT system.
#[derive(Debug, Default)]
pub(super) struct LiftedKkt {
    /// Position of each unknown (primal, rows of `A`, chain rows) in the band order.
    position: Vec<usize>,
    placement: Vec<(usize, Block, usize)>,
    /// Starts of `A`'s rows, primal and chain sizes when `position` was made.
    signature: Vec<usize>,
    bandwidth: usize,
    lu: BandLu,
    ok: bool,
    work: Vec<f64>,
    /// The whole-orbit gauge row, when it replaces the last (local) row of `A`: the system
    /// with it is the factored one plus the rank-two change `e_q d^T + d e_q^T`
    /// (`d` = orbit - local row), solved by the Sherman-Morrison-Woodbury formula from two
    /// extra solves `Z = K^{-1} [e_q, d]` and the 2 x 2 capacitance matrix.
    woodbury: bool,
    /// The factorization brings the whole orbit through the Woodbury correction, not made
    /// yet: it is made at the first solve that needs the orbit's gauge
    /// ([`Self::solve_with_rows`]), and [`Self::solve_with_local_gauge`] does without it.
    correction_pending: bool,
    /// Whether factorizations bring a whole-orbit gauge row (chooses the dense storage of
    /// small systems).
    orbit_expected: bool,
    chain_rows: usize,
    /// The chain added densely instead of lifted (short chains), and its running sums.
    dense_chain: bool,
    /// With the dense chain, the symmetric factorization's elimination order: the lifted
    /// system's, each constraint row after the first half of its window (in the matrix's
    /// own order, primal unknowns first, the last primal pivot of a Hessian singular along
    /// the gauge orbit is zero). Empty otherwise: the matrix is in that order already.
    symmetric_order: Vec<usize>,
    running: Vec<f64>,
    delta: Vec<f64>,
    z: [Vec<f64>; 2],
    capacitance_inverse: [[f64; 2]; 2],
    /// How many more negative eigenvalues the corrected system has than the factored one.
    negative_change: isize,
    /// The rows of `A` when `position` was made.
    num_rows: usize,
    full: Vec<f64>,
    /// `y . rows` of the last [`Self::solve_with_rows`] ([`Self::rows_work`]).
    rows_work: f64,
    /// Whether each unknown is eliminated ([`Hessian::diagonal`]), the nearest kept unknown
    /// at or below and at or above each index, and the pivots `W_pp` of the eliminated ones.
    eliminated: Vec<bool>,
    kept_below: Vec<usize>,
    kept_above: Vec<usize>,
    pivots: Vec<f64>,
    /// `(p, row, A_row,p)` for every entry of a row on an eliminated unknown `p` (full-system
    /// row index), sorted by `p`.
    couplings: Vec<(usize, usize, f64)>,
    /// The couplings in the order they are found (by row), and where each unknown's group
    /// goes: the counting sort into `couplings`.
    found_couplings: Vec<(usize, usize, f64)>,
    coupling_starts: Vec<usize>,
    /// Per eliminated unknown, the first and last position of the rows touching it.
    touch: Vec<(usize, usize)>,
    any_eliminated: bool,
    /// Where each value of `A`'s rows and of the chain's rows goes ([`plan_rows`]), made at
    /// the first factorization in a new order (`planned`): the assembly then adds each
    /// value at its stored index, without the order's lookups and the band's index
    /// arithmetic per entry.
    row_plan: Vec<RowTarget>,
    chain_plan: Vec<RowTarget>,
    planned: bool,
}

/// Position of an eliminated unknown: none.
const ELIMINATED: usize = usize::MAX;

/// How many columns past the middle of its window a row that touches an eliminated unknown
/// is placed (still after the first half, so that its pivot is not zero). The lifted
/// markers' rows (a segment's length and its link's coordinates, coupled to the next
/// segment's through the eliminated positions) otherwise split their window's middle
/// coefficient pair: two columns later they follow it, and the factor's profile shrinks.
/// A tracked frame's instructions: N = 100 vision 27.76 -> 26.42 M, N = 12 fusion with a
/// marker occluded -2.5 %; delays of 1.5 to 3 columns give the same order, 1 column and 5
/// cost more (`docs/performance-history.md`, stop 23).
const ROW_DELAY: usize = 2;

/// Where one value of a row's window goes in the assembled system ([`LiftedKkt`]'s plans).
#[derive(Clone, Copy, Debug)]
enum RowTarget {
    /// The storage index of the entry in the upper triangle (the assembly keeps only it).
    Band(usize),
    /// An entry on an eliminated unknown: a coupling of its rows.
    Coupling { unknown: usize, row: usize },
}

/// The targets of `rows`' values (by value offset), the rows being the system's unknowns
/// `first ..`.
fn plan_rows(
    plan: &mut Vec<RowTarget>,
    rows: &RowWindows,
    first: usize,
    (eliminated, position): (&[bool], &[usize]),
    lu: &BandLu,
) {
    plan.clear();
    // (The rows' values lie one row after another: the plan follows them in order.)
    for k in 0..rows.nrows() {
        let (start, v) = rows.window(k);
        debug_assert_eq!(plan.len(), rows.value_offset(k));
        plan.extend((start..start + v.len()).map(|col| {
            if eliminated[col] {
                RowTarget::Coupling {
                    unknown: col,
                    row: first + k,
                }
            } else {
                let (pr, pc) = (position[first + k], position[col]);
                RowTarget::Band(lu.index(pr.min(pc), pr.max(pc)))
            }
        }));
    }
    debug_assert_eq!(plan.len(), rows.values().len());
}

impl LiftedKkt {
    fn reorder(&mut self, w: &Hessian, a: &RowWindows) {
        let (n, r, c) = (w.dim(), a.nrows(), w.chain.rows().nrows());
        let chain = w.chain.rows();
        let same = self.signature.len() == r + 2
            && self.signature[r] == n
            && self.signature[r + 1] == c
            && (0..r).all(|i| a.window(i).0 == self.signature[i]);
        if same {
            return;
        }
        self.signature.clear();
        self.signature.extend((0..r).map(|i| a.window(i).0));
        self.signature.extend([n, c]);
        self.planned = false;
        // (Room for the plans now: the first factorization in this order may be a tracked
        // frame's.)
        self.row_plan.clear();
        self.row_plan.reserve(a.values().len());
        self.chain_plan.clear();
        self.chain_plan.reserve(chain.values().len());
        self.num_rows = r;
        // Diagonal unknowns are eliminated (only without a chain: the lifted markers replace
        // it), their rows' couplings through them entering as a row-row block.
        self.eliminated.clear();
        self.eliminated.resize(n, false);
        if c == 0 {
            for &j in &w.diagonal {
                self.eliminated[j] = true;
            }
        }
        self.any_eliminated = self.eliminated.contains(&true);
        self.kept_below.clear();
        self.kept_below.reserve(n);
        self.kept_above.clear();
        self.kept_above.resize(n, ELIMINATED);
        let mut below = ELIMINATED;
        for j in 0..n {
            if !self.eliminated[j] {
                below = j;
            }
            self.kept_below.push(below);
        }
        let mut above = ELIMINATED;
        for j in (0..n).rev() {
            if !self.eliminated[j] {
                above = j;
            }
            self.kept_above[j] = above;
        }
        // Keys are doubled column positions: a row sits at the middle of its window, and a
        // row through an eliminated unknown two columns later (`ROW_DELAY`).
        let eliminated = &self.eliminated;
        let middle = |(start, w): (usize, &[f64])| {
            let delay = if eliminated[start..start + w.len()].contains(&true) {
                2 * ROW_DELAY
            } else {
                0
            };
            2 * start + w.len().max(1) - 1 + delay
        };
        self.placement.clear();
        self.placement.extend(
            (0..n)
                .filter(|&j| !eliminated[j])
                .map(|j| (2 * j, Block::Primal, j)),
        );
        self.placement
            .extend((0..r).map(|i| (middle(a.window(i)), Block::Row, i)));
        self.placement
            .extend((0..c).map(|k| (middle(chain.window(k)), Block::Chain, k)));
        self.placement.sort_unstable();
        self.position.clear();
        self.position.resize(n + r + c, ELIMINATED);
        for (p, &(_, block, i)) in self.placement.iter().enumerate() {
            let index = match block {
                Block::Primal => i,
                Block::Row => n + i,
                Block::Chain => n + r + i,
            };
            self.position[index] = p;
        }
        // The band: the Hessian's band, each row's window ends, the couplings of rows
        // through an eliminated unknown, and the chain's couplings to the same coordinate of
        // the neighbouring group.
        let pos = &self.position;
        let mut bandwidth = 0usize;
        let hb = w.band.bandwidth();
        for j in (0..n).filter(|&j| !self.eliminated[j]) {
            let i = self.kept_below[(j + hb).min(n - 1)];
            bandwidth = bandwidth.max(pos[i] - pos[j]);
        }
        let (kept_below, kept_above) = (&self.kept_below, &self.kept_above);
        let mut window_reach = |row: usize, (start, v): (usize, &[f64])| {
            if v.is_empty() {
                return;
            }
            let (first, last) = (kept_above[start], kept_below[start + v.len() - 1]);
            if first != ELIMINATED && last != ELIMINATED && first <= last {
                for col in [first, last] {
                    bandwidth = bandwidth.max(pos[row].abs_diff(pos[col]));
                }
            }
        };
        for i in 0..r {
            window_reach(n + i, a.window(i));
        }
        for k in 0..c {
            window_reach(n + r + k, chain.window(k));
        }
        // Rows through an eliminated unknown: the first and last position of a row touching it.
        self.touch.clear();
        self.touch.resize(n, (ELIMINATED, 0));
        let mut couplings = 0;
        for i in 0..r {
            let (start, v) = a.window(i);
            for col in (start..start + v.len()).filter(|&col| self.eliminated[col]) {
                let (lo, hi) = &mut self.touch[col];
                *lo = (*lo).min(pos[n + i]);
                *hi = (*hi).max(pos[n + i]);
                couplings += 1;
            }
        }
        // Room for every structural coupling, so that factorizations never allocate.
        self.couplings.clear();
        self.couplings.reserve(couplings);
        self.found_couplings.clear();
        self.found_couplings.reserve(couplings);
        self.coupling_starts.clear();
        self.coupling_starts.resize(n + 1, 0);
        for &(lo, hi) in self.touch.iter().filter(|t| t.0 != ELIMINATED) {
            bandwidth = bandwidth.max(hi - lo);
        }
        let s = w.chain.group_size();
        for k in s..c {
            bandwidth = bandwidth.max(pos[n + r + k].abs_diff(pos[n + r + k - s]));
        }
        // A short chain is cheaper unlifted: its dense `G^T L^T D L G` added to a KKT
        // system without the chain rows, factored as a full matrix (N = 3 vision: order 24
        // against a band of order 33 and width 23, a quarter of the flops).
        let lifted_cost = (n + r + c) * bandwidth * 2 * bandwidth;
        let dense_cost = 2 * (n + r).pow(3) / 3;
        self.dense_chain = c > 0 && dense_cost < lifted_cost;
        self.symmetric_order.clear();
        let size = if self.dense_chain {
            self.symmetric_order
                .extend(
                    self.placement
                        .iter()
                        .filter_map(|&(_, block, i)| match block {
                            Block::Primal => Some(i),
                            Block::Row => Some(n + i),
                            Block::Chain => None,
                        }),
                );
            self.position.truncate(n + r);
            for (j, p) in self.position.iter_mut().enumerate() {
                *p = j;
            }
            bandwidth = n + r - 1;
            self.running.resize(s * n, 0.0);
            n + r
        } else {
            self.placement.len()
        };
        // With a whole-orbit gauge row, a system whose band already spans half its order is
        // stored densely: the dense row then goes in directly, cheaper than the two extra
        // solves of the Woodbury correction.
        if self.orbit_expected && size <= 2 * (bandwidth + 1) {
            bandwidth = size - 1;
        }
        if self.bandwidth == 0 && self.work.is_empty() {
            self.lu
                .reserve(size, bandwidth + BAND_MARGIN, bandwidth + BAND_MARGIN);
        }
        self.bandwidth = bandwidth;
        self.chain_rows = if self.dense_chain { 0 } else { c };
        self.work.resize(size, 0.0);
        let full = self.position.len();
        self.full.resize(full, 0.0);
        for z in &mut self.z {
            z.resize(full, 0.0);
        }
        self.delta.resize(n, 0.0);
        self.pivots.resize(n, 0.0);
    }

    /// `G^T L^T D L G` added to the upper triangle of the leading `n x n` block of the
    /// factorization, densely: for each coordinate the running sum `(L G)_j` of the chain's
    /// rows and its weighted outer product.
    fn add_dense_chain(&mut self, w: &Hessian) {
        let (n, chain) = (w.dim(), &w.chain);
        let s = chain.group_size();
        self.running.fill(0.0);
        for group in 0..chain.num_groups() {
            let weight = chain.weights()[group];
            for axis in 0..s {
                let (start, values) = chain.rows().window(group * s + axis);
                let running = &mut self.running[axis * n..(axis + 1) * n];
                for (r, v) in running[start..start + values.len()].iter_mut().zip(values) {
                    *r += v;
                }
                let end = start + values.len();
                let support = running[..end]
                    .iter()
                    .rposition(|v| *v != 0.0)
                    .map_or(0, |i| i + 1);
                // The upper triangle only: `factor_local` mirrors it.
                for (i, &vi) in running[..support].iter().enumerate() {
                    if vi != 0.0 {
                        self.lu.add_to_row(i, i, weight * vi, &running[i..support]);
                    }
                }
            }
        }
    }

    /// Drops the order, the plans and the factorization (not their buffers): the next
    /// [`Self::prepare`] makes them anew.
    pub fn forget(&mut self) {
        self.signature.clear();
        self.planned = false;
        self.ok = false;
        // (As new: the next order reserves its margin.)
        self.bandwidth = 0;
        self.work.clear();
    }

    /// Orders the system and sizes every buffer for it (done by the first factorization
    /// otherwise); `orbit` says whether factorizations will bring a whole-orbit gauge row.
    pub fn prepare(&mut self, w: &Hessian, a: &RowWindows, orbit: bool) {
        self.orbit_expected = orbit;
        self.reorder(w, a);
        self.reset_storage();
    }

    /// Resets the factorization's storage to the zero matrix of the system's shape: compact
    /// (the upper triangle) for a band, general for the dense system, whose elimination
    /// order gathers whole rows.
    fn reset_storage(&mut self) {
        let size = self.work.len();
        if self.dense_chain {
            self.lu.reset(size, self.bandwidth, self.bandwidth);
        } else {
            self.lu.reset_symmetric(size, self.bandwidth);
        }
    }

    /// Solves the factored (local) system in the original order, in place.
    ///
    /// An eliminated unknown `p` (pivot `d_p`) is `t_p = (r_p - sum_i A_ip y_i) / d_p`; the
    /// rows see `-sum_p A_ip r_p / d_p` on their right-hand side.
    fn solve_local(&mut self, full: &mut [f64]) {
        for (&p, v) in self.position.iter().zip(full.iter()) {
            if p != ELIMINATED {
                self.work[p] = *v;
            }
        }
        for &(col, row, value) in &self.couplings {
            self.work[self.position[row]] -= value * full[col] / self.pivots[col];
        }
        self.lu.solve_in_place(&mut self.work);
        for (&p, out) in self.position.iter().zip(full.iter_mut()) {
            if p != ELIMINATED {
                *out = self.work[p];
            }
        }
        if self.any_eliminated {
            for (j, out) in full.iter_mut().enumerate().take(self.eliminated.len()) {
                if self.eliminated[j] {
                    *out /= self.pivots[j];
                }
            }
            for &(col, row, value) in &self.couplings {
                full[col] -= value * full[row] / self.pivots[col];
            }
        }
    }

    /// Assembles and factors the system for `W` and the rows `a`; with `orbit`, the last
    /// row of `a` is a local stand-in for the gauge and the system solved is the one with
    /// `orbit` (length `n`) in its place. `false` if singular.
    pub fn factor(&mut self, w: &Hessian, a: &RowWindows, orbit: Option<&[f64]>) -> bool {
        self.woodbury = false;
        self.correction_pending = false;
        let n = w.dim();
        if let Some(orbit) = orbit {
            // `delta` = orbit - local row: the change from the factored system to the wanted one.
            self.delta.resize(n, 0.0);
            self.delta.copy_from_slice(orbit);
            let (start, local) = a.window(a.nrows() - 1);
            for (d, l) in self.delta[start..start + local.len()].iter_mut().zip(local) {
                *d -= l;
            }
        }
        if self.orbit_expected != orbit.is_some() {
            self.orbit_expected = orbit.is_some();
            self.signature.clear();
        }
        self.reorder(w, a);
        // A system as wide as it is long is stored densely: the orbit row goes in directly,
        // without the two extra solves of the correction.
        let dense = self.bandwidth + 1 >= self.work.len();
        // (The orbit goes in directly only if it leaves the eliminated unknowns alone.)
        let direct = orbit.is_some()
            && dense
            && self
                .delta
                .iter()
                .zip(&self.eliminated)
                .all(|(&d, &e)| !e || d == 0.0);
        if !self.factor_local(w, a, direct) {
            return false;
        }
        if orbit.is_none() || direct {
            return true;
        }
        self.correction_pending = true;
        true
    }

    /// Makes the Woodbury correction of the factored (local) system for the whole orbit
    /// (`delta`, kept by [`Self::factor`]): the solves `Z = K^{-1} [e_q, d]` and the
    /// capacitance matrix's inverse. `false` if the corrected system is singular.
    fn correct_for_orbit(&mut self) -> bool {
        self.correction_pending = false;
        let n = self.delta.len();
        let (size, q) = (self.position.len(), n + self.num_rows - 1);
        let mut z = std::mem::take(&mut self.z);
        for (k, zk) in z.iter_mut().enumerate() {
            zk.clear();
            zk.resize(size, 0.0);
            if k == 0 {
                zk[q] = 1.0;
            } else {
                zk[..n].copy_from_slice(&self.delta);
            }
            self.solve_local(zk);
        }
        let c = [
            [
                1.0 + dot(&self.delta, &z[0][..n]),
                dot(&self.delta, &z[1][..n]),
            ],
            [z[0][q], 1.0 + z[1][q]],
        ];
        self.z = z;
        let det = c[0][0] * c[1][1] - c[0][1] * c[1][0];
        let scale = c.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        if !(det.is_finite() && det.abs() > 1e-14 * scale * scale) {
            self.ok = false;
            return false;
        }
        self.capacitance_inverse = [
            [c[1][1] / det, -c[0][1] / det],
            [-c[1][0] / det, c[0][0] / det],
        ];
        // The corrected system is `K + U S U^T`, `U = [e_q, d]`, `S = [[0, 1], [1, 0]]`; by
        // Haynsworth's inertia additivity on `[[K, U], [U^T, -S]]` it has as many negative
        // eigenvalues as `K`, plus those of `M = -S - U^T K^{-1} U = -S C`, less the one of
        // `-S`. `det M = -det C`; with `det C < 0` both eigenvalues of `M` have the sign of
        // its trace, `-(C_01 + C_10)`.
        self.negative_change = if det > 0.0 {
            0
        } else if c[0][1] + c[1][0] > 0.0 {
            1
        } else {
            -1
        };
        self.woodbury = true;
        true
    }

    /// Whether the factored system is a KKT matrix whose Hessian is positive definite on the
    /// null space of its rows (of full rank): its inertia, read from the pivots of a checked
    /// `L D L^T` (after a solve), has exactly one negative eigenvalue per row of `A` and per
    /// chain row. The Newton step is then the minimizer of the quadratic model on the
    /// linearized constraints. `false` when it is not, or when the inertia is unknown (the
    /// LU fallback).
    pub fn minimizes_on_null_space(&self) -> bool {
        if !self.ok {
            return false;
        }
        let Some(negative) = self.lu.negative_pivots() else {
            return false;
        };
        let change = if self.woodbury {
            self.negative_change
        } else {
            0
        };
        negative as isize + change == (self.num_rows + self.chain_rows) as isize
    }

    /// Assembles and factors the system with the rows `a`, plus `delta` on the last row and
    /// column (the whole orbit in place of the local gauge row) when `with_delta`.
    fn factor_local(&mut self, w: &Hessian, a: &RowWindows, with_delta: bool) -> bool {
        self.reorder(w, a);
        let (n, r) = (w.dim(), a.nrows());
        let chain = &w.chain;
        let c = chain.rows().nrows();
        let size = self.work.len();
        self.reset_storage();
        let pos = &self.position;
        // The upper triangle only: a band's storage keeps no other
        // ([`BandLu::reset_symmetric`]), and the dense system (short chains; `position` is
        // the identity) is mirrored once at the end, so that the chain's outer products are
        // summed once per pair of unknowns. (Column `j` of the Hessian's band holds the
        // entries `(i, j)`, `i >= j`: their transposes `(j, i)` are the upper ones, primal
        // unknowns being placed in their order.)
        let dense = self.dense_chain;
        // The dense system's order is the identity: the upper triangle's row `j` from
        // column `j` on is the band's column `j`, added whole.
        let whole_columns = dense && !self.any_eliminated;
        for j in 0..n {
            if whole_columns {
                self.lu.add_to_row(j, j, 1.0, w.band.column(j));
                continue;
            }
            if self.eliminated[j] {
                let column = w.band.column(j);
                self.pivots[j] = column[0];
                debug_assert!(
                    column[1..].iter().all(|&v| v == 0.0),
                    "a diagonal unknown with an off-diagonal Hessian entry"
                );
                continue;
            }
            for (i, &v) in (j..).zip(w.band.column(j)) {
                if v != 0.0 && !self.eliminated[i] {
                    self.lu.add(pos[j], pos[i], v);
                }
            }
        }
        if self
            .pivots
            .iter()
            .zip(&self.eliminated)
            .any(|(&d, &e)| e && !(d > 0.0 && d.is_finite()))
        {
            self.ok = false;
            return false;
        }
        self.found_couplings.clear();
        if !self.planned {
            let order = (self.eliminated.as_slice(), pos.as_slice());
            plan_rows(&mut self.row_plan, a, n, order, &self.lu);
            if !self.dense_chain {
                plan_rows(&mut self.chain_plan, chain.rows(), n + r, order, &self.lu);
            }
            self.planned = true;
        }
        let mut put_rows = |plan: &[RowTarget], rows: &RowWindows| {
            for (&target, &value) in plan.iter().zip(rows.values()) {
                match target {
                    RowTarget::Band(index) => self.lu.add_at(index, value),
                    RowTarget::Coupling { unknown, row } => {
                        if value != 0.0 {
                            self.found_couplings.push((unknown, row, value));
                        }
                    }
                }
            }
        };
        put_rows(&self.row_plan, a);
        if self.dense_chain {
            self.add_dense_chain(w);
        } else {
            put_rows(&self.chain_plan, chain.rows());
            // -T, T = L^{-1} D^{-1} L^{-T}.
            let s = chain.group_size();
            let inverse = |group: usize| 1.0 / chain.weights()[group];
            for k in 0..c {
                let group = k / s;
                let mut diagonal = inverse(group);
                if group > 0 {
                    diagonal += inverse(group - 1);
                    let (p, q) = (pos[n + r + k], pos[n + r + k - s]);
                    self.lu.add(p.min(q), p.max(q), inverse(group - 1));
                }
                self.lu.add(pos[n + r + k], pos[n + r + k], -diagonal);
            }
        }
        // Rows coupled through an eliminated unknown p: -A_ip A_jp / d_p.
        self.group_couplings();
        for group in self.couplings.chunk_by(|x, y| x.0 == y.0) {
            let d = self.pivots[group[0].0];
            for &(_, i, vi) in group {
                for &(_, j, vj) in group {
                    let (pi, pj) = (self.position[i], self.position[j]);
                    if pi <= pj {
                        self.lu.add(pi, pj, -vi * vj / d);
                    }
                }
            }
        }
        if with_delta {
            let pos = &self.position;
            let q = pos[n + r - 1];
            for (j, &d) in self.delta.iter().enumerate() {
                if d != 0.0 {
                    self.lu.add(pos[j].min(q), pos[j].max(q), d);
                }
            }
        }
        if dense {
            self.lu.mirror_upper();
        }
        self.ok = size > 0 && self.lu.factor_symmetric(&self.symmetric_order);
        self.ok
    }

    /// `couplings` = `found_couplings` grouped by unknown, each group in the order found
    /// (by row): a counting sort, stable (as sorting by unknown and row, without the
    /// comparisons: an unstable sort took 1.7 % of a tracked N = 100 vision frame).
    fn group_couplings(&mut self) {
        let starts = &mut self.coupling_starts;
        starts.fill(0);
        for &(col, _, _) in &self.found_couplings {
            starts[col + 1] += 1;
        }
        for k in 1..starts.len() {
            starts[k] += starts[k - 1];
        }
        self.couplings.clear();
        self.couplings
            .resize(self.found_couplings.len(), (0, 0, 0.0));
        for &entry in &self.found_couplings {
            self.couplings[starts[entry.0]] = entry;
            starts[entry.0] += 1;
        }
    }

    /// The primal part `t` of the solution for the right-hand side `[rhs; 0; 0]`; `false`
    /// if the last factorization failed or the solution is not finite.
    pub fn solve(&mut self, rhs: &[f64], t: &mut [f64]) -> bool {
        self.solve_with_rows(rhs, &[], t)
    }

    /// The primal part `t` of the solution for the right-hand side `[rhs; rows; 0]`: `rows`
    /// on the leading rows of `A` (the rest, and the chain rows, zero), so that `A t = rows`
    /// there; `false` if the last factorization failed or the solution is not finite.
    pub fn solve_with_rows(&mut self, rhs: &[f64], rows: &[f64], t: &mut [f64]) -> bool {
        if !self.ok || (self.correction_pending && !self.correct_for_orbit()) {
            return false;
        }
        self.solve_factored(rhs, rows, t)
    }

    /// [`Self::solve_with_rows`] with the factored system's local gauge row in place of the
    /// whole orbit when the orbit's correction is not made yet (the step then differs from
    /// the orbit's by a move along the gauge: a full Newton step from a settled iterate, see
    /// `solver/trust_region.rs`), saving its two solves. [`Self::minimizes_on_null_space`]
    /// then reads the local system's inertia.
    pub fn solve_with_local_gauge(&mut self, rhs: &[f64], rows: &[f64], t: &mut [f64]) -> bool {
        self.ok && self.solve_factored(rhs, rows, t)
    }

    /// Whether the last factorization's orbit correction is not made (yet): a
    /// [`Self::solve_with_local_gauge`] since solved the local system.
    pub fn orbit_deferred(&self) -> bool {
        self.correction_pending
    }

    /// The solution with the system as factored and corrected so far.
    fn solve_factored(&mut self, rhs: &[f64], rows: &[f64], t: &mut [f64]) -> bool {
        let n = rhs.len();
        let mut full = std::mem::take(&mut self.full);
        full.clear();
        full.resize(self.position.len(), 0.0);
        full[..n].copy_from_slice(rhs);
        full[n..n + rows.len()].copy_from_slice(rows);
        self.solve_local(&mut full);
        if self.woodbury {
            let q = self.position.len() - self.chain_rows - 1;
            let v = [dot(&self.delta, &full[..n]), full[q]];
            let m = &self.capacitance_inverse;
            let coef = [
                m[0][0] * v[0] + m[0][1] * v[1],
                m[1][0] * v[0] + m[1][1] * v[1],
            ];
            // (The leading rows' multipliers too, for `rows_work`.)
            let corrected = n + rows.len();
            for (j, out) in full[..corrected].iter_mut().enumerate() {
                *out -= coef[0] * self.z[0][j] + coef[1] * self.z[1][j];
            }
        }
        t.copy_from_slice(&full[..n]);
        self.rows_work = dot(rows, &full[n..n + rows.len()]);
        self.full = full;
        t.iter().all(|v| v.is_finite())
    }

    /// The primal parts (`n` unknowns) of the solutions for the right-hand sides
    /// `[e_j; 0; 0]`, `j` in `columns`, into the same columns of `out`, all in one pass of
    /// the factorization ([`BandLu::solve_many_symmetric`]). `false`, and `out` untouched,
    /// unless the system is a checked `L D L^T` alone (no unknowns eliminated, no orbit
    /// correction, no LU, no permuted order): [`Self::solve`] then, column by column.
    pub fn solve_unit_columns(
        &self,
        n: usize,
        columns: std::ops::Range<usize>,
        out: &mut nalgebra::DMatrix<f64>,
    ) -> bool {
        if !self.ok || self.woodbury || self.correction_pending || self.any_eliminated {
            return false;
        }
        let k = columns.len();
        let mut x = vec![0.0; self.work.len() * k];
        for (c, j) in columns.clone().enumerate() {
            x[self.position[j] * k + c] = 1.0;
        }
        if !self.lu.solve_many_symmetric(&mut x, k) {
            return false;
        }
        for (i, &p) in self.position[..n].iter().enumerate() {
            for (c, j) in columns.clone().enumerate() {
                out[(i, j)] = x[p * k + c];
            }
        }
        true
    }

    /// The multipliers `y` of `A`'s first `m` rows in the last solve for `n` primal unknowns
    /// ([`Self::solve_with_rows`]: the solved system's first block row is
    /// `W t + A^T y = rhs`).
    ///
    /// # Panics
    /// If the last solve had fewer than `m` rows past `n` unknowns.
    pub fn row_multipliers(&self, n: usize, m: usize) -> &[f64] {
        &self.full[n..n + m]
    }

    /// `y . rows` for the multipliers `y` of `A`'s leading rows in the last
    /// [`Self::solve_with_rows`]. The solved system's first block row is `W t + A^T y = rhs`
    /// and its second `A t = [rows; 0]`, so the model's curvature along its solution is
    /// `t^T W t = rhs . t - y . rows`, without a product with `W` (the lifted chain's rows
    /// give `G^T T^{-1} G t`, the chain's part of `W t`, in the same way).
    pub fn rows_work(&self) -> f64 {
        self.rows_work
    }
}

#[cfg(test)]
mod tests {
    use super::super::hessian::Chain;
    use super::*;
    use nalgebra::{DMatrix, DVector};
    use rand::{Rng, SeedableRng};

    /// A random banded Hessian with a chain, and constraint rows, like a small
    /// reconstruction: `n` unknowns in blocks of 4.
    fn system(blocks: usize, seed: u64) -> (Hessian, RowWindows) {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let n = 4 * blocks;
        let mut band = SymmetricBand::zeros(n, 11);
        for j in 0..n {
            for i in j..(j + 12).min(n) {
                band.add_lower(i, j, rng.gen_range(-1.0..1.0));
            }
        }
        let groups = blocks - 2;
        let windows: Vec<(usize, usize)> = (0..groups)
            .flat_map(|l| std::iter::repeat_n((4 * l, 12), 3))
            .collect();
        let mut chain = Chain::new(n, windows, 3);
        for k in 0..chain.rows().nrows() {
            for v in chain.rows_mut().window_mut(k).1 {
                *v = rng.gen_range(-1.0..1.0);
            }
        }
        for w in chain.weights_mut() {
            *w = rng.gen_range(0.5..50.0);
        }
        let mut a = RowWindows::new(n, (0..groups).map(|l| (4 * l, 12)).chain([(8, 4)]));
        for k in 0..a.nrows() {
            for v in a.window_mut(k).1 {
                *v = rng.gen_range(-1.0..1.0);
            }
        }
        (
            Hessian {
                band,
                chain,
                diagonal: Vec::new(),
            },
            a,
        )
    }

    /// The primal part of the solution of `[[W, A^T], [A, 0]] [t; y] = [rhs; 0]`, densely.
    fn dense_newton_step(w: &DMatrix<f64>, a: &DMatrix<f64>, rhs: &[f64]) -> DVector<f64> {
        let (n, r) = (w.nrows(), a.nrows());
        let mut kkt = DMatrix::zeros(n + r, n + r);
        kkt.view_mut((0, 0), (n, n)).copy_from(w);
        kkt.view_mut((n, 0), (r, n)).copy_from(a);
        kkt.view_mut((0, n), (n, r)).copy_from(&a.transpose());
        let mut full = DVector::zeros(n + r);
        full.rows_mut(0, n).copy_from_slice(rhs);
        let solution = kkt.lu().solve(&full).expect("nonsingular");
        solution.rows(0, n).into_owned()
    }

    #[test]
    fn the_lifted_system_gives_the_dense_newton_step() {
        for (blocks, seed) in [(3, 1), (5, 2), (12, 3)] {
            let (w, a) = system(blocks, seed);
            let n = w.dim();
            let rhs: Vec<f64> = (0..n).map(|i| (0.3 * i as f64).cos()).collect();
            let expected = dense_newton_step(&w.to_dense(), &a.to_dense(), &rhs);

            let mut lifted = LiftedKkt::default();
            assert!(lifted.factor(&w, &a, None));
            let mut t = vec![0.0; n];
            assert!(lifted.solve(&rhs, &mut t));
            let error = (DVector::from_vec(t) - &expected).amax();
            assert!(
                error < 1e-9 * expected.amax().max(1.0),
                "blocks {blocks}: {error}"
            );
            // The band does not grow with the number of blocks (short chains are factored
            // densely).
            assert!(
                lifted.dense_chain || lifted.bandwidth <= 40,
                "bandwidth {}",
                lifted.bandwidth
            );
            assert_eq!(lifted.dense_chain, blocks < 6, "blocks {blocks}");
        }
    }

    /// A system like a lifted reconstruction: blocks of 4 coupled unknowns, each but the
    /// first two followed by 3 diagonal ones (positions), rows on three blocks each (the
    /// links also on the positions they join, with `-1` and `+1`), and a local gauge row;
    /// with the orbit of the gauge (zero on the positions).
    fn system_with_positions(blocks: usize, seed: u64) -> (Hessian, RowWindows, Vec<f64>) {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut block_start = Vec::new();
        let mut positions = Vec::new();
        let mut y = 0;
        for k in 0..blocks {
            block_start.push(y);
            y += 4;
            if k >= 1 && k + 1 < blocks {
                positions.push(y);
                y += 3;
            }
        }
        let n = y;
        let diagonal: Vec<usize> = positions.iter().flat_map(|&p| p..p + 3).collect();
        let is_position = |i: usize| diagonal.contains(&i);
        let width = block_start[2] + 4;
        let mut band = SymmetricBand::zeros(n, width - 1);
        for j in (0..n).filter(|&j| !is_position(j)) {
            for i in (j..(j + width).min(n)).filter(|&i| !is_position(i)) {
                let v = rng.gen_range(-1.0..1.0);
                band.add_lower(i, j, if i == j { 10.0 + v } else { v });
            }
        }
        for &p in &diagonal {
            band.add_lower(p, p, rng.gen_range(5.0..50.0));
        }
        // Segment l spans blocks l..l+2; its three link rows join the positions after
        // blocks l and l+1 (the first link starts at the anchor).
        let mut windows = Vec::new();
        let segments = blocks - 2;
        for l in 0..segments {
            let (start, end) = (block_start[l], block_start[l + 2] + 4);
            windows.push((start, end - start));
            windows.extend(std::iter::repeat_n((start, end - start), 3));
        }
        windows.push((block_start[1], 4));
        let mut a = RowWindows::new(n, windows);
        for l in 0..segments {
            for row in 4 * l..4 * l + 4 {
                let (start, values) = a.window_mut(row);
                for (d, v) in values.iter_mut().enumerate() {
                    if !is_position(start + d) {
                        *v = rng.gen_range(-1.0..1.0);
                    }
                }
                if row > 4 * l {
                    let axis = row - 4 * l - 1;
                    values[positions[l] + axis - start] = -1.0;
                    if l > 0 {
                        values[positions[l - 1] + axis - start] = 1.0;
                    }
                }
            }
        }
        for v in a.window_mut(4 * segments).1 {
            *v = rng.gen_range(-1.0..1.0);
        }
        let orbit = (0..n)
            .map(|i| {
                if is_position(i) {
                    0.0
                } else {
                    rng.gen_range(-1.0..1.0)
                }
            })
            .collect();
        let hessian = Hessian {
            band,
            chain: Chain::empty(n),
            diagonal,
        };
        (hessian, a, orbit)
    }

    #[test]
    fn eliminating_the_diagonal_unknowns_gives_the_dense_newton_step() {
        for (blocks, seed) in [(4, 1), (12, 2), (30, 3)] {
            let (w, a, orbit) = system_with_positions(blocks, seed);
            let n = w.dim();
            let rhs: Vec<f64> = (0..n).map(|i| (0.3 * i as f64).cos()).collect();
            // The orbit in place of the local gauge row, for the dense reference.
            let (dense_rows, _) = with_dense_last_row(&a, 0);
            let mut dense_a = dense_rows.to_dense();
            dense_a.row_mut(a.nrows() - 1).copy_from_slice(&orbit);
            for (orbit, rows) in [(None, a.to_dense()), (Some(orbit.as_slice()), dense_a)] {
                let expected = dense_newton_step(&w.to_dense(), &rows, &rhs);
                let mut kkt = LiftedKkt::default();
                assert!(kkt.factor(&w, &a, orbit));
                assert!(kkt.any_eliminated);
                assert_eq!(kkt.work.len(), n - w.diagonal.len() + a.nrows());
                let mut t = vec![0.0; n];
                assert!(kkt.solve(&rhs, &mut t));
                let error = (DVector::from_vec(t) - &expected).amax();
                assert!(
                    error < 1e-9 * expected.amax().max(1.0),
                    "blocks {blocks}, orbit {}: {error}",
                    orbit.is_some()
                );
            }
        }
    }

    /// `a` with its last row replaced by a dense one.
    fn with_dense_last_row(a: &RowWindows, seed: u64) -> (RowWindows, Vec<f64>) {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let (n, r) = (a.ncols(), a.nrows());
        let windows = (0..r).map(|i| {
            if i + 1 == r {
                (0, n)
            } else {
                (a.window(i).0, a.window(i).1.len())
            }
        });
        let mut dense = RowWindows::new(n, windows);
        for i in 0..r - 1 {
            dense.window_mut(i).1.copy_from_slice(a.window(i).1);
        }
        let orbit: Vec<f64> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        dense.window_mut(r - 1).1.copy_from_slice(&orbit);
        (dense, orbit)
    }

    #[test]
    fn a_whole_orbit_row_gives_the_dense_newton_step() {
        // 3 blocks: a dense system, the orbit row put in directly; 12: a band, corrected by
        // Sherman-Morrison-Woodbury.
        for blocks in [3, 12] {
            whole_orbit_case(blocks);
        }
    }

    fn whole_orbit_case(blocks: usize) {
        let (w, a) = system(blocks, 7);
        let (dense_rows, orbit) = with_dense_last_row(&a, 8);
        let (n, r) = (w.dim(), a.nrows());
        let dense_a = dense_rows.to_dense();
        let rhs: Vec<f64> = (0..n).map(|i| (0.7 * i as f64).sin()).collect();
        let expected = dense_newton_step(&w.to_dense(), &dense_a, &rhs);
        let mut lifted = LiftedKkt::default();
        assert!(lifted.factor(&w, &a, Some(&orbit)));
        // Banded: the local row factored, the orbit's correction made at the first solve
        // that asks for it. A solve with the local gauge first gives the local system's
        // step (orthogonal to the local row, not to the orbit), then the orbit's.
        assert_eq!(lifted.correction_pending, blocks > 6, "blocks {blocks}");
        let mut t = vec![0.0; n];
        assert!(lifted.solve_with_local_gauge(&rhs, &[], &mut t));
        let local = dense_newton_step(&w.to_dense(), &a.to_dense(), &rhs);
        let error =
            (DVector::from_vec(t.clone()) - if blocks > 6 { &local } else { &expected }).amax();
        assert!(
            error < 1e-9 * local.amax().max(1.0),
            "blocks {blocks}: {error}"
        );
        if blocks > 6 {
            let (start, row) = a.window(r - 1);
            let along_local = dot(row, &t[start..start + row.len()]);
            assert!(
                along_local.abs() < 1e-9,
                "the local step meets the local row"
            );
            assert!(
                dot(&orbit, &t).abs() > 1e-6,
                "a local step off the orbit's gauge"
            );
        }
        assert!(lifted.solve(&rhs, &mut t));
        assert_eq!(lifted.woodbury, blocks > 6, "blocks {blocks}");
        let error = (DVector::from_vec(t.clone()) - &expected).amax();
        assert!(
            error < 1e-9 * expected.amax().max(1.0),
            "blocks {blocks}: {error}"
        );
        assert!(
            dot(&orbit, &t).abs() < 1e-9,
            "the step is orthogonal to the orbit"
        );

        // The bordered normal equations against the dense ones.
        let mut normal = NormalEquations::default();
        normal.factor(&dense_rows, 1);
        assert!(normal.is_ok());
        let g: Vec<f64> = (0..n).map(|i| (i as f64).cos()).collect();
        let mut y = vec![0.0; r];
        assert!(normal.multipliers(&dense_rows, &g, &mut y));
        let gram = &dense_a * dense_a.transpose();
        let reference = gram
            .lu()
            .solve(&(-(&dense_a * DVector::from_vec(g))))
            .unwrap();
        assert!((DVector::from_vec(y) - &reference).amax() < 1e-8 * reference.amax().max(1.0));
    }

    /// Whether `W` is positive definite on the null space of the rows `a` (dense).
    fn dense_reduced_hessian_is_positive(w: &DMatrix<f64>, a: &DMatrix<f64>) -> bool {
        let (n, r) = (a.ncols(), a.nrows());
        // The null space of `a`: with `a` padded to `n` rows by zeros, the left singular
        // vectors of its transpose past the rank `r`.
        let mut padded = DMatrix::zeros(n, n);
        padded.view_mut((0, 0), (r, n)).copy_from(a);
        let svd = padded.transpose().svd(true, false);
        assert_eq!(
            svd.singular_values.iter().filter(|&&s| s > 1e-10).count(),
            r
        );
        let basis = svd.u.expect("vectors").columns(r, n - r).into_owned();
        let reduced = basis.transpose() * w * &basis;
        let reduced = (&reduced + reduced.transpose()) * 0.5;
        reduced.symmetric_eigenvalues().min() > 0.0
    }

    /// The systems of the inertia and curvature tests, with an orbit for the gauge row:
    /// case 0 dense (3 blocks, the orbit put in directly), 1 a band with a lifted chain and
    /// the orbit by Woodbury (12 blocks), 2 eliminated diagonal unknowns; the Hessian's
    /// diagonal shifted by `shift` (more and more positive).
    fn shifted_system(case: usize, seed: u64, shift: f64) -> (Hessian, RowWindows, Vec<f64>) {
        let (mut w, a, orbit) = match case {
            0 | 1 => {
                let (w, a) = system(if case == 0 { 3 } else { 12 }, seed);
                let (_, orbit) = with_dense_last_row(&a, seed + 100);
                (w, a, orbit)
            }
            _ => system_with_positions(12, seed),
        };
        for i in (0..w.dim()).filter(|i| !w.diagonal.contains(i)) {
            w.band.add_lower(i, i, shift);
        }
        (w, a, orbit)
    }

    #[test]
    fn the_inertia_certifies_a_newton_step_that_minimizes_the_model() {
        // Every case of `shifted_system`, its Hessian made more and more positive.
        let (mut seen_true, mut seen_false, mut unknown) = (0, 0, 0);
        for seed in 0..12u64 {
            for shift in [0.0, 1.0, 2.0, 4.0, 8.0, 30.0] {
                for case in 0..3 {
                    let (w, a, orbit) = shifted_system(case, seed, shift);
                    let n = w.dim();
                    let mut dense_a = a.to_dense();
                    dense_a.row_mut(a.nrows() - 1).copy_from_slice(&orbit);
                    let dense_w = w.to_dense();
                    let mut kkt = LiftedKkt::default();
                    if !kkt.factor(&w, &a, Some(&orbit)) {
                        unknown += 1;
                        continue;
                    }
                    // `A t = rows` on the leading rows (the gauge row's part zero).
                    let rhs: Vec<f64> = (0..n).map(|i| (0.3 * i as f64).cos()).collect();
                    let rows: Vec<f64> = (0..a.nrows() - 1).map(|i| (i as f64).sin()).collect();
                    let mut t = vec![0.0; n];
                    assert!(kkt.solve_with_rows(&rhs, &rows, &mut t));
                    let r = a.nrows();
                    let mut system = DMatrix::zeros(n + r, n + r);
                    system.view_mut((0, 0), (n, n)).copy_from(&dense_w);
                    system.view_mut((n, 0), (r, n)).copy_from(&dense_a);
                    system
                        .view_mut((0, n), (n, r))
                        .copy_from(&dense_a.transpose());
                    let mut b = DVector::zeros(n + r);
                    b.rows_mut(0, n).copy_from_slice(&rhs);
                    b.rows_mut(n, r - 1).copy_from_slice(&rows);
                    let expected = system.lu().solve(&b).expect("nonsingular");
                    let error = (DVector::from_vec(t) - expected.rows(0, n)).amax();
                    assert!(
                        error < 1e-8 * expected.amax().max(1.0),
                        "seed {seed}, shift {shift}, case {case}: {error}"
                    );
                    if kkt.lu.negative_pivots().is_none() {
                        unknown += 1;
                        assert!(!kkt.minimizes_on_null_space());
                        continue;
                    }
                    let truth = dense_reduced_hessian_is_positive(&dense_w, &dense_a);
                    assert_eq!(
                        kkt.minimizes_on_null_space(),
                        truth,
                        "seed {seed}, shift {shift}, case {case}"
                    );
                    if truth {
                        seen_true += 1;
                    } else {
                        seen_false += 1;
                    }
                }
            }
        }
        // (Printed for `docs/performance-history.md`:
        // `cargo test -p phshape --lib inertia -- --nocapture`.)
        eprintln!("{seen_true} certified, {seen_false} refused, {unknown} unknown");
        assert!(
            seen_true >= 20 && seen_false >= 20 && unknown <= 20,
            "{seen_true} certified, {seen_false} refused, {unknown} unknown"
        );
    }

    /// One solve `[rhs; rows]` of each factorable system of `shifted_system` (seeds 0-5,
    /// shifts 0 and 30: indefinite Hessians too) and of the band with its local gauge row
    /// alone: `check(label, w, a, orbit, kkt, rhs, t)` after `solve_with_rows`. Returns the
    /// number of systems checked.
    fn solve_shifted_systems(
        mut check: impl FnMut(&str, &Hessian, &RowWindows, Option<&[f64]>, &LiftedKkt, &[f64], &[f64]),
    ) -> usize {
        let mut checked = 0;
        for seed in 0..6u64 {
            for shift in [0.0, 30.0] {
                for (case, with_orbit) in [(0, true), (1, true), (2, true), (1, false)] {
                    let (w, a, orbit) = shifted_system(case, seed, shift);
                    let n = w.dim();
                    let mut kkt = LiftedKkt::default();
                    let orbit = with_orbit.then_some(orbit.as_slice());
                    if !kkt.factor(&w, &a, orbit) {
                        continue;
                    }
                    let rhs: Vec<f64> = (0..n).map(|i| (0.3 * i as f64).cos()).collect();
                    let rows: Vec<f64> = (0..a.nrows() - 1).map(|i| (i as f64).sin()).collect();
                    let mut t = vec![0.0; n];
                    assert!(kkt.solve_with_rows(&rhs, &rows, &mut t));
                    let label =
                        format!("seed {seed}, shift {shift}, case {case}, orbit {with_orbit}");
                    check(&label, &w, &a, orbit, &kkt, &rhs, &t);
                    checked += 1;
                }
            }
        }
        checked
    }

    #[test]
    fn the_multipliers_give_the_curvature_along_the_solution() {
        // `t^T W t = rhs . t - y . rows` (`rows_work`).
        let checked = solve_shifted_systems(|label, w, _, _, kkt, rhs, t| {
            let dense_t = DVector::from_column_slice(t);
            let direct = dense_t.dot(&(w.to_dense() * &dense_t));
            let from_multipliers = dense_t.dot(&DVector::from_column_slice(rhs)) - kkt.rows_work();
            let scale = direct.abs().max(dense_t.norm_squared());
            assert!(
                (direct - from_multipliers).abs() < 1e-9 * scale,
                "{label}: {direct} vs {from_multipliers}"
            );
        });
        assert!(checked >= 40, "{checked} systems checked");
    }

    #[test]
    fn the_row_multipliers_meet_the_first_block_row() {
        // `W t + A_lead^T y = rhs` up to a multiple of the gauge row (or of the orbit), for
        // `y = row_multipliers` (the solver's next multipliers after a full Newton step).
        let checked = solve_shifted_systems(|label, w, a, orbit, kkt, rhs, t| {
            let (n, lead) = (w.dim(), a.nrows() - 1);
            let mut residual =
                DVector::from_column_slice(rhs) - w.to_dense() * DVector::from_column_slice(t);
            let mut y = kkt.row_multipliers(n, lead).to_vec();
            y.push(0.0);
            let mut pushed = vec![0.0; n];
            a.tr_mul_vec_add(&y, 1.0, &mut pushed);
            residual -= DVector::from_column_slice(&pushed);
            let gauge = match orbit {
                Some(orbit) => DVector::from_column_slice(orbit),
                None => {
                    let mut dense = vec![0.0; n];
                    let (start, values) = a.window(lead);
                    dense[start..start + values.len()].copy_from_slice(values);
                    DVector::from_column_slice(&dense)
                }
            };
            let along = residual.dot(&gauge) / gauge.norm_squared();
            let off = (residual - along * &gauge).norm();
            assert!(
                off < 1e-9 * DVector::from_column_slice(rhs).norm(),
                "{label}: {off}"
            );
        });
        assert!(checked >= 40, "{checked} systems checked");
    }

    #[test]
    fn updated_normal_equations_follow_the_rows() {
        // The least-squares multipliers' stationarity `A (g + A^T y)`, largest entry.
        let stationarity = |normal: &mut NormalEquations, a: &RowWindows, g: &[f64]| {
            let mut y = vec![0.0; a.nrows()];
            assert!(normal.multipliers(a, g, &mut y));
            let mut s = g.to_vec();
            a.tr_mul_vec_add(&y, 1.0, &mut s);
            let mut check = vec![0.0; a.nrows()];
            a.mul_vec(&s, &mut check);
            check.iter().fold(0.0f64, |m, v| m.max(v.abs()))
        };
        let (_, a) = system(8, 4);
        let (_, mut b) = system(8, 4);
        // The same windows, other values.
        for row in 0..b.nrows() {
            for (k, v) in b.window_mut(row).1.iter_mut().enumerate() {
                *v += 0.1 * ((row + k) as f64).cos();
            }
        }
        let g: Vec<f64> = (0..a.ncols()).map(|i| (i as f64).sin()).collect();
        let mut normal = NormalEquations::default();
        normal.update(&a, 0);
        assert!(stationarity(&mut normal, &a, &g) < 1e-10);
        // Other values are factored anew; the same ones are kept.
        normal.update(&b, 0);
        assert!(stationarity(&mut normal, &b, &g) < 1e-10);
        normal.update(&b, 0);
        assert!(stationarity(&mut normal, &b, &g) < 1e-10);
        // (The old factor would not do: the check can tell.)
        assert!(stationarity(&mut normal, &a, &g) > 1e-6);
    }

    /// 31 random rows of 60 columns, their windows of every length from 1 to 31, unsorted.
    fn rows_of_every_window_length(seed: u64) -> RowWindows {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let n = 60;
        let windows: Vec<(usize, usize)> = (0..31)
            .map(|k| {
                let len = 1 + (7 * k) % 31;
                ((k * 13) % (n - len + 1), len)
            })
            .collect();
        let mut a = RowWindows::new(n, windows);
        for k in 0..a.nrows() {
            for v in a.window_mut(k).1 {
                *v = rng.gen_range(-1.0..1.0);
            }
        }
        a
    }

    /// The normal equations of rows whose windows have lengths from 1 to 31 (the products'
    /// fixed-length loops up to 24, the general one past them) give the least-squares
    /// multipliers of the dense algebra.
    #[test]
    fn normal_equations_of_every_window_length_match_the_dense_solve() {
        let a = rows_of_every_window_length(51);
        let n = a.ncols();
        let g: Vec<f64> = (0..n).map(|i| (0.3 * i as f64).cos()).collect();
        let mut normal = NormalEquations::default();
        normal.factor(&a, 0);
        assert!(normal.is_ok());
        let mut y = vec![0.0; a.nrows()];
        assert!(normal.multipliers(&a, &g, &mut y));
        let dense = a.to_dense();
        let gram = &dense * dense.transpose();
        let expected = gram
            .cholesky()
            .expect("independent rows")
            .solve(&(-(&dense * DVector::from_column_slice(&g))));
        let error = (DVector::from_vec(y) - &expected).amax();
        assert!(error < 1e-10 * expected.amax(), "{error}");
    }

    /// The band's entries come out by length as a comparison sort orders them (length,
    /// then target); normal equations prepared as others, for the same windows in other
    /// units, solve as those prepared on their own, to the bit.
    #[test]
    fn normal_equations_prepared_as_others_match_their_own_ordering() {
        let a = rows_of_every_window_length(52);
        let n = a.ncols();
        let mut ordered = NormalEquations::default();
        ordered.prepare(&a, 0);
        let key = |e: &GramEntry| (e.len, e.target);
        let mut compared = ordered.gram_found.clone();
        compared.sort_unstable_by_key(key);
        assert_eq!(
            ordered.gram.iter().map(key).collect::<Vec<_>>(),
            compared.iter().map(key).collect::<Vec<_>>()
        );
        assert!(
            ordered.gram_lengths.len() > 10,
            "{:?}",
            ordered.gram_lengths
        );
        // The same windows in other units.
        let mut b = a.clone();
        for k in 0..b.nrows() {
            let (start, values) = b.window_mut(k);
            for (j, v) in values.iter_mut().enumerate() {
                *v *= 1.0 + 0.05 * ((start + j) % 7) as f64;
            }
        }
        let g: Vec<f64> = (0..n).map(|i| (0.3 * i as f64).cos()).collect();
        let mut copied = NormalEquations::default();
        copied.prepare_as(&ordered, &b, 0);
        let mut own = NormalEquations::default();
        own.prepare(&b, 0);
        let solve = |normal: &mut NormalEquations| {
            normal.factor(&b, 0);
            assert!(normal.is_ok());
            let mut y = vec![0.0; b.nrows()];
            assert!(normal.multipliers(&b, &g, &mut y));
            y
        };
        let (y_copied, y_own) = (solve(&mut copied), solve(&mut own));
        assert!(y_copied.iter().any(|&v| v != 0.0));
        assert_eq!(y_copied, y_own);
    }

    #[test]
    fn normal_equations_project_onto_the_null_space() {
        let (_, a) = system(8, 4);
        let (n, r) = (a.ncols(), a.nrows());
        let mut normal = NormalEquations::default();
        normal.factor(&a, 0);
        assert!(normal.is_ok());
        let v: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let (mut p, mut rows) = (vec![0.0; n], vec![0.0; r]);
        normal.project(&a, &v, &mut p, &mut rows);
        let mut ap = vec![0.0; r];
        a.mul_vec(&p, &mut ap);
        assert!(ap.iter().all(|x| x.abs() < 1e-12), "{ap:?}");
        // v - p lies in the row space: the projection is orthogonal.
        let dense = a.to_dense();
        let diff = DVector::from_vec(v.clone()) - DVector::from_column_slice(&p);
        let y = (&dense * dense.transpose())
            .lu()
            .solve(&(&dense * &diff))
            .unwrap();
        assert!((dense.tr_mul(&y) - &diff).amax() < 1e-10);
        // Minimum-norm correction and multipliers against the dense formulas.
        let c: Vec<f64> = (0..r - 1).map(|i| i as f64 - 2.0).collect();
        let mut correction = vec![0.0; n];
        normal.min_norm_correction(&a, &c, &mut correction, &mut rows);
        let mut ac = vec![0.0; r];
        a.mul_vec(&correction, &mut ac);
        for (i, v) in ac.iter().enumerate() {
            let target = if i < c.len() { -c[i] } else { 0.0 };
            assert!((v - target).abs() < 1e-10);
        }
        let mut y = vec![0.0; r];
        assert!(normal.multipliers(&a, &v, &mut y));
        let mut stationarity = v.clone();
        a.tr_mul_vec_add(&y, 1.0, &mut stationarity);
        let mut check = vec![0.0; r];
        a.mul_vec(&stationarity, &mut check);
        assert!(check.iter().all(|x| x.abs() < 1e-10));
    }

    /// Independent rows are factored without the regularization; a row repeated makes the
    /// factorization fall back to it, and the projection still lands in the null space.
    #[test]
    fn dependent_rows_take_the_regularized_normal_equations() {
        let (_, a) = system(8, 5);
        let mut normal = NormalEquations::default();
        normal.factor(&a, 0);
        assert!(normal.is_ok() && normal.shift == 0.0);
        let (n, r) = (a.ncols(), a.nrows());
        // The last row twice.
        let mut repeated = RowWindows::new(
            n,
            (0..=r).map(|k| {
                let (start, values) = a.window(k.min(r - 1));
                (start, values.len())
            }),
        );
        for k in 0..=r {
            let values = a.window(k.min(r - 1)).1.to_vec();
            repeated.window_mut(k).1.copy_from_slice(&values);
        }
        normal.factor(&repeated, 0);
        assert!(
            normal.is_ok() && normal.shift > 0.0,
            "shift {}",
            normal.shift
        );
        let v: Vec<f64> = (0..n).map(|i| (i as f64 * 0.3).cos()).collect();
        let (mut p, mut rows) = (vec![0.0; n], vec![0.0; r + 1]);
        normal.project(&repeated, &v, &mut p, &mut rows);
        let mut ap = vec![0.0; r + 1];
        repeated.mul_vec(&p, &mut ap);
        assert!(ap.iter().all(|x| x.abs() < 1e-9), "{ap:?}");
    }
}
