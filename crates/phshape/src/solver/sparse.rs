//! The sparse shapes the solver works with, and their factorizations.
//!
//! * [`RowWindows`]: a matrix whose every row is nonzero only on one contiguous window of
//!   columns (a constraint of the PH model touches three coefficient pairs, or the run of
//!   segments between two seen knots).
//! * [`SymmetricBand`]: a symmetric matrix with `b` sub-diagonals, lower band stored, and
//!   [`BandCholesky`], its `L L^T` factorization in `O(n b^2)`.
//! * [`BandLu`]: a general band matrix and its LU factorization with partial pivoting
//!   (LAPACK's `gbtf2` scheme: pivoting widens the upper band by `kl`); for the symmetric
//!   indefinite KKT systems, first `L D L^T` without pivoting
//!   ([`BandLu::factor_symmetric`]), checked by its first solve's residual, the LU its
//!   fallback.
//!
//! Every buffer is sized once and reused: no method allocates after construction unless a
//! larger shape is asked for.

use nalgebra::DMatrix;

/// Where symmetric updates go: a dense matrix or a [`SymmetricBand`].
///
/// Callers pass both triangles of a symmetric update (`(i, j)` and `(j, i)`); a dense matrix
/// stores both, a band keeps the lower one.
pub trait SymmetricSink {
    /// Adds `value` at `(i, j)`.
    fn add_entry(&mut self, i: usize, j: usize, value: f64);
    /// Adds `value` at `(i, j)` and, for `i != j`, at `(j, i)`: both triangles of a
    /// symmetric update in one call (a band writes its lower entry only).
    fn add_pair(&mut self, i: usize, j: usize, value: f64) {
        self.add_entry(i, j, value);
        if i != j {
            self.add_entry(j, i, value);
        }
    }
    /// Adds the symmetric matrix `band` (its nonzeros, each pair once).
    fn add_band(&mut self, band: &SymmetricBand)
    where
        Self: Sized,
    {
        add_band_entries(self, band);
    }
}

/// [`SymmetricSink::add_band`] entry by entry.
fn add_band_entries(sink: &mut impl SymmetricSink, band: &SymmetricBand) {
    for j in 0..band.dim() {
        for (i, &v) in (j..).zip(band.column(j)) {
            if v != 0.0 {
                sink.add_pair(i, j, v);
            }
        }
    }
}

impl SymmetricSink for DMatrix<f64> {
    fn add_entry(&mut self, i: usize, j: usize, value: f64) {
        self[(i, j)] += value;
    }
}

/// Rows nonzero only on a contiguous window of columns each.
#[derive(Clone, Debug, PartialEq)]
pub struct RowWindows {
    ncols: usize,
    starts: Vec<usize>,
    lens: Vec<usize>,
    offsets: Vec<usize>,
    values: Vec<f64>,
}

impl RowWindows {
    /// Zero rows on the windows `(start, len)`, for `ncols` columns.
    ///
    /// # Panics
    /// If a window reaches past `ncols`.
    pub fn new(ncols: usize, windows: impl IntoIterator<Item = (usize, usize)>) -> Self {
        let windows = windows.into_iter();
        let rows = windows.size_hint().0;
        let mut out = Self {
            ncols,
            starts: Vec::with_capacity(rows),
            lens: Vec::with_capacity(rows),
            offsets: Vec::with_capacity(rows),
            values: Vec::new(),
        };
        let mut total = 0;
        for (start, len) in windows {
            assert!(start + len <= ncols, "window {start}+{len} past {ncols}");
            out.starts.push(start);
            out.lens.push(len);
            out.offsets.push(total);
            total += len;
        }
        // (One allocation for the values: a cold start builds a dozen of these.)
        out.values = vec![0.0; total];
        out
    }

    /// Number of rows.
    pub fn nrows(&self) -> usize {
        self.starts.len()
    }

    /// Number of columns.
    pub fn ncols(&self) -> usize {
        self.ncols
    }

    /// First column and values of row `row`.
    #[inline]
    pub fn window(&self, row: usize) -> (usize, &[f64]) {
        let o = self.offsets[row];
        (self.starts[row], &self.values[o..o + self.lens[row]])
    }

    /// Every row's values, one after another (row `row` from [`Self::value_offset`]).
    pub(crate) fn values(&self) -> &[f64] {
        &self.values
    }

    /// Where row `row`'s values begin in [`Self::values`].
    pub(crate) fn value_offset(&self, row: usize) -> usize {
        self.offsets[row]
    }

    /// First column and mutable values of row `row`.
    pub fn window_mut(&mut self, row: usize) -> (usize, &mut [f64]) {
        let o = self.offsets[row];
        (self.starts[row], &mut self.values[o..o + self.lens[row]])
    }

    /// Moves row `row`'s window to begin at `start` (same length).
    ///
    /// # Panics
    /// If the window would reach past the last column.
    pub fn set_start(&mut self, row: usize, start: usize) {
        assert!(
            start + self.lens[row] <= self.ncols,
            "window past the last column"
        );
        self.starts[row] = start;
    }

    /// Sets every stored value to `value`.
    pub fn fill(&mut self, value: f64) {
        self.values.fill(value);
    }

    /// `out = self * x`.
    pub fn mul_vec(&self, x: &[f64], out: &mut [f64]) {
        for (row, o) in out.iter_mut().enumerate() {
            let (start, w) = self.window(row);
            *o = dot(w, &x[start..start + w.len()]);
        }
    }

    /// `out += scale * self^T y`.
    pub fn tr_mul_vec_add(&self, y: &[f64], scale: f64, out: &mut [f64]) {
        for (row, &yr) in y.iter().enumerate() {
            let (start, w) = self.window(row);
            let s = scale * yr;
            for (o, v) in out[start..start + w.len()].iter_mut().zip(w) {
                *o += s * v;
            }
        }
    }

    /// The Frobenius norm.
    pub fn frobenius_norm(&self) -> f64 {
        dot(&self.values, &self.values).sqrt()
    }

    /// The largest window length (0 without rows).
    pub fn max_window(&self) -> usize {
        self.lens.iter().copied().max().unwrap_or(0)
    }

    /// `band += scale * self^T self`; the band must be at least `max_window() - 1` wide.
    pub fn add_gram_to(&self, scale: f64, band: &mut SymmetricBand) {
        for row in 0..self.nrows() {
            let (start, w) = self.window(row);
            for (i, &wi) in w.iter().enumerate() {
                if wi == 0.0 {
                    continue;
                }
                for (j, &wj) in w.iter().enumerate().take(i + 1) {
                    band.add_lower(start + i, start + j, scale * wi * wj);
                }
            }
        }
    }

    /// Copies rows `0..other.nrows()` of `other` (same window lengths) into rows
    /// `first..` of `self`, windows included.
    pub fn copy_rows_from(&mut self, other: &RowWindows, first: usize) {
        for row in 0..other.nrows() {
            let (start, w) = other.window(row);
            debug_assert_eq!(w.len(), self.lens[first + row]);
            self.starts[first + row] = start;
            let o = self.offsets[first + row];
            self.values[o..o + w.len()].copy_from_slice(w);
        }
    }

    /// The dense matrix.
    pub fn to_dense(&self) -> DMatrix<f64> {
        let mut out = DMatrix::zeros(self.nrows(), self.ncols);
        for row in 0..self.nrows() {
            let (start, w) = self.window(row);
            for (j, v) in w.iter().enumerate() {
                out[(row, start + j)] = *v;
            }
        }
        out
    }
}

/// `a . b` (over the shorter of the two), summed in four interleaved partial sums: a
/// single running sum is one chain of dependent additions the compiler may not reorder, and
/// the band solves spend most of their time in these products.
#[inline(always)]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let len = a.len().min(b.len());
    let (a, b) = (&a[..len], &b[..len]);
    let (a4, b4) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = a4
        .remainder()
        .iter()
        .zip(b4.remainder())
        .map(|(x, y)| x * y)
        .sum();
    let mut sums = [0.0; 4];
    for (x, y) in a4.zip(b4) {
        for k in 0..4 {
            sums[k] += x[k] * y[k];
        }
    }
    (sums[0] + sums[2]) + (sums[1] + sums[3]) + tail
}

/// `x_j - sum_i column_i next_i`, the back substitution's update of an unknown from the
/// ones after it (`next`, nearest first), with the far end summed first: in a substitution
/// the nearest unknowns are the last computed, and a sum that takes them last lets the
/// next unknown start before the last one is known (the chain from unknown to unknown is
/// one product and one subtraction instead of the whole sum; a back substitution of order
/// 809 and half-width 27, timed alone, went from 10.0 to 5.7 us).
#[inline(always)]
fn substitute(x_j: f64, column: &[f64], next: &[f64]) -> f64 {
    let len = column.len().min(next.len());
    if len == 0 {
        return x_j;
    }
    let (a, b) = (&column[1..len], &next[1..len]);
    let (a4, b4) = (a.rchunks_exact(4), b.rchunks_exact(4));
    let (near_a, near_b) = (a4.remainder(), b4.remainder());
    let mut sums = [0.0; 4];
    for (x, y) in a4.zip(b4) {
        for k in 0..4 {
            sums[k] += x[k] * y[k];
        }
    }
    let mut rest = (sums[0] + sums[2]) + (sums[1] + sums[3]);
    for (x, y) in near_a.iter().zip(near_b).rev() {
        rest += x * y;
    }
    (x_j - rest) - column[0] * next[0]
}

/// `x -= y_0 c_0 + y_1 c_1` row by row, `(x - y_0 c_0) - y_1 c_1` (the roundings of the two
/// columns one after the other), where `c_0` and `c_1` may end at different rows: a forward
/// substitution's update from two pivot columns at once.
fn subtract_two_columns(x: &mut [f64], (y0, c0): (f64, &[f64]), (y1, c1): (f64, &[f64])) {
    let common = c0.len().min(c1.len());
    subtract_two_products(&mut x[..common], (y0, &c0[..common]), (y1, &c1[..common]));
    for (r, c) in x[common..].iter_mut().zip(&c0[common..]) {
        *r -= c * y0;
    }
    for (r, c) in x[common..].iter_mut().zip(&c1[common..]) {
        *r -= c * y1;
    }
}

