//! The constraints' curvature `sum_i lambda_i hess c_i`, summed into the Hessian's band by
//! plan.
//!
//! Every model of a solve adds, for each quadratic constraint form `c_i` (a segment's
//! length, a marker link's displacement coordinate), `lambda_i 2 M_i` to the band. One form
//! at a time, each nonzero of `M_i` takes a band index computed from its row and column
//! (through the lifted problem's map of the coefficients into its unknowns), and the forms
//! of one segment write the same entries once each: a segment's length and its link's
//! three coordinates share their window, so at N = 100 every entry was written four times
//! through four index computations (6 % of a tracked vision frame).
//!
//! [`CurvaturePlan`] groups the forms by window, up to [`GROUP`] to a group. For each entry
//! of a group's union of nonzeros it keeps the band index and the group's [`GROUP`]
//! coefficients (zero where a form has none), so that a model adds
//! `sum_t lambda_t (2 M_t)_ij` once per entry, at its stored index.

use crate::quadratic::LocalQuadratic;
use crate::solver::SymmetricBand;

/// Forms per group: a segment's length and its link's three coordinates.
const GROUP: usize = 4;

/// The plan of `sum_t s_t hess q_t` over fixed forms `q_t`, each with its scale's index.
#[derive(Clone, Debug, Default)]
pub(crate) struct CurvaturePlan {
    /// Per group, the index of each form's scale ([`NO_SCALE`]: a padding slot).
    scales: Vec<[usize; GROUP]>,
    /// Per group, its first entry (and, last, the entries' count).
    group_starts: Vec<usize>,
    /// Per entry, its index in the band's storage and its [`GROUP`] coefficients.
    targets: Vec<usize>,
    coefficients: Vec<[f64; GROUP]>,
    /// The band's dimension and bandwidth the indices are for.
    shape: (usize, usize),
}

/// A group's unused slot.
const NO_SCALE: usize = usize::MAX;

impl CurvaturePlan {
    /// The plan for `terms` (each a form and the index of its scale), the forms' indices
    /// `i` going to `to_band[i]` (increasing) in bands shaped as `band`.
    ///
    /// Made with every lifted problem, so kept cheap: the forms are sorted by window, and a
    /// group's union of nonzeros is summed in a table of its window's entries.
    ///
    /// # Panics
    /// If an entry falls outside `band`.
    pub fn new<'a>(
        terms: impl IntoIterator<Item = (&'a LocalQuadratic, usize)>,
        to_band: &[usize],
        band: &SymmetricBand,
    ) -> Self {
        // Forms by window, in the order given within a window (a stable sort).
        let mut terms: Vec<(&LocalQuadratic, usize)> = terms.into_iter().collect();
        terms.sort_by_key(|(form, _)| (form.offset(), form.len()));
        let mut plan = Self {
            shape: (band.dim(), band.bandwidth()),
            ..Self::default()
        };
        // A group's sums on its window's entries `(i, j)`, `i >= j`, at `j * len + i`.
        let mut sums: Vec<Option<[f64; GROUP]>> = Vec::new();
        let same_window = |a: &(&LocalQuadratic, usize), b: &(&LocalQuadratic, usize)| {
            (a.0.offset(), a.0.len()) == (b.0.offset(), b.0.len())
        };
        for forms in terms.chunk_by(same_window) {
            let (offset, len) = (forms[0].0.offset(), forms[0].0.len());
            let map = &to_band[offset..offset + len];
            debug_assert!(map.windows(2).all(|w| w[0] < w[1]), "a decreasing map");
            if sums.len() < len * len {
                sums.resize(len * len, None);
            }
            for group in forms.chunks(GROUP) {
                let mut scales = [NO_SCALE; GROUP];
                for (slot, &(form, scale)) in group.iter().enumerate() {
                    scales[slot] = scale;
                    for (i, j, value) in form.hessian_entries() {
                        let sum = &mut sums[(j - offset) * len + (i - offset)];
                        sum.get_or_insert([0.0; GROUP])[slot] += value;
                    }
                }
                plan.scales.push(scales);
                plan.group_starts.push(plan.targets.len());
                // By band column, then row: the order of the storage (the table left empty).
                for j in 0..len {
                    for i in j..len {
                        let Some(values) = sums[j * len + i].take() else {
                            continue;
                        };
                        let (bi, bj) = (map[i], map[j]);
                        assert!(
                            bi - bj <= band.bandwidth() && bi < band.dim(),
                            "curvature entry ({bi}, {bj}) outside the band"
                        );
                        plan.targets.push(band.storage_index(bi, bj));
                        plan.coefficients.push(values);
                    }
                }
            }
        }
        plan.group_starts.push(plan.targets.len());
        plan
    }

