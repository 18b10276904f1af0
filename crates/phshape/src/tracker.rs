//! Frame-to-frame reconstruction for control loops: one problem, one solver workspace and
//! the last solution, kept across frames, so that a frame costs a warm-started solve and no
//! heap allocation.
//!
//! [`reconstruct_from`](crate::reconstruct_from) rebuilds the problem for every frame (its
//! forms, the solver's buffers, the spline it returns, the sensor tests). A sensor layout
//! that stays the same from frame to frame (the same seen markers and IMUs, the usual case
//! on a running robot) needs none of that: [`Tracker::update`] writes the new marker
//! positions and IMU directions into the problem in place and solves from the last shape.
//! A marker that drops out changes the problem's shape: the update then says so
//! ([`Error::FrameMismatch`]) and the caller builds a new tracker (or falls back to
//! `reconstruct_from` for that frame).
//!
//! The tracker runs the noise-aware estimate without sensor tests and posterior (those
//! allocate and cost more than the solve; run [`crate::reconstruct`] on the frames that need
//! them). Its model is spatial unless [`ModeChoice::Planar`] is asked for, since a first
//! planar frame says nothing about the next ones.

use crate::layout::{Layout, Mode};
use crate::problem::{Formulation, ReconstructionProblem, Selection};
use crate::reconstruct::{warm_start, Estimator, ModeChoice, ReconstructOptions, Status};
use crate::solver::{SolverOptions, SolverReport, Termination};
use crate::{reconstruct, Error, Measurements, PhSpline};
use nalgebra::Vector3;

/// Relative tolerance of the planar check (as in [`crate::reconstruct`]).
const PLANAR_RELATIVE_TOLERANCE: f64 = 1e-9;

/// A noise-aware reconstruction kept across frames of one sensor layout.
pub struct Tracker {
    /// The problem (markers lifted when there are several) and the solver's workspace.
    problem: Formulation,
    options: SolverOptions,
    x: Vec<f64>,
    layout: Layout,
    unit_mm: f64,
    base_mm: Vector3<f64>,
    lengths_mm: Vec<f64>,
    markers: Vec<usize>,
    tangents: Vec<usize>,
    report: SolverReport,
}

impl Tracker {
    /// A tracker for frames with the sensors of `first`, started from the full
    /// reconstruction of `first` (which allocates, once).
    ///
    /// `Err` for input that cannot be posed (see [`Error`]), for the exact estimator
    /// ([`Error::TrackerNeedsNoiseAware`]), or when `first` cannot be reconstructed.
    pub fn new(first: &Measurements, options: &ReconstructOptions) -> Result<Self, Error> {
        let Estimator::NoiseAware(noise) = options.estimator else {
            return Err(Error::TrackerNeedsNoiseAware);
        };
        let mode = match options.mode {
            ModeChoice::Planar => ModeChoice::Planar,
            ModeChoice::Auto | ModeChoice::Spatial => ModeChoice::Spatial,
        };
        let start_options = ReconstructOptions {
            mode,
            outliers: crate::OutlierPolicy::Ignore,
            uncertainty: false,
            ..options.clone()
        };
        let start = reconstruct(first, &start_options)?;
        let layout = Layout {
            mode: start.report.mode,
            num_segments: first.num_segments(),
        };
        let unit_mm = first.total_length_mm() / first.num_segments() as f64;
        let markers: Vec<usize> = first.seen_knots().collect();
        let tangents: Vec<usize> = first.tangent_knots().collect();
        let selection = Selection {
            positions: markers.iter().any(|&k| k > 0),
            tangents: !tangents.is_empty(),
        };
        let problem = Formulation::new(ReconstructionProblem::map(
            layout, first, unit_mm, selection, &noise,
        ));
        let x = warm_start(layout, &start.spline, unit_mm)
            .expect("the start is a finite solution of this layout");
        let mut tracker = Self {
            problem,
            options: SolverOptions {
                shape_tolerance: options.shape_tolerance_mm / unit_mm,
                warm_start: true,
                ..options.solver.clone()
            },
            x,
            layout,
            unit_mm,
            base_mm: first.base_position_mm(),
            lengths_mm: first.segment_lengths_mm().to_vec(),
            markers,
            tangents,
            report: SolverReport {
                termination: match start.report.status {
                    Status::Converged => Termination::Converged,
                    _ => Termination::IterationLimit,
                },
                iterations: start.report.iterations,
                objective: f64::NAN,
                max_constraint_violation: f64::NAN,
                worst_constraint: None,
                optimality_residual: f64::NAN,
            },
        };
        // One solve of the first frame from its own solution, and one evaluation of the knot
        // positions, size every lazy buffer, so that no update allocates.
        tracker.update(first)?;
        let mut knots = vec![Vector3::zeros(); layout.num_segments + 1];
        tracker.knot_positions_mm(&mut knots);
        Ok(tracker)
    }