/// `(a . b, sum |a_i b_i|)`, in four interleaved lanes each (one running sum is a chain of
/// additions as long as the slices).
fn dot_and_size(a: &[f64], b: &[f64]) -> (f64, f64) {
    let len = a.len().min(b.len());
    let (a, b) = (&a[..len], &b[..len]);
    let (a4, b4) = (a.chunks_exact(4), b.chunks_exact(4));
    let (mut dot, mut size) = (0.0, 0.0);
    for (x, y) in a4.remainder().iter().zip(b4.remainder()) {
        dot += x * y;
        size += (x * y).abs();
    }
    let (mut dots, mut sizes) = ([0.0; 4], [0.0; 4]);
    for (x, y) in a4.zip(b4) {
        for k in 0..4 {
            let p = x[k] * y[k];
            dots[k] += p;
            sizes[k] += p.abs();
        }
    }
    (
        (dots[0] + dots[2]) + (dots[1] + dots[3]) + dot,
        (sizes[0] + sizes[2]) + (sizes[1] + sizes[3]) + size,
    )
}

/// `max_i |v_i|` (0 for an empty slice; NaN entries are passed over, as by `f64::max`), in
/// four interleaved lanes: `f64::max`'s NaN rule keeps a single fold from vectorizing, and
/// the symmetric factorization takes one per pivot column.
pub(crate) fn max_abs(v: &[f64]) -> f64 {
    let chunks = v.chunks_exact(4);
    let mut largest = chunks
        .remainder()
        .iter()
        .fold(0.0f64, |m, x| m.max(x.abs()));
    let mut lanes = [0.0f64; 4];
    for chunk in chunks {
        for k in 0..4 {
            let a = chunk[k].abs();
            if a > lanes[k] {
                lanes[k] = a;
            }
        }
    }
    for lane in lanes {
        largest = largest.max(lane);
    }
    largest
}

/// A symmetric `n x n` matrix with `bandwidth` sub-diagonals (lower band stored by columns).
#[derive(Clone, Debug, PartialEq)]
pub struct SymmetricBand {
    n: usize,
    bandwidth: usize,
    data: Vec<f64>,
}

impl SymmetricBand {
    /// The zero matrix.
    pub fn zeros(n: usize, bandwidth: usize) -> Self {
        let bandwidth = bandwidth.min(n.saturating_sub(1));
        Self {
            n,
            bandwidth,
            data: vec![0.0; n * (bandwidth + 1)],
        }
    }

    /// Makes this the zero `n x n` matrix with `bandwidth` sub-diagonals, in the same buffer
    /// (no allocation while it fits the capacity).
    pub fn reshape(&mut self, n: usize, bandwidth: usize) {
        self.n = n;
        self.bandwidth = bandwidth.min(n.saturating_sub(1));
        self.data.clear();
        self.data.resize(n * (self.bandwidth + 1), 0.0);
    }

    /// Reserves room for `extra` more sub-diagonals, so that a later [`Self::reshape`] to a
    /// band that much wider does not allocate.
    pub fn reserve_bandwidth(&mut self, extra: usize) {
        self.data.reserve(self.n * extra);
    }

    /// Dimension.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Sub-diagonals stored.
    pub fn bandwidth(&self) -> usize {
        self.bandwidth
    }

    fn index(&self, i: usize, j: usize) -> usize {
        debug_assert!(
            i >= j && i - j <= self.bandwidth,
            "({i}, {j}) outside the band"
        );
        j * (self.bandwidth + 1) + (i - j)
    }

    /// Where entry `(i, j)`, `i >= j` within the band, is stored in [`Self::values_mut`].
    pub(crate) fn storage_index(&self, i: usize, j: usize) -> usize {
        self.index(i, j)
    }

    /// The stored entries (see [`Self::storage_index`]): column `j` from `(j, j)` on,
    /// `bandwidth + 1` slots per column (past the matrix's end, zeros).
    pub(crate) fn values(&self) -> &[f64] {
        &self.data
    }

    /// The stored entries, to change (see [`Self::values`]).
    pub(crate) fn values_mut(&mut self) -> &mut [f64] {
        &mut self.data
    }

    /// Sets every entry to zero.
    pub fn clear(&mut self) {
        self.data.fill(0.0);
    }

    /// Entry `(i, j)` (zero outside the band).
    pub fn get(&self, i: usize, j: usize) -> f64 {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        if i - j > self.bandwidth {
            0.0
        } else {
            self.data[self.index(i, j)]
        }
    }

    /// Column `j` on and below the diagonal: entries `(j, j), (j + 1, j), ..` within the band.
    ///
    /// # Panics
    /// If `j` is not below the dimension.
    pub fn column(&self, j: usize) -> &[f64] {
        assert!(j < self.n, "column {j} of a {0} x {0} matrix", self.n);
        let len = self.bandwidth.min(self.n - 1 - j);
        &self.data[j * (self.bandwidth + 1)..=j * (self.bandwidth + 1) + len]
    }

    /// Adds `value` at `(i, j)` and, by symmetry, `(j, i)`, for `i >= j`.
    pub fn add_lower(&mut self, i: usize, j: usize, value: f64) {
        let k = self.index(i, j);
        self.data[k] += value;
    }

    /// `out += scale * self * x`.
    pub fn mul_vec_add(&self, x: &[f64], scale: f64, out: &mut [f64]) {
        let (n, b) = (self.n, self.bandwidth);
        for j in 0..n {
            let len = b.min(n - 1 - j);
            let column = &self.data[j * (b + 1)..j * (b + 1) + len + 1];
            let xj = scale * x[j];
            for (o, &v) in out[j + 1..=j + len].iter_mut().zip(&column[1..]) {
                *o += v * xj;
            }
            out[j] += column[0] * xj + scale * dot(&column[1..], &x[j + 1..=j + len]);
        }
    }

    /// The largest absolute entry.
    pub fn amax(&self) -> f64 {
        self.data.iter().fold(0.0, |m, v| m.max(v.abs()))
    }

    /// The largest diagonal entry.
    pub fn max_diagonal(&self) -> f64 {
        (0..self.n).fold(f64::NEG_INFINITY, |m, i| m.max(self.data[self.index(i, i)]))
    }

    /// The dense matrix.
    pub fn to_dense(&self) -> DMatrix<f64> {
        DMatrix::from_fn(self.n, self.n, |i, j| self.get(i, j))
    }
}

impl SymmetricSink for SymmetricBand {
    fn add_entry(&mut self, i: usize, j: usize, value: f64) {
        if i >= j {
            self.add_lower(i, j, value);
        }
    }

    fn add_pair(&mut self, i: usize, j: usize, value: f64) {
        self.add_lower(i.max(j), i.min(j), value);
    }

    fn add_band(&mut self, band: &SymmetricBand) {
        if (band.n, band.bandwidth) == (self.n, self.bandwidth) {
            for (d, v) in self.data.iter_mut().zip(&band.data) {
                *d += v;
            }
        } else {
            add_band_entries(self, band);
        }
    }
}

/// The pivot of a band Cholesky column (`column[0]` of `original + shift I` after the
/// earlier columns' updates) checked against `floor` times its entry of the matrix
/// (`original`), and the column scaled by it; its slot then holds `1 / L_jj` and `L_.j`.
/// `false` at a refused pivot.
#[inline(always)]
fn cholesky_pivot(column: &mut [f64], original: f64, shift: f64, floor: f64) -> bool {
    let d = column[0] + shift;
    if !(d > floor * (original + shift) && d > 0.0 && d.is_finite()) {
        return false;
    }
    let inverse = 1.0 / d.sqrt();
    column[0] = inverse;
    for v in &mut column[1..] {
        *v *= inverse;
    }
    true
}

/// Column `j` of a right-looking band Cholesky factorization (`stride` slots per column,
/// `len` entries below the diagonal): its pivot ([`cholesky_pivot`]), then its outer
/// product taken from the trailing columns it reaches. `false` at a refused pivot.
#[inline(always)]
fn cholesky_column(
    data: &mut [f64],
    original: &[f64],
    j: usize,
    stride: usize,
    len: usize,
    shift: f64,
    floor: f64,
) -> bool {
    let (head, tail) = data.split_at_mut((j + 1) * stride);
    let column = &mut head[j * stride..j * stride + len + 1];
    if !cholesky_pivot(column, original[j * stride], shift, floor) {
        return false;
    }
    // A_ci -= L_cj L_ij for columns c = j + 1 ..= j + len, rows i = c ..= j + len.
    for c in 1..=len {
        let lcj = column[c];
        if lcj == 0.0 {
            continue;
        }
        let target = &mut tail[(c - 1) * stride..(c - 1) * stride + len - c + 1];
        for (t, &lij) in target.iter_mut().zip(&column[c..]) {
            *t -= lcj * lij;
        }
    }
    true
}

/// `$kernel::<{ $value }>(args)` when `$value` is one of the literals listed, `$otherwise`
/// when not: a kernel whose loops have a fixed length, for the compiler to unroll, for the
/// common lengths, and the general loop for the others.
macro_rules! with_const_length {
    ($value:expr, [$($w:literal)*], $kernel:ident $args:tt, $otherwise:expr) => {
        match $value {
            $($w => $kernel::<$w> $args,)*
            _ => $otherwise,
        }
    };
}
pub(crate) use with_const_length;

