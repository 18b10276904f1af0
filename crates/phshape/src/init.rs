//! Starting points for the Newton iteration: Appendices A and B of the paper, made robust
//! (method note, section 3.4).
//!
//! Appendix A's idea: treat each segment's middle coefficient pair `(a_i, b_i)` as if the
//! segment were straight, so `h(a_i, b_i)` points along the segment and
//! `|a_i|^2 + |b_i|^2 = l_i` (eq. 22). Here the direction comes from the best available
//! evidence (the chord when both end knots are seen, else the mean of the measured end
//! tangents, else the chord of the run of unseen knots, else a neighbour's direction), the
//! preimage from [`hopf_preimage`] (no `arctan(Dz/Dy)` and no 0/0 for a segment along x),
//! and the free phases in closed form: each pair is rotated by the phase that maximizes
//! `Re <c_i, c_{i-1}>`, which minimizes `|a_i - a_{i-1}|^2 + |b_i - b_{i-1}|^2` (eq. 24) —
//! a sign choice in the planar mode. The end pairs follow from the end tangents when they are
//! measured (`(a_0 + a_1)/2` along `t_0`), else by linear extrapolation (Step 3).

use crate::hopf::hopf_preimage;
use crate::layout::{Layout, Mode};
use crate::measurements::Measurements;
use crate::problem::Selection;
use nalgebra::{Complex, Vector3};

type Pair = (Complex<f64>, Complex<f64>);

/// `c` rotated by the phase (spatial) or sign (planar) that best aligns it with `reference`.
fn aligned(mode: Mode, c: Pair, reference: Pair) -> Pair {
    let inner = c.0 * reference.0.conj() + c.1 * reference.1.conj();
    let rotation = match mode {
        Mode::Spatial if inner.norm() > 0.0 => inner.conj() / inner.norm(),
        Mode::Spatial => Complex::new(1.0, 0.0),
        Mode::Planar => Complex::new(if inner.re < 0.0 { -1.0 } else { 1.0 }, 0.0),
    };
    (c.0 * rotation, c.1 * rotation)
}

/// The pair of norm `sqrt(length)` whose Hopf image points along `direction`.
fn scaled_preimage(direction: &Vector3<f64>, length: f64) -> Pair {
    let (a, b) =
        hopf_preimage(direction).unwrap_or((Complex::new(1.0, 0.0), Complex::new(0.0, 0.0)));
    let s = length.sqrt();
    (a * s, b * s)
}

/// Knot tangents estimated from seen knot positions, for a curved start of position-only
/// problems (a start with straight segments is a degenerate point of the constraints: there
/// the length and the chord have the same gradient, and Newton steps blow up).
///
/// At a seen knot `B` between seen neighbours `A` and `C` the estimate is the tangent at `B`
/// of the circle through the three, `t_B ~ u/|u|^2 + v/|v|^2` with `u = B - A`, `v = C - B`;
/// at the first and last seen knots it is the same circle's tangent there, `t_B` reflected
/// about the chord. With only two seen knots `length_mm(i, j)` of backbone apart, the
/// tangents are those of the circular arc of that length through both, bending in the x-y
/// plane when it can (the data cannot tell the plane). Coincident knots give no estimate.
pub(crate) fn tangents_from_positions(
    points: &[(usize, Vector3<f64>)],
    length_mm: impl Fn(usize, usize) -> f64,
) -> Vec<(usize, Vector3<f64>)> {
    let reflect = |t: Vector3<f64>, chord: Vector3<f64>| {
        let c = chord.normalize();
        c * (2.0 * t.dot(&c)) - t
    };
    let mut out = Vec::with_capacity(points.len());
    if points.len() < 2 {
        return out;
    }
    if points.len() == 2 {
        let chord = points[1].1 - points[0].1;
        if let Some(d) = chord.try_normalize(1e-12) {
            let half_angle = arc_half_angle(chord.norm() / length_mm(points[0].0, points[1].0));
            // The bending plane contains the chord and, when it can, the z axis's normal:
            // rotate about the part of z perpendicular to the chord (x when the chord is
            // along z).
            let perpendicular = |axis: Vector3<f64>| (axis - d * axis.dot(&d)).try_normalize(1e-9);
            let normal = perpendicular(Vector3::z())
                .or_else(|| perpendicular(Vector3::x()))
                .expect("a unit chord is not along both z and x");
            let turn = |angle: f64| {
                nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(normal), angle)
                    * d
            };
            out.push((points[0].0, turn(-half_angle)));
            out.push((points[1].0, turn(half_angle)));
        }
        return out;
    }
    let circle_tangent = |j: usize| -> Option<Vector3<f64>> {
        let u = points[j].1 - points[j - 1].1;
        let v = points[j + 1].1 - points[j].1;
        let (uu, vv) = (u.norm_squared(), v.norm_squared());
        if uu == 0.0 || vv == 0.0 {
            return None;
        }
        (u / uu + v / vv).try_normalize(1e-300)
    };
    let last = points.len() - 1;
    for j in 0..=last {
        let estimate = match j {
            0 => circle_tangent(1).map(|t| reflect(t, points[1].1 - points[0].1)),
            j if j == last => {
                circle_tangent(last - 1).map(|t| reflect(t, points[last].1 - points[last - 1].1))
            }
            j => circle_tangent(j),
        };
        if let Some(t) = estimate {
            out.push((points[j].0, t));
        }
    }
    out
}

/// The half angle `h` in `[0, pi]` of the circular arc whose chord is `ratio` times its
/// length: `sin(h) / h = ratio` (bisection; `ratio >= 1` gives 0).
pub(crate) fn arc_half_angle(ratio: f64) -> f64 {
    let ratio = ratio.clamp(0.0, 1.0);
    let (mut lo, mut hi) = (0.0f64, std::f64::consts::PI);
    for _ in 0..60 {
        let h = 0.5 * (lo + hi);
        if h.sin() / h > ratio {
            lo = h;
        } else {
            hi = h;
        }
    }
    0.5 * (lo + hi)
}

