//! A tracked frame allocates nothing: the solver workspace, the problem and its scratch are
//! reused (speed issue: no heap allocation per solve once a workspace exists).

use phshape::benchmark::{estimate_only, rod, Sensors};
use phshape::{Status, Tracker};
use phshape_alloc_check::{allocations_in, is_installed, Counting};

#[global_allocator]
static ALLOCATOR: Counting = Counting;

#[test]
fn the_counter_sees_an_allocation() {
    assert!(is_installed());
    let (count, v) = allocations_in(|| vec![1.0f64; 100]);
    assert!(count == 1 && v.len() == 100);
}

#[test]
fn tracked_frames_allocate_nothing() {
    let options = estimate_only();
    let cases = [
        (3, Sensors::Vision),
        (3, Sensors::Imu),
        (3, Sensors::Fusion),
        (3, Sensors::P23),
        (25, Sensors::Vision),
        (25, Sensors::Imu),
        (25, Sensors::Fusion),
    ];
    for (n, sensors) in cases {
        let mut tracker = Tracker::new(&rod(n, sensors, 0.97).unwrap(), &options).unwrap();
        // The frames of a manipulator bending further, built before counting.
        let frames: Vec<_> = (0..6)
            .map(|i| rod(n, sensors, 0.975 + 0.005 * i as f64).unwrap())
            .collect();
        let mut knots = vec![nalgebra::Vector3::zeros(); n + 1];
        let mut converged = 0;
        for (i, frame) in frames.iter().enumerate() {
            let (count, iterations) = allocations_in(|| {
                let report = tracker.update(frame).unwrap();
                let iterations = report.iterations;
                tracker.knot_positions_mm(&mut knots);
                iterations
            });
            assert_eq!(
                count, 0,
                "N = {n}, {sensors}, frame {i}: {count} allocations in a tracked frame"
            );
            // Convergence is not the property here (a frame that stalls runs more of the
            // solver's paths, which must not allocate either), but the frame was solved.
            assert!(iterations > 0, "N = {n}, {sensors}, frame {i}: not solved");
            converged += usize::from(tracker.status() == Status::Converged);
        }
        assert!(
            converged >= frames.len() - 1,
            "N = {n}, {sensors}: {converged} converged"
        );
    }
}