/// [`with_const_length`] for the kernels of a band's stride `S = b + 1` (`b` sub-diagonals):
/// `b` from 1 to 16, the normal equations' bands.
macro_rules! with_fixed_stride {
    ($b:expr, $kernel:ident $args:tt, $otherwise:expr) => {
        with_const_length!(
            $b + 1,
            [2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17],
            $kernel $args,
            $otherwise
        )
    };
}

/// The forward substitution of [`BandCholesky::solve_in_place`] over the pairs of columns
/// `j, j + 1 < full` that both reach a whole band of `S - 1` sub-diagonals: the same
/// operations as its general loop, in loops of fixed lengths. Returns the first column left.
fn forward_full_pairs<const S: usize>(data: &[f64], rhs: &mut [f64], full: usize) -> usize {
    let mut j = 0;
    while j + 1 < full {
        let c0: &[f64; S] = data[j * S..(j + 1) * S].try_into().expect("one column");
        let c1: &[f64; S] = data[(j + 1) * S..(j + 2) * S]
            .try_into()
            .expect("one column");
        let y0 = rhs[j] * c0[0];
        let y1 = (rhs[j + 1] - c0[1] * y0) * c1[0];
        rhs[j] = y0;
        rhs[j + 1] = y1;
        // `subtract_two_columns` with column j's `S - 2` rows below j + 1 and column j + 1's
        // `S - 1`.
        let x = &mut rhs[j + 2..j + 1 + S];
        for k in 0..S - 2 {
            x[k] = (x[k] - y0 * c0[k + 2]) - y1 * c1[k + 1];
        }
        x[S - 2] -= c1[S - 1] * y1;
        j += 2;
    }
    j
}

/// The back substitution of [`BandCholesky::solve_in_place`] over the columns `j < full`
/// (each reaching a whole band of `S - 1` sub-diagonals), in loops of fixed lengths.
fn backward_full_columns<const S: usize>(data: &[f64], rhs: &mut [f64], full: usize) {
    for j in (0..full).rev() {
        let c: &[f64; S] = data[j * S..(j + 1) * S].try_into().expect("one column");
        rhs[j] = substitute(rhs[j], &c[1..], &rhs[j + 1..j + S]) * c[0];
    }
}

/// [`cholesky_column`] for columns `0 .. full` of a band of `S - 1` sub-diagonals, each
/// reaching the whole band: the loops have fixed lengths, for the compiler to unroll.
fn cholesky_full_columns<const S: usize>(
    data: &mut [f64],
    original: &[f64],
    full: usize,
    shift: f64,
    floor: f64,
) -> bool {
    for j in 0..full {
        let (head, tail) = data[j * S..(j + S) * S].split_at_mut(S);
        let column: &mut [f64; S] = head.try_into().expect("one column");
        if !cholesky_pivot(column, original[j * S], shift, floor) {
            return false;
        }
        for c in 1..S {
            let lcj = column[c];
            if lcj == 0.0 {
                continue;
            }
            let target = &mut tail[(c - 1) * S..c * S];
            for r in c..S {
                target[r - c] -= lcj * column[r];
            }
        }
    }
    true
}

/// The Cholesky factor `L` of a [`SymmetricBand`] (plus a diagonal shift), same band.
#[derive(Clone, Debug, Default)]
pub struct BandCholesky {
    /// `L` below the diagonal, and `1 / L_jj` on it: the solves multiply by the inverse
    /// pivots (a division on a substitution's chain from unknown to unknown costs three
    /// times a product's latency), and a column is scaled by one division, as LAPACK's
    /// `dpbtf2` does.
    factor: Option<SymmetricBand>,
    ok: bool,
}

impl BandCholesky {
    /// Factors `matrix + shift I`; `false` if it is not positive definite. Reuses the buffer
    /// when the shape is unchanged.
    pub fn factor(&mut self, matrix: &SymmetricBand, shift: f64) -> bool {
        self.factor_with_pivot_floor(matrix, shift, 0.0)
    }

    /// [`Self::factor`], refused also at a pivot below `floor` times its entry of
    /// `matrix + shift I` (a row nearly a combination of the earlier ones).
    pub fn factor_with_pivot_floor(
        &mut self,
        matrix: &SymmetricBand,
        shift: f64,
        floor: f64,
    ) -> bool {
        let l = match &mut self.factor {
            Some(l) => {
                if (l.n, l.bandwidth) != (matrix.n, matrix.bandwidth) {
                    l.reshape(matrix.n, matrix.bandwidth);
                }
                l.data.copy_from_slice(&matrix.data);
                l
            }
            slot => slot.insert(matrix.clone()),
        };
        let (n, b) = (l.n, l.bandwidth);
        let stride = b + 1;
        // Right-looking: column j is finished, then its outer product leaves the trailing
        // columns it reaches (each update a contiguous run of a column). Columns that reach
        // a whole band's width are eliminated by a kernel of that width, when it is one of
        // the common ones (its loops then have fixed lengths), the last `b` by the general
        // one.
        let original = &matrix.data;
        let full = n.saturating_sub(b);
        self.ok = with_fixed_stride!(
            b,
            cholesky_full_columns(&mut l.data, original, full, shift, floor),
            (0..full).all(|j| cholesky_column(&mut l.data, original, j, stride, b, shift, floor))
        ) && (full..n).all(|j| {
            cholesky_column(
                &mut l.data,
                original,
                j,
                stride,
                b.min(n - 1 - j),
                shift,
                floor,
            )
        });
        self.ok
    }

    /// Whether the last factorization succeeded.
    pub fn is_ok(&self) -> bool {
        self.ok
    }

    /// Sizes the factor's buffer for `matrix` (and its reserve), without factoring.
    pub fn prepare(&mut self, matrix: &SymmetricBand) {
        if self.factor.is_none() {
            let mut factor = matrix.clone();
            factor
                .data
                .reserve(matrix.data.capacity() - matrix.data.len());
            self.factor = Some(factor);
        }
    }

    /// Solves `(matrix + shift I) y = rhs` in place.
    ///
    /// # Panics
    /// If the last factorization failed.
    pub fn solve_in_place(&self, rhs: &mut [f64]) {
        assert!(self.ok, "solve with a failed Cholesky factorization");
        let l = self.factor.as_ref().expect("factored");
        let (n, b) = (l.n, l.bandwidth);
        let stride = b + 1;
        // Forward, two columns at a time: the second unknown from the first in registers,
        // then both columns' updates in one pass. Columns that reach a whole band's width go
        // through a kernel of that width when it is a common one (fixed loop lengths; the
        // same operations).
        let column = |j: usize| &l.data[j * stride..j * stride + 1 + b.min(n - 1 - j)];
        let full = n.saturating_sub(b);
        let mut j = with_fixed_stride!(b, forward_full_pairs(&l.data, rhs, full), 0);
        while j + 1 < n {
            let (c0, c1) = (column(j), column(j + 1));
            let y0 = rhs[j] * c0[0];
            let y1 = match c0.get(1) {
                Some(l) => (rhs[j + 1] - l * y0) * c1[0],
                None => rhs[j + 1] * c1[0],
            };
            rhs[j] = y0;
            rhs[j + 1] = y1;
            let (c0, c1) = (c0.get(2..).unwrap_or_default(), &c1[1..]);
            subtract_two_columns(&mut rhs[j + 2..], (y0, c0), (y1, c1));
            j += 2;
        }
        if j < n {
            rhs[j] *= column(j)[0];
        }
        for j in (full..n).rev() {
            let c = column(j);
            rhs[j] = substitute(rhs[j], &c[1..], &rhs[j + 1..n]) * c[0];
        }
        with_fixed_stride!(
            b,
            backward_full_columns(&l.data, rhs, full),
            for j in (0..full).rev() {
                let c = column(j);
                rhs[j] = substitute(rhs[j], &c[1..], &rhs[j + 1..=j + b]) * c[0];
            }
        );
    }
}

/// A general band matrix (`kl` sub- and `ku` super-diagonals) and its LU factorization with
/// partial pivoting.
///
/// A symmetric matrix is better factored by [`BandLu::factor_symmetric`]: `L D L^T` without
/// pivoting, checked, the LU its fallback.
#[derive(Clone, Debug, Default)]
pub struct BandLu {
    n: usize,
    kl: usize,
    ku: usize,
    /// Row `i`, columns `i - kl ..= i + ku + kl` (room for the fill of pivoting); for a
    /// compact symmetric matrix ([`Self::reset_symmetric`]) columns `i ..= i + kl`.
    data: Vec<f64>,
    /// The multipliers of column `k`, rows `k + 1 ..= k + kl`.
    multipliers: Vec<f64>,
    pivots: Vec<usize>,
    /// The last column of each row that may be nonzero: found when the factorization starts,
    /// grown by the fill. (After [`Self::factor_symmetric`]: the last row of each column of
    /// `L`.)
    extent: Vec<usize>,
    ok: bool,
    /// Whether the last factorization is the symmetric one ([`Self::factor_symmetric`]):
    /// `data` then still holds the matrix itself.
    symmetric: bool,
    /// Whether the symmetric factorization's residual has been checked since it was made.
    checked: bool,
    /// `L D L^T`: column `j` of `L` below the diagonal at `j * (kl + 1) + 1 ..`, `D_jj` at
    /// `j * (kl + 1)`.
    ldl: Vec<f64>,
    /// The right-hand side of the first symmetric solve, kept for its residual.
    rhs: Vec<f64>,
    /// The symmetric factorization's elimination order of a square matrix (empty: the
    /// matrix's own), and the permuted vector of its solves.
    order: Vec<usize>,
    permuted: Vec<f64>,
    /// The first and last column of each row that may be nonzero when the symmetric
    /// factorization of a band started (the rows the residual check reads; empty: the
    /// whole band).
    spans: Vec<(usize, usize)>,
    /// Whether `data` holds a symmetric matrix compactly ([`Self::reset_symmetric`]): its
    /// upper triangle only, row `i`'s columns `i ..= i + kl` at `i * (kl + 1)`.
    compact: bool,
    /// [`Self::at`]'s layout: the storage from one row's diagonal to the next one's, less
    /// one, and the columns a row keeps left of its diagonal.
    row_step: usize,
    lower_room: usize,
    /// The compact matrix while the LU fallback expands it into `data`.
    spare: Vec<f64>,
    /// The residual check's products `A x` and `|A| |x|` of a compact matrix.
    products: Vec<f64>,
    sizes: Vec<f64>,
}

