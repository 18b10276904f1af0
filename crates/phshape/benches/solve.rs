//! `cargo bench -p phshape`: the reconstruction cases of `phshape::benchmark` (the same ones
//! `phshape bench` times without a harness), one thread, release build.
//!
//! - N = 3 with vision only, IMU only, fusion and the paper's P23, cold and warm started, the
//!   estimate alone and with the default sensor tests and posterior;
//! - the growth with N for vision only and IMU only;
//! - tracked frames (`Tracker::update`, warm, in place): divan's allocation count is zero;
//! - tracked noisy frames (1 mm, 2.5 degrees, a new draw every frame).

use divan::Bencher;
use phshape::benchmark::{estimate_only, noisy_frames, rod, Case, Sensors};
use phshape::study::noise::SensorNoise;
use phshape::{ReconstructOptions, Tracker};

/// Counts allocations per solve too (divan prints them beside the times).
#[global_allocator]
static ALLOC: divan::AllocProfiler = divan::AllocProfiler::system();

fn main() {
    divan::main();
}

const MIXES: [Sensors; 4] = [Sensors::Vision, Sensors::Imu, Sensors::Fusion, Sensors::P23];

fn bench_case(
    bencher: Bencher,
    n: usize,
    sensors: Sensors,
    warm: bool,
    options: ReconstructOptions,
) {
    let case = Case::new(n, sensors, warm, &options).expect("benchmark case");
    bencher.bench_local(|| case.solve(&options).expect("solves"));
}

#[divan::bench(args = MIXES)]
fn n3_cold(bencher: Bencher, sensors: Sensors) {
    bench_case(bencher, 3, sensors, false, estimate_only());
}

#[divan::bench(args = MIXES)]
fn n3_warm(bencher: Bencher, sensors: Sensors) {
    bench_case(bencher, 3, sensors, true, estimate_only());
}

#[divan::bench(args = MIXES)]
fn n3_warm_with_tests_and_posterior(bencher: Bencher, sensors: Sensors) {
    bench_case(bencher, 3, sensors, true, ReconstructOptions::default());
}

/// Segment counts of the growth benchmarks.
const SEGMENTS: [usize; 7] = [3, 6, 12, 25, 50, 100, 200];

/// Frames alternating between two bends of the rod, each a warm solve.
fn bench_tracking(bencher: Bencher, n: usize, sensors: Sensors) {
    let frames = [
        rod(n, sensors, 1.0).expect("frame"),
        rod(n, sensors, 0.99).expect("frame"),
    ];
    let mut tracker = Tracker::new(&frames[1], &estimate_only()).expect("tracker");
    let mut next = 0;
    bencher.bench_local(|| {
        next = 1 - next;
        tracker.update(&frames[next]).expect("tracks").iterations
    });
}

#[divan::bench(args = MIXES)]
fn n3_tracked(bencher: Bencher, sensors: Sensors) {
    bench_tracking(bencher, 3, sensors);
}

#[divan::bench(args = SEGMENTS, sample_count = 10)]
fn vision_tracked(bencher: Bencher, n: usize) {
    bench_tracking(bencher, n, Sensors::Vision);
}

#[divan::bench(args = SEGMENTS, sample_count = 10)]
fn imu_tracked(bencher: Bencher, n: usize) {
    bench_tracking(bencher, n, Sensors::Imu);
}

/// Noisy frames in sequence, each a warm solve from the last.
fn bench_noisy_tracking(bencher: Bencher, n: usize, sensors: Sensors) {
    let frames = noisy_frames(n, sensors, &SensorNoise::gaussian(1.0, 2.5)).expect("frames");
    let mut tracker = Tracker::new(&frames[0], &estimate_only()).expect("tracker");
    let mut next = 0;
    bencher.bench_local(|| {
        next = (next + 1) % frames.len();
        tracker.update(&frames[next]).expect("tracks").iterations
    });
}

#[divan::bench(args = [3, 12, 25], sample_count = 10)]
fn vision_tracked_noisy(bencher: Bencher, n: usize) {
    bench_noisy_tracking(bencher, n, Sensors::Vision);
}

#[divan::bench(args = [3, 12, 25], sample_count = 10)]
fn imu_tracked_noisy(bencher: Bencher, n: usize) {
    bench_noisy_tracking(bencher, n, Sensors::Imu);
}

#[divan::bench(args = SEGMENTS, sample_count = 10)]
fn vision_cold(bencher: Bencher, n: usize) {
    bench_case(bencher, n, Sensors::Vision, false, estimate_only());
}

#[divan::bench(args = SEGMENTS, sample_count = 10)]
fn imu_cold(bencher: Bencher, n: usize) {
    bench_case(bencher, n, Sensors::Imu, false, estimate_only());
}

#[divan::bench(args = SEGMENTS, sample_count = 10)]
fn imu_warm(bencher: Bencher, n: usize) {
    bench_case(bencher, n, Sensors::Imu, true, estimate_only());
}