    /// `band += sum_t scales[index_t] hess q_t`.
    ///
    /// # Panics
    /// In debug builds, if `band` is not shaped as the plan's.
    pub fn add_to(&self, scales: &[f64], band: &mut SymmetricBand) {
        debug_assert_eq!(self.shape, (band.dim(), band.bandwidth()));
        let data = band.values_mut();
        for (g, indices) in self.scales.iter().enumerate() {
            let s = indices.map(|k| if k == NO_SCALE { 0.0 } else { scales[k] });
            let entries = self.group_starts[g]..self.group_starts[g + 1];
            for (&target, c) in self.targets[entries.clone()]
                .iter()
                .zip(&self.coefficients[entries])
            {
                data[target] += s[0] * c[0] + s[1] * c[1] + s[2] * c[2] + s[3] * c[3];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quadratic::LocalQuadratic;

    /// A random symmetric form on `offset .. offset + len` with some zero entries.
    fn form(offset: usize, len: usize, seed: u64) -> LocalQuadratic {
        let mut state = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
            ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let mut q = LocalQuadratic::zeros(offset, len);
        for _ in 0..3 {
            let p: Vec<f64> = (0..len)
                .map(|_| if next() > 0.3 { 0.0 } else { next() })
                .collect();
            let r: Vec<f64> = (0..len).map(|_| next()).collect();
            q.add_symmetric_product(next(), &p, &r);
        }
        q
    }

    #[test]
    fn the_plan_sums_what_the_forms_add_one_at_a_time() {
        // Forms sharing windows (more than a group's worth on one), overlapping ones, and a
        // map that spreads the indices as the lifted problem's does.
        let forms: Vec<LocalQuadratic> = (0..14)
            .map(|k| form(4 * (k % 4), if k % 5 == 0 { 8 } else { 12 }, k as u64))
            .collect();
        let to_band: Vec<usize> = (0..24).map(|i| i + 3 * (i / 4)).collect();
        let n = to_band[23] + 1;
        let mut planned = SymmetricBand::zeros(n, 20);
        let terms: Vec<(&LocalQuadratic, usize)> =
            forms.iter().enumerate().map(|(k, f)| (f, 13 - k)).collect();
        let plan = CurvaturePlan::new(terms.iter().copied(), &to_band, &planned);
        let scales: Vec<f64> = (0..14).map(|k| 0.3 * k as f64 - 1.7).collect();
        plan.add_to(&scales, &mut planned);
        let mut direct = nalgebra::DMatrix::zeros(24, 24);
        for &(f, k) in &terms {
            f.add_hessian(scales[k], &mut direct);
        }
        let mut largest = 0.0f64;
        for i in 0..24 {
            for j in 0..24 {
                let got = planned.get(to_band[i], to_band[j]);
                assert!(
                    (got - direct[(i, j)]).abs() <= 1e-13 * (1.0 + direct[(i, j)].abs()),
                    "({i}, {j}): {got} against {}",
                    direct[(i, j)]
                );
                largest = largest.max(direct[(i, j)].abs());
            }
        }
        assert!(largest > 0.5, "a sum that could be wrong");
        // Nothing off the map's image.
        let image: Vec<bool> = (0..n).map(|i| to_band.contains(&i)).collect();
        for i in 0..n {
            for j in 0..n {
                if !(image[i] && image[j]) {
                    assert_eq!(planned.get(i, j), 0.0, "({i}, {j})");
                }
            }
        }
    }
}