    /// Reconstructs `frame`, warm-started from the last shape, without allocating.
    ///
    /// `frame` must have the tracker's segment lengths, seen markers and measured tangents
    /// ([`Error::FrameMismatch`] otherwise), and lie in the plane for a planar tracker. A
    /// solve that does not converge keeps its last iterate and says so in the report
    /// ([`Tracker::status`]); the next frame starts from it.
    pub fn update(&mut self, frame: &Measurements) -> Result<&SolverReport, Error> {
        if frame.segment_lengths_mm() != self.lengths_mm.as_slice() {
            return Err(Error::FrameMismatch {
                what: "segment lengths",
            });
        }
        if !frame.seen_knots().eq(self.markers.iter().copied()) {
            return Err(Error::FrameMismatch {
                what: "seen markers",
            });
        }
        if !frame.tangent_knots().eq(self.tangents.iter().copied()) {
            return Err(Error::FrameMismatch {
                what: "measured tangents",
            });
        }
        if self.layout.mode == Mode::Planar {
            let tolerance_mm = PLANAR_RELATIVE_TOLERANCE * frame.total_length_mm();
            if let Some(err) = frame.first_out_of_plane(tolerance_mm) {
                return Err(err);
            }
        }
        self.problem.retarget(frame, self.unit_mm);
        self.base_mm = frame.base_position_mm();
        self.report = self.problem.solve(&self.x, &self.options);
        let solution = self.problem.solution();
        if solution.iter().all(|v| v.is_finite()) {
            self.x.copy_from_slice(solution);
        }
        Ok(&self.report)
    }

    /// How the last update ended: [`Status::Converged`] or [`Status::NotConverged`] (the
    /// noise-aware estimate has no infeasible outcome).
    pub fn status(&self) -> Status {
        match self.report.termination {
            Termination::Converged => Status::Converged,
            _ => Status::NotConverged,
        }
    }

    /// The solver's report of the last update.
    pub fn report(&self) -> &SolverReport {
        &self.report
    }

    /// The last update's iterations, when [`crate::solver::SolverOptions::record_history`] is set in
    /// the tracker's options (empty otherwise).
    pub fn history(&self) -> &[crate::solver::IterationRecord] {
        self.problem.history()
    }

    /// The model of the tracked backbone.
    pub fn mode(&self) -> Mode {
        self.layout.mode
    }

    /// The current knot positions, mm, into `out` (`N + 1` entries), without allocating.
    ///
    /// # Panics
    /// If `out` has not `N + 1` entries.
    pub fn knot_positions_mm(&self, out: &mut [Vector3<f64>]) {
        assert_eq!(
            out.len(),
            self.layout.num_segments + 1,
            "one entry per knot"
        );
        self.problem.coefficient_problem().knot_positions_mm(
            &self.x,
            self.unit_mm,
            self.base_mm,
            out,
        );
    }

