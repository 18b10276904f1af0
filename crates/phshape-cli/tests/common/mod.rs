//! Where the public PyElastica ground truth lives: `../shared/data/elastica` beside the
//! repository (as on CI), or `PHSHAPE_ELASTICA_DIR`.

#![allow(dead_code)]

use std::path::PathBuf;

/// The folder of the public elastica poses; panics with instructions when it is missing.
pub fn elastica_dir() -> PathBuf {
    let dir = std::env::var_os("PHSHAPE_ELASTICA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/elastica")
        });
    assert!(
        dir.join("planar_c_pos.json").exists(),
        "ground-truth poses not found in {}: put shared/ beside the repository or set PHSHAPE_ELASTICA_DIR",
        dir.display()
    );
    dir
}

/// Every public pose file, sorted by name.
pub fn elastica_poses() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(elastica_dir())
        .expect("readable elastica folder")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    files.sort();
    files
}

/// Every public pose, parsed.
pub fn elastica_pose_files() -> Vec<phshape_cli::pose::PoseFile> {
    elastica_poses()
        .iter()
        .map(|path| {
            phshape_cli::pose::PoseFile::parse(&std::fs::read_to_string(path).unwrap()).unwrap()
        })
        .collect()
}

/// RMS distance by arc length between `spline` and the pose's ground-truth centerline, mm.
pub fn rms_mm(pose: &phshape_cli::pose::PoseFile, spline: &phshape::PhSpline) -> f64 {
    let truth = pose.ground_truth().unwrap().unwrap();
    let total: f64 = pose.segment_lengths.iter().sum();
    phshape::shape_errors(
        spline,
        &truth,
        phshape_cli::pose::interpolate(&truth, total),
    )
    .unwrap()
    .rms_mm
}