/// Whether the first entry of a column (its pivot, the rest below it) passes
/// [`SYMMETRIC_PIVOT`].
fn acceptable_pivot(column: &[f64]) -> bool {
    let largest = max_abs(column);
    column[0].abs() > SYMMETRIC_PIVOT * largest && column[0].is_finite()
}

/// `t = (t - s0 u0) - s1 u1`, elementwise, for slices of one length.
fn subtract_two_products(target: &mut [f64], (s0, u0): (f64, &[f64]), (s1, u1): (f64, &[f64])) {
    let len = target.len();
    let (u0, u1) = (&u0[..len], &u1[..len]);
    for i in 0..len {
        target[i] = (target[i] - s0 * u0[i]) - s1 * u1[i];
    }
}

/// The symmetric factorization is refused at a pivot below this share of its column's
/// largest entry (the multipliers would grow past its inverse).
const SYMMETRIC_PIVOT: f64 = 1e-10;
/// ... and at a first solve whose residual exceeds this share of `|A| |x| + |b|` (LU with
/// partial pivoting reaches about `1e-15`).
const SYMMETRIC_RESIDUAL: f64 = 1e-11;

impl BandLu {
    /// Resets to the zero `n x n` matrix with bands `kl`, `ku` (reusing the buffers).
    pub fn reset(&mut self, n: usize, kl: usize, ku: usize) {
        self.reshape(n, kl, ku, false);
    }

    /// Resets to the zero symmetric `n x n` matrix with `b` sub- and super-diagonals, stored
    /// compactly: its upper triangle only, row `i`'s columns `i ..= i + b` one after another
    /// (reusing the buffers). The callers add the entries `(i, j)`, `i <= j`, only; it is
    /// factored by [`Self::factor_symmetric`] (without an elimination order), whose
    /// residual check reads the matrix by symmetry, and its LU fallback expands it.
    ///
    /// A third of the general band's storage (which keeps both triangles and the room for
    /// pivoting's fill): at N = 100 the lifted KKT system's is 180 kB instead of 530 kB, and
    /// the assembly writes and clears each entry once.
    pub fn reset_symmetric(&mut self, n: usize, b: usize) {
        self.reshape(n, b, b, true);
    }

    /// [`Self::reset`] and [`Self::reset_symmetric`]: the zero matrix of that shape, in the
    /// storage of that mode, clearing only what the last matrix can have written when the
    /// shape is unchanged.
    fn reshape(&mut self, n: usize, kl: usize, ku: usize, compact: bool) {
        let old_shape = (self.n, self.kl, self.ku, self.compact);
        self.n = n;
        self.kl = kl.min(n.saturating_sub(1));
        self.ku = ku.min(n.saturating_sub(1));
        self.set_layout(compact);
        let len = n * if compact { self.kl + 1 } else { self.width() };
        let same_shape = old_shape == (n, self.kl, self.ku, compact) && self.data.len() == len;
        if same_shape {
            // The last symmetric factorization of a band left its matrix in place, whose
            // nonzeros lie within each row's span; otherwise the band of the matrix. (In the
            // general storage the room for pivoting's fill is cleared by the LU,
            // [`Self::factor`], which the symmetric factorization of the solver's KKT systems
            // mostly spares.) A compact row starts at its diagonal.
            let spans = self.symmetric && self.spans.len() == n;
            for i in 0..n {
                let (first, last) = if spans {
                    self.spans[i]
                } else {
                    (i.saturating_sub(self.kl), (i + self.ku).min(n - 1))
                };
                let first = if compact { i } else { first };
                let (start, end) = (self.at(i, first), self.at(i, last));
                self.data[start..=end].fill(0.0);
            }
        } else {
            self.data.clear();
            self.data.resize(len, 0.0);
        }
        // (The multipliers and pivots are all written by `factor` before they are read.)
        self.multipliers.resize(n * self.kl, 0.0);
        self.pivots.resize(n, 0);
        self.extent.resize(n, 0);
        self.ok = false;
        self.symmetric = false;
    }

    /// The general band's row length (with the room for pivoting's fill).
    fn width(&self) -> usize {
        2 * self.kl + self.ku + 1
    }

    /// A compact symmetric matrix ([`Self::reset_symmetric`]) written into the general
    /// band storage, both triangles, for the LU; nothing for a general one.
    fn expand_compact(&mut self) {
        if !self.compact {
            return;
        }
        let (n, stride) = (self.n, self.kl + 1);
        // (Copied, not swapped: `data` keeps the capacity reserved for the general band.)
        self.spare.clear();
        self.spare.extend_from_slice(&self.data);
        self.set_layout(false);
        self.data.clear();
        self.data.resize(n * self.width(), 0.0);
        for i in 0..n {
            for k in 0..stride.min(n - i) {
                let v = self.spare[i * stride + k];
                let (upper, lower) = (self.at(i, i + k), self.at(i + k, i));
                self.data[upper] = v;
                self.data[lower] = v;
            }
        }
    }

    /// Reserves room for an `n x n` matrix with bands up to `kl`, `ku`, so that a later
    /// [`Self::reset`] within them does not allocate.
    pub fn reserve(&mut self, n: usize, kl: usize, ku: usize) {
        let width = 2 * kl + ku + 1;
        self.data
            .reserve((n * width).saturating_sub(self.data.len()));
        self.multipliers
            .reserve((n * kl).saturating_sub(self.multipliers.len()));
        self.pivots.reserve(n.saturating_sub(self.pivots.len()));
        self.extent.reserve(n.saturating_sub(self.extent.len()));
        self.ldl
            .reserve((n * (kl + 1)).saturating_sub(self.ldl.len()));
        self.rhs.reserve(n.saturating_sub(self.rhs.len()));
        self.order.reserve(n.saturating_sub(self.order.len()));
        self.permuted.reserve(n.saturating_sub(self.permuted.len()));
        self.spans.reserve(n.saturating_sub(self.spans.len()));
        self.spare
            .reserve((n * (kl.max(ku) + 1)).saturating_sub(self.spare.len()));
        self.products.reserve(n.saturating_sub(self.products.len()));
        self.sizes.reserve(n.saturating_sub(self.sizes.len()));
    }

    /// Where entry `(i, j)` is stored: `i * row_step + j + lower_room` (compact:
    /// `i * (kl + 1) + (j - i)`; general: `i * width + (j + kl - i)`).
    #[inline]
    fn at(&self, i: usize, j: usize) -> usize {
        debug_assert!(if self.compact {
            i <= j && j <= i + self.ku
        } else {
            j + self.kl >= i && j <= i + self.ku + self.kl
        });
        i * self.row_step + j + self.lower_room
    }

    /// Sets the storage mode, and [`Self::at`]'s layout for it and the bands.
    fn set_layout(&mut self, compact: bool) {
        self.compact = compact;
        (self.row_step, self.lower_room) = if compact {
            (self.kl, 0)
        } else {
            (self.width() - 1, self.kl)
        };
    }

    /// Where entry `(i, j)` (inside the band) is stored, for [`Self::add_at`]: an assembly
    /// that adds to the same entries every time can look it up once.
    pub(crate) fn index(&self, i: usize, j: usize) -> usize {
        debug_assert!(
            j + self.kl >= i && j <= i + self.ku,
            "({i}, {j}) outside the band"
        );
        self.at(i, j)
    }

    /// Adds `value` at the entry stored at `index` ([`Self::index`]).
    #[inline]
    pub(crate) fn add_at(&mut self, index: usize, value: f64) {
        self.data[index] += value;
    }

    /// Adds `value` at `(i, j)`, inside the band.
    ///
    /// # Panics
    /// In debug builds, outside the band.
    pub fn add(&mut self, i: usize, j: usize, value: f64) {
        debug_assert!(
            j + self.kl >= i && j <= i + self.ku,
            "({i}, {j}) outside the band"
        );
        let k = self.at(i, j);
        self.data[k] += value;
    }

    /// Adds `scale * values` to row `i` from column `first` on, inside the band.
    ///
    /// # Panics
    /// In debug builds, outside the band.
    pub fn add_to_row(&mut self, i: usize, first: usize, scale: f64, values: &[f64]) {
        if values.is_empty() {
            return;
        }
        debug_assert!(
            first + self.kl >= i && first + values.len() - 1 <= i + self.ku,
            "row {i}, columns {first}.. outside the band"
        );
        let start = self.at(i, first);
        for (d, v) in self.data[start..start + values.len()]
            .iter_mut()
            .zip(values)
        {
            *d += scale * v;
        }
    }

    /// Sets the lower triangle of a square matrix (`kl = ku = n - 1`) to its upper one's
    /// transpose: for a symmetric matrix assembled in its upper triangle.
    ///
    /// # Panics
    /// If the band is not the whole matrix.
    pub fn mirror_upper(&mut self) {
        assert!(!self.compact, "mirroring a compact symmetric matrix");
        let n = self.n;
        assert!(
            self.kl + 1 >= n && self.ku + 1 >= n,
            "mirroring a band narrower than its matrix"
        );
        for i in 1..n {
            for j in 0..i {
                let (lower, upper) = (self.at(i, j), self.at(j, i));
                self.data[lower] = self.data[upper];
            }
        }
    }