    /// The current backbone as a spline (allocates: for output, not for the control loop).
    pub fn spline(&self) -> PhSpline {
        let (a, b) = self.layout.coefficients(&self.x, self.unit_mm.sqrt());
        PhSpline::from_coefficients(a, b, self.base_mm)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::benchmark::{rod, Sensors};
    use crate::solver::IterationRecord;
    use crate::NoiseModel;

    /// The estimate without the twist prior ([`NoiseModel::twist_weight`] 0): the solver
    /// mechanisms that the soft twist of the coefficient pairs exercised (a chord predicted
    /// from Newton constants that agree, the warm chord's pause, a composite chord off the
    /// new rows) are tested on that problem, which shows them on the benchmark's frames.
    fn untwisted() -> ReconstructOptions {
        ReconstructOptions {
            estimator: Estimator::NoiseAware(NoiseModel {
                twist_weight: 0.0,
                ..NoiseModel::default()
            }),
            ..crate::benchmark::estimate_only()
        }
    }

    #[test]
    fn tracking_matches_a_fresh_reconstruction_of_each_frame() {
        // N = 6 with markers: the lifted form.
        let cases = [Sensors::Vision, Sensors::Imu, Sensors::Fusion, Sensors::P23]
            .map(|s| (3, s))
            .into_iter()
            .chain([(6, Sensors::Vision), (6, Sensors::Fusion)]);
        for (n, sensors) in cases {
            let options = crate::benchmark::estimate_only();
            let mut tracker = Tracker::new(&rod(n, sensors, 0.98).unwrap(), &options).unwrap();
            let mut knots = vec![Vector3::zeros(); n + 1];
            for bend in [0.99, 1.0, 1.01] {
                let frame = rod(n, sensors, bend).unwrap();
                let report = tracker.update(&frame).unwrap();
                assert_eq!(report.termination, Termination::Converged, "{sensors:?}");
                tracker.knot_positions_mm(&mut knots);
                let spatial = ReconstructOptions {
                    mode: ModeChoice::Spatial,
                    ..options.clone()
                };
                let fresh = reconstruct(&frame, &spatial).unwrap().spline;
                for (k, p) in knots.iter().enumerate() {
                    let error = (p - fresh.knot_position_mm(k)).norm();
                    assert!(error < 1e-6, "{sensors:?} bend {bend} knot {k}: {error} mm");
                    assert!((p - tracker.spline().knot_position_mm(k)).norm() < 1e-9);
                }
            }
        }
    }

    /// The first model of a tracked frame leaves out the markers' residual curvature
    /// (`Problem::start_lagrangian_hessian`): exact N = 3 frames with markers then converge
    /// in four iterations (five with the start's residuals).
    #[test]
    fn tracked_frames_with_markers_converge_in_four_iterations() {
        for sensors in [Sensors::Vision, Sensors::Fusion] {
            let options = crate::benchmark::estimate_only();
            let mut tracker = Tracker::new(&rod(3, sensors, 0.99).unwrap(), &options).unwrap();
            for bend in [1.0, 0.99, 1.0] {
                let report = tracker.update(&rod(3, sensors, bend).unwrap()).unwrap();
                assert_eq!(report.termination, Termination::Converged, "{sensors:?}");
                assert!(report.iterations <= 4, "{sensors:?}: {report:?}");
            }
        }
    }

    /// The last step of an exact N = 3 tracked frame with markers reuses the previous
    /// iterate's Hessian and factorization (`SolverOptions::chord_steps`): the frame takes
    /// as many iterations as with Newton steps alone, meets the tolerances and ends at the
    /// same knots. A fusion frame's chord, when its Newton constants agree, is predicted to
    /// leave 1.4 times the tolerances and meets them (`CHORD_PREDICTION`); from the other
    /// bend they differ by 3.5 times and no chord is tried. At N = 25, where Newton's
    /// constant grows along a solve, chord steps cost no iteration either (a chord
    /// predicted from the last two Newton steps alone, without their constants' agreement,
    /// made one frame in two take a fifth).
    #[test]
    fn chord_steps_end_tracked_frames_where_newton_steps_do() {
        // The chord steps of each frame (`None`: not checked), and whether some frame must
        // take one.
        // (Each frame's first step is the warm chord besides, see
        // `warm_chords_start_tracked_frames`.)
        let cases = [
            (3, Sensors::Vision, Some(1..=2), true),
            (3, Sensors::P23, Some(1..=2), true),
            (3, Sensors::Fusion, Some(1..=2), true),
            (25, Sensors::Vision, None, false),
            (25, Sensors::Fusion, None, false),
        ];
        for (n, sensors, expected_chords, some_chord) in cases {
            let mut chord = untwisted();
            chord.solver.record_history = true;
            let mut newton = chord.clone();
            newton.solver.chord_steps = false;
            let mut total = 0;
            track_side_by_side(n, sensors, [&chord, &newton], |trackers, iterations| {
                let chords = |t: &Tracker| t.history().iter().filter(|h| h.chord).count();
                total += chords(&trackers[0]);
                if let Some(expected) = &expected_chords {
                    let history = trackers[0].history();
                    assert!(
                        expected.contains(&chords(&trackers[0])),
                        "{sensors:?}: {history:?}"
                    );
                    assert!(history.iter().all(|h| h.accepted), "{history:?}");
                }
                assert_eq!(chords(&trackers[1]), 0);
                assert!(
                    iterations[0] <= iterations[1],
                    "N = {n} {sensors:?}: {iterations:?}"
                );
            });
            assert!(
                !some_chord || total > 0,
                "N = {n} {sensors:?}: no chord step"
            );
        }
    }

    /// A tracked frame's first step is a chord step of the last frame's factorization
    /// (`WARM_CHORD_CONTRACTION` in `solver/trust_region.rs`): with markers it sets off the
    /// solve at least as well as a first Newton step (exact frames at N = 3 and 25 take no
    /// more iterations than with chord steps off, and a fifth to a third fewer
    /// factorizations). Without the twist prior, IMUs alone at N = 100 and 200 change the
    /// Hessian's soft directions (the pairs' phase ramp) with the data: the chord's next step
    /// is half as long as it or longer (N = 100), or a later step grows again (N = 200), and
    /// the next eight frames go without it. With the prior the chord holds on every frame.
    #[test]
    fn warm_chords_start_tracked_frames() {
        let is_chord = |t: &Tracker| t.history()[0].chord;
        for (n, sensors) in [
            (3, Sensors::Vision),
            (3, Sensors::Fusion),
            (25, Sensors::Vision),
        ] {
            let mut options = crate::benchmark::estimate_only();
            options.solver.record_history = true;
            let mut newton = options.clone();
            newton.solver.chord_steps = false;
            let mut factorizations = [0; 2];
            let mut frame = 0;
            track_side_by_side(n, sensors, [&options, &newton], |trackers, iterations| {
                // (The tracker's construction solves the first frame from its own solution
                // without a factorization: the first update has no warm chord.)
                frame += 1;
                assert!(frame == 1 || is_chord(&trackers[0]), "N = {n} {sensors:?}");
                assert!(
                    iterations[0] <= iterations[1],
                    "N = {n} {sensors:?}: {iterations:?}"
                );
                for (count, tracker) in factorizations.iter_mut().zip(trackers) {
                    *count += tracker.history().iter().filter(|h| !h.chord).count();
                }
            });
            assert!(
                5 * factorizations[0] <= 4 * factorizations[1],
                "N = {n} {sensors:?}: {factorizations:?}"
            );
        }
        let mut untwisted = untwisted();
        untwisted.solver.record_history = true;
        let mut options = crate::benchmark::estimate_only();
        options.solver.record_history = true;
        for (n, options) in [
            (100, &untwisted),
            (200, &untwisted),
            (100, &options),
            (200, &options),
        ] {
            let twisted = options.estimator == crate::benchmark::estimate_only().estimator;
            let mut tracker = Tracker::new(&rod(n, Sensors::Imu, 0.99).unwrap(), options).unwrap();
            let (mut chords, mut iterations) = (Vec::new(), 0);
            for k in 0..11 {
                let bend = if k % 2 == 0 { 1.0 } else { 0.99 };
                let report = tracker
                    .update(&rod(n, Sensors::Imu, bend).unwrap())
                    .unwrap();
                assert_eq!(report.termination, Termination::Converged);
                iterations += report.iterations;
                chords.push(is_chord(&tracker));
            }
            // (The first update has no factorization to start from.)
            let mut expected = [twisted; 11];
            expected[0] = false;
            (expected[1], expected[10]) = (true, true);
            assert_eq!(chords, expected, "N = {n}, twist prior {twisted}");
            // Three Newton iterations a frame, and two more for each failed chord at most.
            assert!(iterations <= 3 * 11 + 4, "N = {n}: {iterations}");
        }
    }

    /// Tracks the exact frames of bends 1, 0.99 and 1 (from 0.99) with two option sets:
    /// on every frame both converge with the lengths met and end at the same knots (within
    /// 1e-8 mm), and `check` sees the trackers and their iterations.
    fn track_side_by_side(
        n: usize,
        sensors: Sensors,
        options: [&ReconstructOptions; 2],
        mut check: impl FnMut(&[Tracker; 2], [usize; 2]),
    ) {
        let first = rod(n, sensors, 0.99).unwrap();
        let mut trackers = options.map(|o| Tracker::new(&first, o).unwrap());
        let mut knots = [vec![Vector3::zeros(); n + 1], vec![Vector3::zeros(); n + 1]];
        for bend in [1.0, 0.99, 1.0] {
            let frame = rod(n, sensors, bend).unwrap();
            let mut iterations = [0; 2];
            for (k, tracker) in trackers.iter_mut().enumerate() {
                let report = tracker.update(&frame).unwrap();
                assert_eq!(report.termination, Termination::Converged, "{sensors:?}");
                assert!(report.max_constraint_violation <= 1e-12, "{report:?}");
                iterations[k] = report.iterations;
                tracker.knot_positions_mm(&mut knots[k]);
            }
            check(&trackers, iterations);
            for (p, q) in knots[0].iter().zip(&knots[1]) {
                assert!(
                    (p - q).norm() < 1e-8,
                    "N = {n} {sensors:?}: {p} against {q}"
                );
            }
        }
    }

    /// Exact tracked frames take the full-space Newton step wherever the composite step was
    /// the full Newton step (`SolverOptions::full_space_steps`): every step but the warm
    /// chord, the last chord where its full-space form would leave the new rows too far
    /// off, and at N = 25 some warm starts' first; as many iterations as the composite
    /// steps alone (but for a frame that ends at the tolerances' edge), the same knots.
    #[test]
    fn full_space_steps_are_the_composite_newton_steps() {
        for n in [3, 25] {
            for sensors in [Sensors::Vision, Sensors::Imu, Sensors::Fusion, Sensors::P23] {
                let mut full = crate::benchmark::estimate_only();
                full.solver.record_history = true;
                let mut composite = full.clone();
                composite.solver.full_space_steps = false;
                track_side_by_side(n, sensors, [&full, &composite], |trackers, iterations| {
                    let history = trackers[0].history();
                    // Every step after the first is full-space. The first is the warm chord
                    // (composite: its full-space form would not meet the new rows), or
                    // where that paused, full-space at N = 3 (at N = 25 a warm start's
                    // first model, without the constraints' curvature, may have a
                    // direction of negative curvature on the null space: the composite
                    // step's check along its own direction passes it, the inertia does not).
                    let full_space = |h: &IterationRecord| h.accepted && h.full_space;
                    let first = &history[0];
                    assert!(
                        (first.chord && first.accepted) || n > 3 || full_space(first),
                        "N = {n} {sensors:?}: {history:?}"
                    );
                    let last = history.len() - 1;
                    assert!(
                        history[1..]
                            .iter()
                            .enumerate()
                            .all(|(k, h)| full_space(h) || (k + 1 == last && h.chord)),
                        "N = {n} {sensors:?}: {history:?}"
                    );
                    assert!(trackers[1].history().iter().all(|h| !h.full_space));
                    // (At most one more: at N = 25 one frame's last Newton step leaves the
                    // residuals at the tolerances' edge in one of the two, a chord then
                    // ends it.)
                    assert!(
                        iterations[0].abs_diff(iterations[1]) <= 1,
                        "N = {n} {sensors:?}: {iterations:?}"
                    );
                });
            }
        }
    }

    /// A cold N = 25 vision solve's chord step (the lifted markers' links are strongly
    /// curved): the full-space chord step from the old factorization would leave the new
    /// rows a linearized violation above a tenth of the tolerance, so the composite chord
    /// step, projected onto the new rows, is taken, and the solve ends in as many
    /// iterations as with composite steps alone.
    #[test]
    fn a_chord_step_off_the_new_constraints_is_the_composite_one() {
        let mut options = untwisted();
        options.solver.record_history = true;
        let mut composite = options.clone();
        composite.solver.full_space_steps = false;
        let case = crate::benchmark::Case::new(25, Sensors::Vision, false, &options).unwrap();
        let [full, composite] = [&options, &composite].map(|o| case.solve(o).unwrap().report);
        assert_eq!(full.status, Status::Converged);
        let chords: Vec<_> = full.history.iter().filter(|h| h.chord).collect();
        assert_eq!(chords.len(), 1, "{:?}", full.history);
        assert!(
            !chords[0].full_space && chords[0].accepted,
            "{:?}",
            chords[0]
        );
        assert_eq!(full.iterations, composite.iterations);
    }

    /// Two passes over the benchmark's noisy N = 3 frames: every frame converges. (One
    /// vision frame of the second pass converged with the trust region at the floor of
    /// floating point, and every frame after it stalled at once when a warm start took
    /// that radius over.) No IMU frame takes more than six iterations (they take 3-5): one
    /// that started from a radius its predecessor's last step had cut, for a ratio at the
    /// noise of the merit's last digits, took ten (frame 39 of the second pass, stop 21).
    /// No P23 frame takes more than eight (they take 4-7): one whose predecessor rejected
    /// a step below roundoff, and handed over the radius that rejection cut, took nine
    /// (frame 108, stop 22).
    #[test]
    fn noisy_tracking_converges_on_every_frame_of_repeated_passes() {
        let noise = crate::study::noise::SensorNoise::gaussian(1.0, 2.5);
        for sensors in [Sensors::Vision, Sensors::Imu, Sensors::Fusion, Sensors::P23] {
            let frames = crate::benchmark::noisy_frames(3, sensors, &noise).unwrap();
            let options = crate::benchmark::estimate_only();
            let mut tracker = Tracker::new(&frames[0], &options).unwrap();
            for (i, frame) in frames.iter().chain(&frames).enumerate() {
                let report = tracker.update(frame).unwrap();
                assert_eq!(
                    report.termination,
                    Termination::Converged,
                    "{sensors:?} frame {i}: {report:?}"
                );
                let most = match sensors {
                    Sensors::Imu => 6,
                    Sensors::P23 => 8,
                    _ => usize::MAX,
                };
                assert!(
                    report.iterations <= most,
                    "{sensors:?} frame {i}: {report:?}"
                );
            }
        }
    }

    /// Noisy frames: a shape tolerance of 0.01 mm takes fewer iterations, every frame still
    /// converged with the lengths met, the knots near the fully converged ones.
    #[test]
    fn a_shape_tolerance_stops_earlier_near_the_converged_shape() {
        let noise = crate::study::noise::SensorNoise::gaussian(1.0, 2.5);
        for sensors in [Sensors::Imu, Sensors::Vision] {
            let frames = crate::benchmark::noisy_frames(12, sensors, &noise).unwrap();
            let strict = crate::benchmark::estimate_only();
            let loose = ReconstructOptions {
                shape_tolerance_mm: 0.01,
                ..strict.clone()
            };
            let mut trackers = [&strict, &loose].map(|o| Tracker::new(&frames[0], o).unwrap());
            let mut iterations = [0, 0];
            let mut knots = [vec![Vector3::zeros(); 13], vec![Vector3::zeros(); 13]];
            let mut worst = 0.0f64;
            for frame in &frames[1..] {
                for (k, tracker) in trackers.iter_mut().enumerate() {
                    let report = tracker.update(frame).unwrap();
                    assert_eq!(report.termination, Termination::Converged, "{sensors:?}");
                    assert!(report.max_constraint_violation <= 1e-12, "{report:?}");
                    iterations[k] += report.iterations;
                    tracker.knot_positions_mm(&mut knots[k]);
                }
                for (p, q) in knots[0].iter().zip(&knots[1]) {
                    worst = worst.max((p - q).norm());
                }
            }
            assert!(iterations[1] < iterations[0], "{sensors:?}: {iterations:?}");
            assert!(
                worst < 0.2,
                "{sensors:?}: {worst} mm from the converged knots"
            );
        }
    }

    #[test]
    fn a_frame_with_other_sensors_is_refused() {
        let options = crate::benchmark::estimate_only();
        let mut tracker = Tracker::new(&rod(3, Sensors::Fusion, 1.0).unwrap(), &options).unwrap();
        let occluded = rod(3, Sensors::Fusion, 1.0)
            .unwrap()
            .without_position(2)
            .unwrap();
        assert_eq!(
            tracker.update(&occluded).unwrap_err(),
            Error::FrameMismatch {
                what: "seen markers"
            }
        );
        let longer = Measurements::new(vec![200.0; 3]).unwrap();
        assert!(tracker.update(&longer).is_err());
        let exact = ReconstructOptions {
            estimator: Estimator::Exact,
            ..options
        };
        assert_eq!(
            Tracker::new(&rod(3, Sensors::Fusion, 1.0).unwrap(), &exact).err(),
            Some(Error::TrackerNeedsNoiseAware)
        );
    }
}