/// The best available direction estimate of each segment (see the module docs).
fn segment_directions(m: &Measurements, selection: Selection) -> Vec<Vector3<f64>> {
    let n = m.num_segments();
    let position = |k: usize| {
        if selection.positions {
            m.position_mm(k)
        } else {
            None
        }
    };
    let tangent = |k: usize| {
        if selection.tangents {
            m.tangent(k)
        } else {
            None
        }
    };
    let direction = |v: Vector3<f64>| v.try_normalize(1e-12);
    let mut estimates: Vec<Option<Vector3<f64>>> = (0..n)
        .map(|i| {
            let chord = match (position(i), position(i + 1)) {
                (Some(p), Some(q)) => direction(q - p),
                _ => None,
            };
            let mean_tangent = match (tangent(i), tangent(i + 1)) {
                (Some(t), Some(u)) => direction(t + u).or(Some(t)),
                (Some(t), None) | (None, Some(t)) => Some(t),
                (None, None) => None,
            };
            let gap_chord = || {
                let before = (0..=i).rev().find(|&k| position(k).is_some())?;
                let after = (i + 1..=n).find(|&k| position(k).is_some())?;
                direction(position(after)? - position(before)?)
            };
            chord.or(mean_tangent).or_else(gap_chord)
        })
        .collect();
    // Fill the segments with no evidence from their neighbours (tip side first, then base).
    for i in 1..n {
        if estimates[i].is_none() {
            estimates[i] = estimates[i - 1];
        }
    }
    for i in (0..n.saturating_sub(1)).rev() {
        if estimates[i].is_none() {
            estimates[i] = estimates[i + 1];
        }
    }
    estimates
        .into_iter()
        .map(|d| d.unwrap_or_else(Vector3::x))
        .collect()
}

/// The starting vector `x` (scaled units: lengths divided by `unit_mm`).
pub(crate) fn initial_guess(
    layout: Layout,
    m: &Measurements,
    unit_mm: f64,
    selection: Selection,
) -> Vec<f64> {
    let n = m.num_segments();
    let mode = layout.mode;
    let lengths: Vec<f64> = m.segment_lengths_mm().iter().map(|l| l / unit_mm).collect();
    let directions = segment_directions(m, selection);
    let mut middle: Vec<Pair> = Vec::with_capacity(n);
    for i in 0..n {
        let c = scaled_preimage(&directions[i], lengths[i]);
        middle.push(match middle.last() {
            Some(&previous) => aligned(mode, c, previous),
            None => c,
        });
    }
    let tangent = |k: usize| {
        if selection.tangents {
            m.tangent(k)
        } else {
            None
        }
    };
    let extrapolate = |inner: Pair, next: Option<Pair>| match next {
        Some(next) => (inner.0 * 2.0 - next.0, inner.1 * 2.0 - next.1),
        None => inner,
    };
    let end_pair = |knot: usize, inner: Pair, next: Option<Pair>, length: f64| match tangent(knot) {
        // (c_end + inner)/2 along the measured tangent with speed ~ the segment length.
        Some(t) => {
            let w = aligned(mode, scaled_preimage(&t, length), inner);
            (w.0 * 2.0 - inner.0, w.1 * 2.0 - inner.1)
        }
        None => extrapolate(inner, next),
    };
    let first = end_pair(0, middle[0], middle.get(1).copied(), lengths[0]);
    let last = end_pair(
        n,
        middle[n - 1],
        n.checked_sub(2).map(|i| middle[i]),
        lengths[n - 1],
    );
    let mut x = vec![0.0; layout.num_variables()];
    layout.set_coefficient(&mut x, 0, first.0, first.1);
    for (i, c) in middle.iter().enumerate() {
        layout.set_coefficient(&mut x, i + 1, c.0, c.1);
    }
    layout.set_coefficient(&mut x, n + 1, last.0, last.1);
    x
}

/// SplitMix64: a tiny deterministic generator for reproducible restarts.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        // Uniform in [-1, 1).
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// Further starts around `start` for when it does not lead to a solution (method note,
/// section 3.6: the constraints have several solution branches, and the smooth one may not
/// reach the data). First the sign branches of the two end coefficient pairs, which the
/// constraints leave freest (flipping `(a_0, b_0)` gives a knot speed near zero at the base),
/// then deterministic random perturbations of growing size. The order is fixed, so results
/// are reproducible.
pub(crate) fn alternative_starts(layout: Layout, start: &[f64], count: usize) -> Vec<Vec<f64>> {
    let block = layout.mode.block_size();
    let last = layout.num_coefficients() - 1;
    let flip = |x: &mut Vec<f64>, k: usize| {
        for v in &mut x[k * block..(k + 1) * block] {
            *v = -*v;
        }
    };
    let mut starts = Vec::with_capacity(count);
    for flips in [&[0][..], &[last], &[0, last]] {
        let mut x = start.to_vec();
        for &k in flips {
            flip(&mut x, k);
        }
        starts.push(x);
    }
    let rms = (start.iter().map(|v| v * v).sum::<f64>() / start.len() as f64).sqrt();
    let mut rng = SplitMix64(0x005E_ED0F_5AFE);
    let mut amplitude = 0.2 * rms;
    while starts.len() < count {
        starts.push(
            start
                .iter()
                .map(|v| v + amplitude * rng.next_unit())
                .collect(),
        );
        amplitude *= 1.5;
    }
    starts.truncate(count);
    starts
}