    /// Factors in place; `false` on an exactly zero pivot or a non-finite value.
    ///
    /// Each elimination touches row `k`'s columns up to its last nonzero one (its extent,
    /// grown by the fill), not the whole room the band keeps for pivoting's fill: rows of a
    /// KKT system end at different columns and rarely need a swap (a sixth less time for
    /// the lifted vision frame at N = 100: `docs/performance-history.md`).
    pub fn factor(&mut self) -> bool {
        self.expand_compact();
        self.symmetric = false;
        let (n, kl) = (self.n, self.kl);
        let width = self.width();
        self.ok = false;
        for i in 0..n.saturating_sub(self.ku + 1) {
            let (first, last) = (i + self.ku + 1, (i + self.ku + kl).min(n - 1));
            let start = self.at(i, first);
            self.data[start..=start + (last - first)].fill(0.0);
        }
        for i in 0..n {
            let last = (i + self.ku).min(n - 1);
            let row = &self.data[self.at(i, i)..=self.at(i, last)];
            self.extent[i] = i + row.iter().rposition(|&v| v != 0.0).unwrap_or(0);
        }
        for k in 0..n {
            let last_row = (k + kl).min(n - 1);
            let mut pivot = k;
            let mut best = self.data[self.at(k, k)].abs();
            for i in k + 1..=last_row {
                let v = self.data[self.at(i, k)].abs();
                if v > best {
                    best = v;
                    pivot = i;
                }
            }
            self.pivots[k] = pivot;
            if !(best > 0.0 && best.is_finite()) {
                return false;
            }
            if pivot != k {
                // Columns k..=extent of rows k and pivot (> k), as two disjoint slices.
                let last = self.extent[k].max(self.extent[pivot]);
                let count = last - k + 1;
                let (a, b) = (self.at(k, k), self.at(pivot, k));
                let (head, tail) = self.data.split_at_mut(b);
                head[a..a + count].swap_with_slice(&mut tail[..count]);
                self.extent.swap(k, pivot);
            }
            // (One division per column, as LAPACK's getf2 does: the pivot is the largest of
            // its column, far from underflow.)
            let inverse = 1.0 / self.data[self.at(k, k)];
            let last_col = self.extent[k];
            let count = last_col - k;
            let row_k = self.at(k, k) + 1;
            for i in k + 1..=last_row {
                let m = self.data[self.at(i, k)] * inverse;
                self.multipliers[k * kl + (i - k - 1)] = m;
                if m == 0.0 {
                    continue;
                }
                self.extent[i] = self.extent[i].max(last_col);
                // Row k's columns k+1..=last_col and row i's, as two disjoint slices.
                let row_i = self.at(i, k + 1) - i * width;
                let (head, tail) = self.data.split_at_mut(i * width);
                let source = &head[row_k..row_k + count];
                let target = &mut tail[row_i..row_i + count];
                for (t, s) in target.iter_mut().zip(source) {
                    *t -= m * s;
                }
            }
        }
        self.ok = true;
        true
    }

    /// Factors a symmetric matrix (`kl = ku`, entries added to both triangles) as
    /// `A = L D L^T` without pivoting, from the upper triangle; the first solve checks its
    /// residual against `A`, still in the band storage. A pivot below `1e-10` of its
    /// column's largest entry, or a first solve whose residual exceeds
    /// `1e-11 (|A| |x| + |b|)`, falls back to [`Self::factor`]'s LU with partial pivoting.
    /// `false` if that fails too.
    ///
    /// For the KKT systems of the solver, `[W A^T; A 0]` in an order that puts each
    /// constraint row after the first half of its window, a row's pivot is
    /// `-sum a_j^2 / d_j` over the unknowns eliminated before it; a symmetric band of
    /// half-width `b` costs `n b^2 / 2` multiply-adds against the LU's `2 n b^2` (its fill
    /// doubles the upper band), and its solves `2 n b` against `3 n b`.
    ///
    /// `order` (a square matrix only; empty: `0 .. n`) is the elimination order: the
    /// factorization is that of `P A P^T` with `(P A P^T)_ij = A_{order[i], order[j]}`.
    pub fn factor_symmetric(&mut self, order: &[usize]) -> bool {
        let (n, b) = (self.n, self.kl);
        if b != self.ku {
            return self.factor();
        }
        assert!(
            order.is_empty() || (b + 1 == n && order.len() == n && !self.compact),
            "an elimination order for a band or of another size"
        );
        self.ok = false;
        self.symmetric = false;
        let stride = b + 1;
        // (Every entry is written below: copied, or zero past its column's extent.)
        self.ldl.resize(n * stride, 0.0);
        self.order.clear();
        self.order.extend_from_slice(order);
        if order.is_empty() {
            // Column j of the lower triangle is row j of the upper one, contiguous in `data`.
            for j in 0..n {
                let last = (j + b).min(n - 1);
                let row = &self.data[self.at(j, j)..=self.at(j, last)];
                let extent = row.iter().rposition(|&v| v != 0.0).unwrap_or(0);
                let column = &mut self.ldl[j * stride..(j + 1) * stride];
                // The whole row: past its extent it holds zeros (one copy instead of a copy
                // and a `memset` call on a few entries per column).
                column[..row.len()].copy_from_slice(row);
                if row.len() < stride {
                    column[row.len()..].fill(0.0);
                }
                self.extent[j] = j + extent;
            }
            // Row `i`'s last nonzero column is its extent, its first one the first column
            // whose extent reaches it (the matrix is symmetric).
            self.spans.clear();
            self.spans.extend((0..n).map(|i| (i, self.extent[i])));
            let mut reached = 0;
            for k in 0..n {
                let end = self.extent[k];
                for i in (reached + 1).max(k + 1)..=end {
                    self.spans[i].0 = k;
                }
                reached = reached.max(end);
            }
        } else {
            self.spans.clear();
            for (j, &oj) in order.iter().enumerate() {
                let row = &self.data[self.at(oj, 0)..=self.at(oj, n - 1)];
                self.ldl[j * stride + n - j..(j + 1) * stride].fill(0.0);
                let column = &mut self.ldl[j * stride..j * stride + n - j];
                for (l, &oi) in column.iter_mut().zip(&order[j..]) {
                    *l = row[oi];
                }
                self.extent[j] = j + column.iter().rposition(|&v| v != 0.0).unwrap_or(0);
            }
        }
        if b + 1 == n {
            return self.factor_symmetric_square();
        }
        // Right-looking, two pivot columns at a time: column j's outer product `u u^T / d`
        // first reaches column j + 1, whose pivot is then final; each later column takes
        // both outer products in one pass, `(t - s_0 u_0) - s_1 u_1`, within the extents
        // (grown by the fill): the same roundings as one column at a time, for half the
        // passes over the trailing columns. Then `L_.j = u / d`.
        let mut j = 0;
        while j < n {
            let len0 = self.extent[j] - j;
            let (head, tail) = self.ldl.split_at_mut((j + 1) * stride);
            // Column j's whole slot, rows j ..= j + b (zero past its extent).
            let first = &mut head[j * stride..];
            if !acceptable_pivot(&first[..=len0]) {
                return self.factor();
            }
            let inverse0 = 1.0 / first[0];
            if len0 == 0 {
                j += 1;
                continue;
            }
            // Column j + 1 (offset 1 of column j), rows j + 1 ..= j + len0.
            let (second, rest) = tail.split_at_mut(stride);
            if first[1] != 0.0 {
                let s = first[1] * inverse0;
                self.extent[j + 1] = self.extent[j + 1].max(j + len0);
                for (t, &u) in second[..len0].iter_mut().zip(&first[1..]) {
                    *t -= s * u;
                }
            }
            let len1 = self.extent[j + 1] - (j + 1);
            if !acceptable_pivot(&second[..=len1]) {
                return self.factor();
            }
            let inverse1 = 1.0 / second[0];
            // Columns j + c, c >= 2: rows j + c ..= j + len0 from column j (offsets c ..),
            // rows j + c ..= j + 1 + len1 from column j + 1 (offsets c - 1 ..). Both products
            // go over the rows the pair reaches, in one pass: past its extent a column holds
            // zeros, and `t - 0 u` is `t` (the same values as each column over its own rows,
            // without a case for each overlap). A target column's extent grows to the pair's
            // reach even where only one of its two entries is nonzero (stop 25: tracked
            // frames at N = 3-200 give the same knots to the bit as with each entry's own
            // column's reach, for 1 % fewer instructions).
            let reach = len0.max(len1 + 1);
            for c in 2..=reach {
                let u0 = if c <= len0 { first[c] } else { 0.0 };
                let u1 = if c <= len1 + 1 { second[c - 1] } else { 0.0 };
                if u0 == 0.0 && u1 == 0.0 {
                    continue;
                }
                let extent = &mut self.extent[j + c];
                *extent = (*extent).max(j + reach);
                let len = reach + 1 - c;
                let target = &mut rest[(c - 2) * stride..(c - 2) * stride + len];
                let (s0, s1) = (u0 * inverse0, u1 * inverse1);
                let v1 = &second[c - 1..c - 1 + len];
                // Column j's slot ends at row j + b: the row past it (column j + 1's reach to
                // row j + 1 + b) is outside column j's band.
                let within = len.min(stride - c);
                subtract_two_products(
                    &mut target[..within],
                    (s0, &first[c..c + within]),
                    (s1, &v1[..within]),
                );
                for (t, &u) in target[within..].iter_mut().zip(&v1[within..]) {
                    *t -= s1 * u;
                }
            }
            for v in &mut first[1..=len0] {
                *v *= inverse0;
            }
            for v in &mut second[1..=len1] {
                *v *= inverse1;
            }
            j += 2;
        }
        self.symmetric = true;
        self.checked = false;
        self.ok = true;
        true
    }

    /// [`Self::factor_symmetric`]'s eliminations for a band as wide as the matrix (the
    /// short KKT systems of N = 3), two pivot columns at a time: each trailing column takes
    /// both outer products in one pass, `(t - s_0 u_0) - s_1 u_1` (the same roundings as one
    /// column at a time). Columns are full (extent `n - 1`): at order 24, 276 short passes
    /// of one column each cost more in loop overhead than their flops.
    fn factor_symmetric_square(&mut self) -> bool {
        let n = self.n;
        self.extent.iter_mut().for_each(|e| *e = n - 1);
        let ldl = &mut self.ldl[..n * n];
        let mut j = 0;
        while j < n {
            let (head, tail) = ldl.split_at_mut((j + 1) * n);
            let first = &mut head[j * n..(j + 1) * n - j];
            if !acceptable_pivot(first) {
                return self.factor();
            }
            let inverse_first = 1.0 / first[0];
            if j + 1 == n {
                break;
            }
            // Column j + 1 (rows j + 1 ..) from column j, then its own pivot.
            let (second, rest) = tail.split_at_mut(n);
            let second = &mut second[..n - j - 1];
            let s = first[1] * inverse_first;
            if s != 0.0 {
                for (t, &u) in second.iter_mut().zip(&first[1..]) {
                    *t -= s * u;
                }
            }
            if !acceptable_pivot(second) {
                return self.factor();
            }
            let inverse_second = 1.0 / second[0];
            // Columns c = j + 2 .., rows c ..: both outer products.
            for (k, target) in rest.chunks_exact_mut(n).take(n - j - 2).enumerate() {
                let c = j + 2 + k;
                let (s0, s1) = (
                    first[c - j] * inverse_first,
                    second[c - j - 1] * inverse_second,
                );
                let len = n - c;
                subtract_two_products(
                    &mut target[..len],
                    (s0, &first[c - j..c - j + len]),
                    (s1, &second[c - j - 1..c - j - 1 + len]),
                );
            }
            for v in &mut first[1..] {
                *v *= inverse_first;
            }
            for v in &mut second[1..] {
                *v *= inverse_second;
            }
            j += 2;
        }
        self.symmetric = true;
        self.checked = false;
        self.ok = true;
        true
    }

    /// The number of negative pivots of `D` when the last factorization is a checked
    /// `L D L^T` (its first solve's residual passed), `None` otherwise (the LU fallback, or
    /// not solved yet). By Sylvester's law of inertia it is the number of negative
    /// eigenvalues of `A`.
    pub fn negative_pivots(&self) -> Option<usize> {
        if !(self.ok && self.symmetric && self.checked) {
            return None;
        }
        let stride = self.kl + 1;
        Some(
            self.ldl
                .iter()
                .step_by(stride)
                .take(self.n)
                .filter(|&&d| d < 0.0)
                .count(),
        )
    }

    /// `X = A^{-1} X` for the `k` right-hand sides of `x`, stored by rows (row `i`'s `k`
    /// values together), by the checked `L D L^T` in its natural order: each column of `L`
    /// updates every right-hand side in one pass over contiguous values (a covariance's
    /// columns took 3.5 instructions per multiply-add solved one at a time). `false`, and
    /// `x` untouched, when the factorization is not such a one (the LU, an `L D L^T` whose
    /// first solve has not checked it, or one in another elimination order).
    ///
    /// # Panics
    /// If `x` does not hold `k` values per row.
    pub fn solve_many_symmetric(&self, x: &mut [f64], k: usize) -> bool {
        if !(self.ok && self.symmetric && self.checked && self.order.is_empty()) {
            return false;
        }
        let (n, stride) = (self.n, self.kl + 1);
        assert_eq!(x.len(), n * k, "k values per row");
        // Column `j` of `L` below the diagonal: rows `j + 1 ..= extent[j]`.
        let column = |j: usize| &self.ldl[j * stride + 1..=j * stride + self.extent[j] - j];
        for j in 0..n {
            let (head, tail) = x.split_at_mut((j + 1) * k);
            let y = &head[j * k..];
            for (row, &l) in tail.chunks_exact_mut(k).zip(column(j)) {
                for (t, &v) in row.iter_mut().zip(y) {
                    *t -= l * v;
                }
            }
        }
        for (row, d) in x.chunks_exact_mut(k).zip(self.ldl.iter().step_by(stride)) {
            for v in row {
                *v /= d;
            }
        }
        for j in (0..n).rev() {
            let (head, tail) = x.split_at_mut((j + 1) * k);
            let row = &mut head[j * k..];
            for (next, &l) in tail.chunks_exact(k).zip(column(j)) {
                for (t, &v) in row.iter_mut().zip(next) {
                    *t -= l * v;
                }
            }
        }
        true
    }

    /// `x = A^{-1} x` in place by the symmetric factorization (in its elimination order).
    fn solve_symmetric(&mut self, x: &mut [f64]) {
        if self.order.is_empty() {
            self.solve_ldl(x);
            return;
        }
        let mut permuted = std::mem::take(&mut self.permuted);
        permuted.clear();
        permuted.extend(self.order.iter().map(|&o| x[o]));
        self.solve_ldl(&mut permuted);
        for (&o, &v) in self.order.iter().zip(&permuted) {
            x[o] = v;
        }
        self.permuted = permuted;
    }

    /// `x = (L D L^T)^{-1} x` in place.
    fn solve_ldl(&self, x: &mut [f64]) {
        let n = self.n;
        let stride = self.kl + 1;
        // Column `j` of `L` below the diagonal.
        let column = |j: usize| &self.ldl[j * stride + 1..=j * stride + self.extent[j] - j];
        // Forward, two columns at a time (as in `BandCholesky::solve_in_place`).
        let mut j = 0;
        while j + 1 < n {
            let (c0, c1) = (column(j), column(j + 1));
            let y0 = x[j];
            let y1 = match c0.first() {
                Some(l) => x[j + 1] - l * y0,
                None => x[j + 1],
            };
            x[j + 1] = y1;
            let c0 = c0.get(1..).unwrap_or_default();
            subtract_two_columns(&mut x[j + 2..], (y0, c0), (y1, c1));
            j += 2;
        }
        for (v, d) in x.iter_mut().zip(self.ldl.iter().step_by(stride)) {
            *v /= d;
        }
        for j in (0..n).rev() {
            let c = column(j);
            x[j] = substitute(x[j], c, &x[j + 1..=j + c.len()]);
        }
    }

    /// Whether `A x = b` holds to [`SYMMETRIC_RESIDUAL`] (componentwise scale), `A` read
    /// from the band storage.
    fn residual_is_small(&mut self, x: &[f64], b: &[f64]) -> bool {
        if self.compact {
            return self.compact_residual_is_small(x, b);
        }
        let n = self.n;
        let (mut worst, mut scale) = (0.0f64, 0.0f64);
        for (i, bi) in b.iter().enumerate().take(n) {
            let (first, last) = match self.spans.get(i) {
                Some(&span) => span,
                None => (i.saturating_sub(self.kl), (i + self.ku).min(n - 1)),
            };
            let row = &self.data[self.at(i, first)..=self.at(i, last)];
            let (ax, size) = dot_and_size(row, &x[first..=last]);
            worst = worst.max((bi - ax).abs());
            scale = scale.max(size + bi.abs());
        }
        worst <= SYMMETRIC_RESIDUAL * scale && worst.is_finite()
    }

    /// [`Self::residual_is_small`] for a compact symmetric matrix: row `i`'s stored entries
    /// give `(A x)_i` from the columns `j >= i` and, by symmetry, `(A x)_j` their share
    /// `a_ij x_i`.
    fn compact_residual_is_small(&mut self, x: &[f64], b: &[f64]) -> bool {
        let (n, stride) = (self.n, self.kl + 1);
        let (mut products, mut sizes) = (
            std::mem::take(&mut self.products),
            std::mem::take(&mut self.sizes),
        );
        products.clear();
        products.resize(n, 0.0);
        sizes.clear();
        sizes.resize(n, 0.0);
        for i in 0..n {
            let last = self.spans[i].1;
            let row = &self.data[i * stride..=i * stride + (last - i)];
            let (ax, size) = dot_and_size(row, &x[i..=last]);
            products[i] += ax;
            sizes[i] += size;
            let xi = x[i];
            for ((p, s), &a) in products[i + 1..=last]
                .iter_mut()
                .zip(&mut sizes[i + 1..=last])
                .zip(&row[1..])
            {
                let v = a * xi;
                *p += v;
                *s += v.abs();
            }
        }
        let (mut worst, mut scale) = (0.0f64, 0.0f64);
        for ((bi, ax), size) in b.iter().zip(&products).zip(&sizes) {
            worst = worst.max((bi - ax).abs());
            scale = scale.max(size + bi.abs());
        }
        (self.products, self.sizes) = (products, sizes);
        worst <= SYMMETRIC_RESIDUAL * scale && worst.is_finite()
    }

    /// Solves `A x = rhs` in place with the last factorization. After
    /// [`Self::factor_symmetric`], the first solve checks its residual and, if it is too
    /// large, factors `A` by LU and solves again; the solution is all NaN if that LU is
    /// singular.
    ///
    /// # Panics
    /// If the last factorization failed.
    pub fn solve_in_place(&mut self, rhs: &mut [f64]) {
        assert!(self.ok, "solve with a failed LU factorization");
        if self.symmetric {
            if self.checked {
                self.solve_symmetric(rhs);
                return;
            }
            let mut kept = std::mem::take(&mut self.rhs);
            kept.clear();
            kept.extend_from_slice(rhs);
            self.solve_symmetric(rhs);
            let small = self.residual_is_small(rhs, &kept);
            if !small {
                rhs.copy_from_slice(&kept);
            }
            self.rhs = kept;
            if small {
                self.checked = true;
                return;
            }
            if !self.factor() {
                rhs.fill(f64::NAN);
                return;
            }
        }
        self.solve_pivoted(rhs);
    }

    /// The LU's solve.
    fn solve_pivoted(&self, rhs: &mut [f64]) {
        let (n, kl) = (self.n, self.kl);
        for k in 0..n {
            rhs.swap(k, self.pivots[k]);
            let b = rhs[k];
            let below = &mut rhs[k + 1..=(k + kl).min(n - 1)];
            let multipliers = &self.multipliers[k * kl..(k + 1) * kl];
            for (r, m) in below.iter_mut().zip(multipliers) {
                *r -= m * b;
            }
        }
        for k in (0..n).rev() {
            let last = self.extent[k];
            let row = &self.data[self.at(k, k)..=self.at(k, last)];
            let s = rhs[k] - dot(&row[1..], &rhs[k + 1..=last]);
            rhs[k] = s / row[0];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;
    use rand::{Rng, SeedableRng};

    fn rng(seed: u64) -> rand::rngs::StdRng {
        rand::rngs::StdRng::seed_from_u64(seed)
    }

    #[test]
    fn row_windows_products_match_the_dense_matrix() {
        let mut r = rng(1);
        let mut a = RowWindows::new(9, [(0, 3), (2, 4), (5, 4), (1, 1)]);
        for row in 0..a.nrows() {
            for v in a.window_mut(row).1 {
                *v = r.gen_range(-1.0..1.0);
            }
        }
        let dense = a.to_dense();
        let x: Vec<f64> = (0..9).map(|_| r.gen_range(-1.0..1.0)).collect();
        let y: Vec<f64> = (0..4).map(|_| r.gen_range(-1.0..1.0)).collect();
        let mut ax = vec![0.0; 4];
        a.mul_vec(&x, &mut ax);
        let expected = &dense * DVector::from_column_slice(&x);
        assert!((DVector::from_vec(ax) - expected).amax() < 1e-14);
        let mut aty = vec![1.0; 9];
        a.tr_mul_vec_add(&y, 2.0, &mut aty);
        let expected =
            dense.tr_mul(&DVector::from_column_slice(&y)) * 2.0 + DVector::repeat(9, 1.0);
        assert!((DVector::from_vec(aty) - expected).amax() < 1e-14);
        let mut gram = SymmetricBand::zeros(9, a.max_window() - 1);
        a.add_gram_to(0.5, &mut gram);
        assert!((gram.to_dense() - dense.tr_mul(&dense) * 0.5).amax() < 1e-14);
        assert!((a.frobenius_norm() - dense.norm()).abs() < 1e-14);
    }

    fn random_band(n: usize, b: usize, seed: u64) -> SymmetricBand {
        let mut r = rng(seed);
        let mut m = SymmetricBand::zeros(n, b);
        for j in 0..n {
            for i in j..(j + b + 1).min(n) {
                m.add_lower(i, j, r.gen_range(-1.0..1.0));
            }
            // Diagonally dominant: positive definite.
            m.add_lower(j, j, 2.0 * (b as f64 + 1.0));
        }
        m
    }

    #[test]
    fn band_products_and_cholesky_match_dense_algebra() {
        // Bands narrower than the matrix take the fixed-width kernels for b = 1 ..= 16 (b = 11
        // is the lifted vision problem's normal equations), the general loops past them.
        for (n, b) in [
            (1, 0),
            (7, 2),
            (12, 11),
            (30, 5),
            (40, 11),
            (41, 16),
            (45, 17),
            (9, 1),
        ] {
            let m = random_band(n, b, n as u64);
            let dense = m.to_dense();
            assert_eq!(dense, dense.transpose());
            for j in 0..n {
                let below: Vec<f64> = (j..(j + b + 1).min(n)).map(|i| dense[(i, j)]).collect();
                assert_eq!(m.column(j), below.as_slice(), "n={n} b={b} column {j}");
            }
            let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
            let mut out = vec![0.0; n];
            m.mul_vec_add(&x, 1.5, &mut out);
            let expected = &dense * DVector::from_column_slice(&x) * 1.5;
            assert!((DVector::from_vec(out) - expected).amax() < 1e-12);

            let mut chol = BandCholesky::default();
            assert!(chol.factor(&m, 0.25));
            let mut y = x.clone();
            chol.solve_in_place(&mut y);
            let shifted = &dense + DMatrix::identity(n, n) * 0.25;
            let residual = &shifted * DVector::from_vec(y) - DVector::from_column_slice(&x);
            assert!(residual.amax() < 1e-12, "n={n} b={b}");
        }
        let mut indefinite = SymmetricBand::zeros(2, 1);
        indefinite.add_lower(0, 0, 1.0);
        indefinite.add_lower(1, 0, 2.0);
        indefinite.add_lower(1, 1, 1.0);
        assert!(!BandCholesky::default().factor(&indefinite, 0.0));
    }

    #[test]
    fn band_lu_solves_indefinite_systems_that_need_pivoting() {
        for (n, kl, ku, seed) in [(1, 0, 0, 1), (6, 1, 2, 2), (20, 4, 3, 3), (15, 14, 14, 4)] {
            let mut r = rng(seed);
            let mut lu = BandLu::default();
            lu.reset(n, kl, ku);
            let mut dense = DMatrix::zeros(n, n);
            for i in 0..n {
                for j in i.saturating_sub(kl)..(i + ku + 1).min(n) {
                    // Zero diagonal: a KKT-like matrix that fails without pivoting.
                    let v = if i == j { 0.0 } else { r.gen_range(-1.0..1.0) };
                    lu.add(i, j, v);
                    dense[(i, j)] = v;
                }
            }
            if n == 1 {
                lu.add(0, 0, 3.0);
                dense[(0, 0)] = 3.0;
            }
            let rhs: Vec<f64> = (0..n).map(|i| (i as f64).cos()).collect();
            let expected = dense.clone().lu().solve(&DVector::from_column_slice(&rhs));
            assert!(lu.factor(), "n={n}");
            let mut x = rhs.clone();
            lu.solve_in_place(&mut x);
            let residual = &dense * DVector::from_column_slice(&x) - DVector::from_vec(rhs);
            assert!(residual.amax() < 1e-10, "n={n} kl={kl} ku={ku}: {residual}");
            if let Some(e) = expected {
                assert!((DVector::from_vec(x) - e).amax() < 1e-8);
            }
        }
        let mut singular = BandLu::default();
        singular.reset(2, 1, 1);
        singular.add(0, 1, 1.0);
        assert!(!singular.factor());
    }

    /// Rows ending at random columns (their extents), zero diagonals that force swaps of
    /// short rows with long ones, and one factorization object reused for the next matrix
    /// (its reset clears only the matrix's own columns), banded and dense.
    #[test]
    fn band_lu_reused_on_rows_of_every_length() {
        let mut lu = BandLu::default();
        for (n, kl, ku, seed) in [
            (30, 5, 5, 7),
            (30, 5, 5, 8),
            (12, 11, 11, 9),
            (12, 11, 11, 10),
        ] {
            let mut r = rng(seed);
            lu.reset(n, kl, ku);
            let mut dense = DMatrix::zeros(n, n);
            for i in 0..n {
                let last = r.gen_range(i..=(i + ku).min(n - 1));
                for j in i.saturating_sub(kl)..=last {
                    let v = if i == j && i % 3 == 0 {
                        0.0
                    } else {
                        r.gen_range(-1.0..1.0)
                    };
                    lu.add(i, j, v);
                    dense[(i, j)] = v;
                }
            }
            if dense.clone().lu().determinant().abs() < 1e-8 {
                continue;
            }
            assert!(lu.factor(), "n={n} seed={seed}");
            let rhs: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
            let mut x = rhs.clone();
            lu.solve_in_place(&mut x);
            let residual = &dense * DVector::from_column_slice(&x) - DVector::from_vec(rhs);
            assert!(residual.amax() < 1e-10, "n={n} seed={seed}: {residual}");
        }
    }

    /// A KKT-like symmetric band matrix: an indefinite `W` on unknowns `0, 2, 4, ..` and a
    /// constraint row at every odd position coupled to its neighbours (the solver's order:
    /// each row after the first half of its window).
    /// Resets `lu` to the zero symmetric `n x n` band of half-width `b`: compact (its upper
    /// triangle, [`BandLu::reset_symmetric`]) or general.
    fn reset_symmetric_band(lu: &mut BandLu, n: usize, b: usize, compact: bool) {
        if compact {
            lu.reset_symmetric(n, b);
        } else {
            lu.reset(n, b, b);
        }
    }

    /// Adds the symmetric entry `(i, j)`: the upper one of a compact matrix, both otherwise.
    fn add_symmetric(lu: &mut BandLu, i: usize, j: usize, v: f64) {
        if lu.compact {
            lu.add(i.min(j), i.max(j), v);
        } else {
            lu.add(i, j, v);
            if i != j {
                lu.add(j, i, v);
            }
        }
    }

    fn interleaved_kkt(n: usize, seed: u64, compact: bool) -> (BandLu, DMatrix<f64>) {
        let mut r = rng(seed);
        let b = 3;
        let mut lu = BandLu::default();
        lu.reserve(n, b, b);
        reset_symmetric_band(&mut lu, n, b, compact);
        let mut dense = DMatrix::zeros(n, n);
        for i in 0..n {
            for j in i.saturating_sub(b)..=i {
                let both_rows = i % 2 == 1 && j % 2 == 1;
                let v = match (i == j, both_rows) {
                    (_, true) => 0.0,
                    (true, false) => r.gen_range(-1.0..4.0),
                    (false, false) => r.gen_range(-1.0..1.0),
                };
                if v != 0.0 {
                    add_symmetric(&mut lu, i, j, v);
                    dense[(i, j)] = v;
                    dense[(j, i)] = v;
                }
            }
        }
        (lu, dense)
    }

    /// Both storages of a symmetric band, the general one and the compact upper triangle,
    /// factor and solve an interleaved KKT system, to the same bits.
    #[test]
    fn the_symmetric_factorization_solves_indefinite_kkt_systems() {
        for (n, seed) in [(1, 21), (7, 22), (40, 23), (121, 24)] {
            let rhs: Vec<f64> = (0..n).map(|i| (i as f64 * 0.9).sin() + 0.5).collect();
            let mut solutions = Vec::new();
            for compact in [false, true] {
                let (mut lu, dense) = interleaved_kkt(n, seed, compact);
                assert!(lu.factor_symmetric(&[]), "n={n}");
                assert!(lu.symmetric, "n={n}: refused");
                // The first solve checks the residual, the second trusts the factorization.
                for _ in 0..2 {
                    let mut x = rhs.clone();
                    lu.solve_in_place(&mut x);
                    solutions.push(x.clone());
                    let x = DVector::from_vec(x);
                    let residual = &dense * &x - DVector::from_vec(rhs.clone());
                    let scale = dense.abs() * x.abs();
                    assert!(
                        residual.amax() < 1e-12 * (scale.amax() + 1.5),
                        "n={n} compact={compact}: {} against {}",
                        residual.amax(),
                        scale.amax()
                    );
                }
                assert!(
                    lu.symmetric && lu.checked,
                    "n={n} compact={compact}: fell back"
                );
                // The residual check reads every nonzero entry of each row.
                for i in 0..n {
                    let (first, last) = lu.spans[i];
                    assert!(
                        (0..n).all(|k| dense[(i, k)] == 0.0 || (first..=last).contains(&k)),
                        "n={n} row {i}: {first}..={last}"
                    );
                }
            }
            assert!(solutions.windows(2).all(|w| w[0] == w[1]), "n={n}");
        }
    }

    /// Many right-hand sides in one pass solve as each does alone (to roundoff: the sums
    /// run in another order), and only once the first solve has checked the factorization.
    #[test]
    fn many_right_hand_sides_solve_as_one_each() {
        let (n, k) = (40, 5);
        let (mut lu, dense) = interleaved_kkt(n, 31, true);
        assert!(lu.factor_symmetric(&[]));
        let columns: Vec<Vec<f64>> = (0..k)
            .map(|c| {
                (0..n)
                    .map(|i| ((i * (c + 2)) as f64 * 0.37).cos())
                    .collect()
            })
            .collect();
        let mut rows = vec![0.0; n * k];
        for (c, column) in columns.iter().enumerate() {
            for (i, v) in column.iter().enumerate() {
                rows[i * k + c] = *v;
            }
        }
        let unchecked = rows.clone();
        assert!(!lu.solve_many_symmetric(&mut rows, k), "before the check");
        assert_eq!(rows, unchecked);
        for (c, column) in columns.iter().enumerate() {
            let mut x = column.clone();
            lu.solve_in_place(&mut x);
            let residual =
                &dense * DVector::from_vec(x.clone()) - DVector::from_vec(column.clone());
            assert!(residual.amax() < 1e-10, "{c}");
            if c == 0 {
                assert!(lu.solve_many_symmetric(&mut rows, k));
            }
            let many: Vec<f64> = (0..n).map(|i| rows[i * k + c]).collect();
            let scale = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let error = x
                .iter()
                .zip(&many)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(error < 1e-12 * scale, "column {c}: {error} of {scale}");
        }
    }

    /// A zero leading pivot is refused before any solve, a tiny one (multipliers of `1e9`)
    /// by its first solve's residual: both fall back to the LU and solve the system, from
    /// either storage (the compact one expanded); a square matrix in an elimination order
    /// that puts the zero pivot after its row is factored symmetrically.
    #[test]
    fn the_symmetric_factorization_falls_back_to_the_lu() {
        for compact in [false, true] {
            // [[0, 1], [1, 0]]: zero pivot.
            let mut swap = BandLu::default();
            reset_symmetric_band(&mut swap, 2, 1, compact);
            add_symmetric(&mut swap, 0, 1, 1.0);
            assert!(swap.factor_symmetric(&[]));
            assert!(!swap.symmetric);
            let mut x = vec![2.0, 3.0];
            swap.solve_in_place(&mut x);
            assert_eq!(x, vec![3.0, 2.0], "compact={compact}");
            // A pivot of 1e-9 against entries of 1: accepted, then refused by the residual.
            let entries = [
                (0, 0, 1e-9),
                (0, 1, 1.0),
                (1, 1, 1.0),
                (1, 2, 1.0),
                (2, 2, 1e-9),
                (2, 3, 1.0),
                (3, 3, 1.0),
            ];
            let mut tiny = BandLu::default();
            tiny.reserve(4, 1, 1);
            reset_symmetric_band(&mut tiny, 4, 1, compact);
            let mut dense = DMatrix::zeros(4, 4);
            for &(i, j, v) in &entries {
                add_symmetric(&mut tiny, i, j, v);
                dense[(i, j)] = v;
                dense[(j, i)] = v;
            }
            assert!(tiny.factor_symmetric(&[]));
            assert!(tiny.symmetric, "the pivot test refused it already");
            let rhs = vec![1.0, -2.0, 0.5, 3.0];
            let mut x = rhs.clone();
            tiny.solve_in_place(&mut x);
            assert!(!tiny.symmetric, "the residual test accepted it");
            let residual = &dense * DVector::from_column_slice(&x) - DVector::from_vec(rhs);
            assert!(residual.amax() < 1e-12, "compact={compact}: {residual}");
            // A compact storage is compact again after a reset, and empty (a general one
            // leaves the room for the fill to its next LU).
            reset_symmetric_band(&mut tiny, 4, 1, compact);
            assert_eq!(tiny.compact, compact);
            assert!(!compact || tiny.data.iter().all(|&v| v == 0.0));
        }
        // The square [[0, 1, 0], [1, 2, 1], [0, 1, 3]] eliminated in the order 1, 0, 2.
        let mut square = BandLu::default();
        square.reset(3, 2, 2);
        for (i, j, v) in [(0, 1, 1.0), (1, 1, 2.0), (1, 2, 1.0), (2, 2, 3.0)] {
            add_symmetric(&mut square, i, j, v);
        }
        assert!(square.factor_symmetric(&[1, 0, 2]));
        assert!(square.symmetric);
        let mut x = vec![1.0, 4.0, 4.0];
        square.solve_in_place(&mut x);
        assert!(square.symmetric);
        for (v, e) in x.iter().zip([1.0, 1.0, 1.0]) {
            assert!((v - e).abs() < 1e-14, "{x:?}");
        }
    }

    /// A reset after a symmetric band factorization clears only the rows' spans of the last
    /// matrix (`BandLu::reset`, `BandLu::reset_symmetric`): a narrower matrix assembled next
    /// in the same storage is solved as itself, with no entry of the last one left over.
    #[test]
    fn a_reset_clears_the_last_symmetric_matrix() {
        let (n, b) = (30, 4);
        for compact in [false, true] {
            let mut r = rng(41);
            let mut lu = BandLu::default();
            lu.reserve(n, b, b);
            for width in [b, 1] {
                reset_symmetric_band(&mut lu, n, b, compact);
                let mut dense = DMatrix::zeros(n, n);
                for i in 0..n {
                    for j in i.saturating_sub(width)..=i {
                        let v = if i == j {
                            (if i % 2 == 0 { 1.0 } else { -1.0 }) * (10.0 + r.gen_range(0.0..1.0))
                        } else {
                            r.gen_range(-1.0..1.0)
                        };
                        add_symmetric(&mut lu, i, j, v);
                        dense[(i, j)] = v;
                        dense[(j, i)] = v;
                    }
                }
                assert!(lu.factor_symmetric(&[]) && lu.symmetric, "width {width}");
                let rhs: Vec<f64> = (0..n).map(|i| (i as f64 * 0.3).sin() + 1.0).collect();
                let mut x = rhs.clone();
                lu.solve_in_place(&mut x);
                let expected = dense.clone().lu().solve(&DVector::from_vec(rhs)).unwrap();
                let error = (DVector::from_vec(x) - &expected).amax();
                assert!(error < 1e-12 * expected.amax(), "width {width}: {error}");
                assert!(lu.symmetric, "width {width}: fell back");
            }
        }
    }

    /// The square kernel (two pivot columns at a time) makes the band code's eliminations:
    /// a symmetric indefinite matrix whose corner entries are zero, factored as a square
    /// (`kl = ku = n - 1`) and as a band (`n - 2`), solves to the same bits, for even and
    /// odd orders (the last pivot alone).
    #[test]
    fn the_square_kernel_repeats_the_band_eliminations() {
        for (n, seed) in [(3, 31), (6, 32), (24, 33), (33, 34)] {
            let mut r = rng(seed);
            let mut entries = Vec::new();
            for i in 0..n {
                for j in 0..=i {
                    let corner = i == n - 1 && j == 0;
                    let v = if i == j {
                        let size = n as f64 + r.gen_range(0.0..1.0);
                        if i % 3 == 1 {
                            -size
                        } else {
                            size
                        }
                    } else if corner || (i + 2 * j) % 5 == 0 {
                        0.0
                    } else {
                        r.gen_range(-1.0..1.0)
                    };
                    entries.push((i, j, v));
                }
            }
            let rhs: Vec<f64> = (0..n).map(|i| (i as f64 * 0.4).cos()).collect();
            let solve = |b: usize| {
                let mut lu = BandLu::default();
                lu.reserve(n, b, b);
                lu.reset(n, b, b);
                for &(i, j, v) in entries.iter().filter(|e| e.2 != 0.0) {
                    lu.add(i, j, v);
                    if i != j {
                        lu.add(j, i, v);
                    }
                }
                assert!(lu.factor_symmetric(&[]) && lu.symmetric, "n={n} b={b}");
                let mut x = rhs.clone();
                lu.solve_in_place(&mut x);
                assert!(lu.symmetric, "n={n} b={b}: fell back");
                x
            };
            assert_eq!(solve(n - 1), solve(n - 2), "n={n}");
        }
    }
}
