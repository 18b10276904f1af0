//! The `phshape` binary on small files: the JSON contract, streams with bad lines, errors
//! and exit codes.

mod common;

use serde_json::Value;
use std::io::Write;
use std::process::{Command, Output, Stdio};

fn data(name: &str) -> String {
    format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn phshape(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_phshape"))
        .args(args)
        .output()
        .expect("binary runs")
}

fn json_lines(output: &Output) -> Vec<Value> {
    String::from_utf8_lossy(&output.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("each output line is JSON"))
        .collect()
}

#[test]
fn reconstructs_a_pose_file_to_the_json_contract() {
    let out = phshape(&[
        "reconstruct",
        &data("planar_c_pos_stations.json"),
        "--samples",
        "11",
        "--tangents",
        "none",
        "--exact",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["name"], "planar_c_pos_stations");
    assert_eq!(v["status"], "converged");
    assert_eq!(v["message"], "");
    assert_eq!(v["segment_lengths"].as_array().unwrap().len(), 3);
    for key in ["arc_length", "position", "tangent"] {
        assert_eq!(v["knots"][key].as_array().unwrap().len(), 4, "knots.{key}");
    }
    let samples = v["samples"]["position"].as_array().unwrap();
    assert_eq!(samples.len(), 11);
    let s = v["samples"]["arc_length"].as_array().unwrap();
    assert!((s[10].as_f64().unwrap() - 525.0).abs() < 1e-8);
    for key in [
        "iterations",
        "max_constraint_residual",
        "cost",
        "solve_time_us",
    ] {
        assert!(v["report"][key].is_number(), "report.{key}");
    }
    assert!(v["report"]["max_constraint_residual"].as_f64().unwrap() < 1e-8);
    assert_eq!(v["report"]["estimator"], "exact");
    // Measured knots are met.
    let tip = &v["knots"]["position"][3];
    assert!((tip[0].as_f64().unwrap() - 468.328420648).abs() < 1e-7);
    // Sparse ground truth gives errors.
    let rms = v["errors"]["rms_mm"].as_f64().unwrap();
    assert!(rms > 0.0 && rms < 1.0, "rms {rms}");
    let pct = v["errors"]["rms_pct"].as_f64().unwrap();
    assert!((pct - 100.0 * rms / 525.0).abs() < 1e-12);
    assert!(v["errors"]["end_knot_mm"].as_f64().unwrap() < 1e-6);
}

#[test]
fn a_public_pose_reconstructs_from_every_sensor_mix() {
    let pose = common::elastica_dir().join("spatial_helix.json");
    for (positions, tangents) in [
        ("all", "none"),
        ("none", "all"),
        ("1,2", "all"),
        ("2,3", "all"),
    ] {
        let out = phshape(&[
            "reconstruct",
            pose.to_str().unwrap(),
            "--positions",
            positions,
            "--tangents",
            tangents,
        ]);
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(
            v["status"], "converged",
            "{positions}/{tangents}: {}",
            v["message"]
        );
        assert!(v["errors"]["rms_pct"].as_f64().unwrap() < 0.5);
    }
}

#[test]
fn a_stream_with_bad_lines_still_processes_the_others_in_order() {
    let out = phshape(&["reconstruct", &data("stream.jsonl"), "--samples", "5"]);
    assert_eq!(out.status.code(), Some(2), "bad input gives exit code 2");
    let lines = json_lines(&out);
    assert_eq!(lines.len(), 5);
    assert_eq!(lines[0]["name"], "first");
    assert_ne!(lines[0]["status"], "invalid_input");
    assert_eq!(lines[1]["status"], "invalid_input");
    let message = lines[1]["message"].as_str().unwrap();
    assert!(
        message.contains("line 2") && message.contains("EOF"),
        "{message}"
    );
    assert_eq!(lines[2]["status"], "invalid_input");
    assert!(
        lines[2]["message"]
            .as_str()
            .unwrap()
            .contains("segment 2: length -175"),
        "{}",
        lines[2]["message"]
    );
    assert_eq!(lines[3]["status"], "invalid_input");
    assert!(
        lines[3]["message"]
            .as_str()
            .unwrap()
            .contains("knots.tangent: 3 entries"),
        "{}",
        lines[3]["message"]
    );
    // Knot 2 unseen (null): P134 with every tangent.
    assert_eq!(lines[4]["name"], "last");
    assert_eq!(lines[4]["status"], "converged", "{}", lines[4]["message"]);
}

#[test]
fn reads_json_lines_from_stdin_and_writes_to_a_file() {
    let output =
        std::env::temp_dir().join(format!("phshape-cli-test-{}.jsonl", std::process::id()));
    let mut child = Command::new(env!("CARGO_BIN_EXE_phshape"))
        .args([
            "reconstruct",
            "-",
            "--samples",
            "3",
            "-o",
            output.to_str().unwrap(),
        ])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let pose = std::fs::read_to_string(data("planar_c_pos_stations.json")).unwrap();
    let one_line: Value = serde_json::from_str(&pose).unwrap();
    let mut stdin = child.stdin.take().unwrap();
    writeln!(stdin, "{one_line}").unwrap();
    writeln!(stdin).unwrap();
    writeln!(stdin, "{one_line}").unwrap();
    drop(stdin);
    let status = child.wait().unwrap();
    assert!(status.success());
    let written = std::fs::read_to_string(&output).unwrap();
    std::fs::remove_file(&output).ok();
    let lines: Vec<Value> = written
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2, "blank lines are skipped");
    assert_eq!(lines[0]["samples"]["position"].as_array().unwrap().len(), 3);
}

#[test]
fn an_unknown_knot_in_a_spec_is_invalid_input() {
    let out = phshape(&[
        "reconstruct",
        &data("planar_c_pos_stations.json"),
        "--positions",
        "1,7",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["status"], "invalid_input");
    assert!(
        v["message"]
            .as_str()
            .unwrap()
            .contains("--positions: knot 7 does not exist"),
        "{}",
        v["message"]
    );
}

#[test]
fn a_malformed_spec_or_missing_file_fails_with_a_message() {
    let out = phshape(&[
        "reconstruct",
        &data("planar_c_pos_stations.json"),
        "--tangents",
        "1,x",
    ]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "clap rejects bad arguments with 2"
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("'x' is not a knot number"));
    let out = phshape(&["reconstruct", "/nonexistent/pose.json"]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "a missing input file is bad input"
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("cannot read /nonexistent/pose.json"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"));
}

#[test]
fn the_default_estimate_is_noise_aware_and_takes_sigmas() {
    let pose = data("planar_c_pos_stations.json");
    let out = phshape(&[
        "reconstruct",
        &pose,
        "--sigma-position-mm",
        "2",
        "--sigma-tangent-deg",
        "1",
    ]);
    assert!(out.status.success());
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["status"], "converged");
    assert_eq!(v["report"]["estimator"], "noise_aware");
    // Lengths stay hard; exact data are met to well within the noise.
    assert!(v["report"]["max_constraint_residual"].as_f64().unwrap() < 1e-8);
    assert!(v["report"]["max_position_residual"].as_f64().unwrap() < 0.5);
    refused(
        &["reconstruct", &pose, "--sigma-position-mm=-1"],
        "--sigma-position-mm: -1 is not a positive number",
    );
    // A shape tolerance stops earlier but still meets the lengths; a negative one is refused.
    let out = phshape(&["reconstruct", &pose, "--shape-tolerance-mm", "0.01"]);
    assert!(out.status.success());
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["status"], "converged");
    assert!(v["report"]["max_constraint_residual"].as_f64().unwrap() < 1e-8);
    refused(
        &["reconstruct", &pose, "--shape-tolerance-mm=-1"],
        "--shape-tolerance-mm: -1 is not a length of 0 mm or more",
    );
}

/// The command exits with 2 and a JSON message containing `message`.
fn refused(args: &[&str], message: &str) {
    let out = phshape(args);
    assert_eq!(out.status.code(), Some(2), "{args:?}");
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let said = v["message"].as_str().unwrap();
    assert!(said.contains(message), "{args:?}: {said}");
}

#[test]
fn studies_write_tables_and_figures() {
    let out = std::env::temp_dir().join(format!("phshape-study-test-{}", std::process::id()));
    let pose = data("planar_c_pos_stations.json");
    let run = robustness_run(&pose, &out);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let run_stdout = run.stdout.clone();
    let report = String::from_utf8_lossy(&run.stdout);
    assert!(
        report.contains("Position robustness (Table I)")
            && report.contains("Tangent robustness (Table II)")
    );
    assert!(
        report.contains("| planar_c_pos_stations |") && report.contains("0/6 |"),
        "{report}"
    );
    let csv = std::fs::read_to_string(out.join("robustness.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        1 + 2 * 6,
        "a header and one row per sample and noise kind"
    );
    assert!(csv.lines().skip(1).all(|l| l.contains(",converged,")));
    for figure in [
        "planar_c_pos_stations_position_robustness.svg",
        "planar_c_pos_stations_tangent_robustness.svg",
    ] {
        let svg = std::fs::read_to_string(out.join(figure)).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.matches("<polyline").count() >= 8,
            "{figure}"
        );
    }
    let run = phshape(&["study", "occlusion", &pose, "--out", out.to_str().unwrap()]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let csv = std::fs::read_to_string(out.join("occlusion.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        1 + 13,
        "IMU only, vision only and the 11 marker subsets"
    );
    assert!(csv.contains(",P23,converged,"));
    assert!(out.join("planar_c_pos_stations_occlusion.svg").exists());
    // The same seed gives the same table.
    assert_eq!(robustness_run(&pose, &out).stdout, run_stdout);
    std::fs::remove_dir_all(&out).ok();
}

fn robustness_run(pose: &str, out: &std::path::Path) -> Output {
    let out = out.to_str().unwrap();
    phshape(&[
        "study",
        "robustness",
        pose,
        "--samples",
        "6",
        "--seed",
        "3",
        "--out",
        out,
    ])
}

#[test]
fn a_study_without_ground_truth_for_occlusion_says_so() {
    let pose: Value =
        serde_json::from_str(&std::fs::read_to_string(data("planar_c_pos_stations.json")).unwrap())
            .unwrap();
    let mut bare = pose.clone();
    bare.as_object_mut().unwrap().remove("stations");
    let path = std::env::temp_dir().join(format!("phshape-bare-{}.json", std::process::id()));
    std::fs::write(&path, bare.to_string()).unwrap();
    let run = phshape(&[
        "study",
        "occlusion",
        path.to_str().unwrap(),
        "--out",
        std::env::temp_dir()
            .join("phshape-bare-out")
            .to_str()
            .unwrap(),
    ]);
    std::fs::remove_file(&path).ok();
    assert_eq!(run.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&run.stderr).contains("needs ground truth"));
}

fn repo(path: &str) -> String {
    format!("{}/../../{path}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn a_robot_and_a_sensor_log_give_one_result_per_frame() {
    let out = phshape(&[
        "reconstruct",
        "--robot",
        &repo("examples/robot.toml"),
        &repo("examples/frames.csv"),
        "--samples",
        "5",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines = json_lines(&out);
    assert_eq!(lines.len(), 10);
    // Frame 1 is planar_c_pos with every sensor; frame 2 the same pose with knots 2 and 3
    // occluded and the tip IMU dropped. Both tips are where PyElastica put them.
    for (i, line) in lines.iter().take(2).enumerate() {
        assert_eq!(line["status"], "converged", "{line}");
        assert!((line["time"].as_f64().unwrap() - 0.02 * i as f64).abs() < 1e-12);
        let tip = &line["knots"]["position"][3];
        let error = ((tip[0].as_f64().unwrap() - 468.328421).powi(2)
            + (tip[1].as_f64().unwrap() - 208.29454).powi(2))
        .sqrt();
        assert!(error < 0.1, "frame {i}: tip off by {error} mm");
    }
    // The helix frames are spatial.
    assert!(lines[8]["knots"]["position"][3][2].as_f64().unwrap() < -70.0);
    let csv = phshape(&[
        "reconstruct",
        "--robot",
        &repo("examples/robot.toml"),
        &repo("examples/frames.csv"),
        "--samples",
        "5",
        "--format",
        "csv",
    ]);
    let text = String::from_utf8_lossy(&csv.stdout);
    assert_eq!(text.lines().next(), Some("time,arc_length,x,y,z"));
    assert_eq!(text.lines().count(), 1 + 10 * 5);
}

#[test]
fn bad_frames_are_named_and_the_run_goes_on() {
    let dir = std::env::temp_dir().join(format!("phshape-frames-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let frames = std::fs::read_to_string(repo("examples/frames.csv")).unwrap();
    let mut lines: Vec<&str> = frames.lines().take(3).collect();
    lines.insert(2, "0.01,0,0,0,0.5,0.5,0.5,0.5,oops");
    let path = dir.join("frames.csv");
    std::fs::write(&path, lines.join("\n")).unwrap();
    let out = phshape(&[
        "reconstruct",
        "--robot",
        &repo("examples/robot.toml"),
        path.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let results = json_lines(&out);
    assert_eq!(results.len(), 3);
    assert_eq!(results[0]["status"], "converged");
    assert_eq!(results[1]["status"], "invalid_input");
    assert!(
        results[1]["message"]
            .as_str()
            .unwrap()
            .contains("line 3: 9 cells, but the header has 29 columns"),
        "{}",
        results[1]["message"]
    );
    assert_eq!(results[2]["status"], "converged");
    // A robot file with a typo stops the run with exit code 2 and names the key.
    let robot = std::fs::read_to_string(repo("examples/robot.toml"))
        .unwrap()
        .replacen("marker = true", "markers = true", 1);
    let bad_robot = dir.join("robot.toml");
    std::fs::write(&bad_robot, robot).unwrap();
    let out = phshape(&[
        "reconstruct",
        "--robot",
        bad_robot.to_str().unwrap(),
        path.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("robot.toml") && stderr.contains("markers") && !stderr.contains("panicked"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn malformed_poses_get_one_line_naming_what_was_wrong() {
    let pose: Value =
        serde_json::from_str(&std::fs::read_to_string(data("planar_c_pos_stations.json")).unwrap())
            .unwrap();
    let mut wrong_type = pose.clone();
    wrong_type["segment_lengths"] = Value::String("long".into());
    let mut wrong_vector = pose.clone();
    wrong_vector["knots"]["tangent"][2] = serde_json::json!([1.0]);
    let mut zero_tangent = pose.clone();
    zero_tangent["knots"]["tangent"][1] = serde_json::json!([0.0, 0.0, 0.0]);
    let cases = [
        (
            wrong_type.to_string(),
            "invalid type: string \"long\", expected a sequence",
        ),
        (
            wrong_vector.to_string(),
            "knots.tangent[2] (knot 3): expected [x, y, z] or [x, y], found 1 numbers",
        ),
        (
            zero_tangent.to_string(),
            "knot 2: tangent [0.0, 0.0, 0.0] has no direction",
        ),
        (
            pose.to_string().replace("175.0", "1e999"),
            "number out of range",
        ),
    ];
    let stream: String = cases.iter().map(|(line, _)| format!("{line}\n")).collect();
    let path = std::env::temp_dir().join(format!("phshape-malformed-{}.jsonl", std::process::id()));
    std::fs::write(&path, stream).unwrap();
    let out = phshape(&["reconstruct", path.to_str().unwrap()]);
    std::fs::remove_file(&path).ok();
    assert_eq!(out.status.code(), Some(2));
    let lines = json_lines(&out);
    assert_eq!(lines.len(), cases.len());
    for (i, (line, (_, expected))) in lines.iter().zip(&cases).enumerate() {
        let message = line["message"].as_str().unwrap();
        assert_eq!(line["status"], "invalid_input");
        assert!(
            message.contains(&format!("line {}", i + 1)) && message.contains(expected),
            "{message}"
        );
    }
}

#[test]
fn the_demo_runs_offline_and_draws_its_figure() {
    for figure in ["demo.png", "demo.svg"] {
        let path = std::env::temp_dir().join(format!("phshape-{}-{figure}", std::process::id()));
        let out = phshape(&["demo", "--plot", path.to_str().unwrap()]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let table = String::from_utf8_lossy(&out.stdout);
        assert_eq!(
            table
                .lines()
                .filter(|l| l.starts_with("| planar_") || l.starts_with("| spatial_"))
                .count(),
            5
        );
        assert!(!table.contains("not_converged") && !table.contains("invalid"));
        let bytes = std::fs::read(&path).unwrap();
        assert!(bytes.len() > 10_000, "{figure}: {} bytes", bytes.len());
        std::fs::remove_file(&path).ok();
    }
}

#[test]
fn a_single_pose_can_be_plotted_and_written_as_csv() {
    let dir = std::env::temp_dir().join(format!("phshape-plot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let figure = dir.join("shape.png");
    let out = phshape(&[
        "reconstruct",
        &data("planar_c_pos_stations.json"),
        "--format",
        "csv",
        "--samples",
        "7",
        "--plot",
        figure.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(text.lines().next(), Some("arc_length,x,y,z"));
    assert_eq!(rows.len(), 7);
    assert!((rows[6][0] - 525.0).abs() < 1e-8 && (rows[6][1] - 468.33).abs() < 0.1);
    assert!(std::fs::metadata(&figure).unwrap().len() > 10_000);
    let bad = phshape(&[
        "reconstruct",
        &data("stream.jsonl"),
        "--plot",
        figure.to_str().unwrap(),
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--plot draws one pose"));
    std::fs::remove_dir_all(&dir).ok();
}

/// Every number of `actual` within `tolerance` of `golden`, recursively; other values equal.
fn assert_close(golden: &Value, actual: &Value, tolerance: f64, path: &str) {
    match (golden, actual) {
        (Value::Number(g), Value::Number(a)) => {
            let (g, a) = (g.as_f64().unwrap(), a.as_f64().unwrap());
            assert!(
                (g - a).abs() <= tolerance * g.abs().max(1.0),
                "{path}: {a} vs golden {g}"
            );
        }
        (Value::Array(g), Value::Array(a)) => {
            assert_eq!(g.len(), a.len(), "{path}: length");
            for (i, (g, a)) in g.iter().zip(a).enumerate() {
                assert_close(g, a, tolerance, &format!("{path}[{i}]"));
            }
        }
        (Value::Object(g), Value::Object(a)) => {
            for (key, g) in g {
                assert_close(
                    g,
                    a.get(key).unwrap_or(&Value::Null),
                    tolerance,
                    &format!("{path}.{key}"),
                );
            }
        }
        _ => assert_eq!(golden, actual, "{path}"),
    }
}

#[test]
fn the_exact_reconstruction_matches_its_golden_output() {
    let out = phshape(&[
        "reconstruct",
        "--exact",
        "--samples",
        "11",
        &data("planar_c_pos_stations.json"),
    ]);
    let actual: Value = serde_json::from_slice(&out.stdout).unwrap();
    let golden: Value = serde_json::from_str(
        &std::fs::read_to_string(data("planar_c_pos_stations.exact.golden.json")).unwrap(),
    )
    .unwrap();
    // Compared numerically, without the timing and the iteration count: the solver stops at
    // an optimality tolerance of 1e-9 (scaled units), which leaves the shape free to ~1e-6 mm
    // along flat directions, so a different path to the same solution (roundoff across
    // machines, or a change of step, as the Newton-step acceptance of the speed issue moved
    // the tip by 1.4e-6 mm) stays within 1e-5.
    // The case is over-determined (13 equations, 10 unknowns: reported infeasible), so the
    // solve stops at a stationary point of the violation, and the energy varies along its
    // flat directions: a change of the step (the banded solver's dogleg) moved it by 3e-5
    // relative while the shape moved by 5e-7 mm. It is compared at 1e-4.
    let cost = |v: &Value| v["report"]["cost"].as_f64().unwrap();
    let (golden_cost, actual_cost) = (cost(&golden), cost(&actual));
    assert!(
        (golden_cost - actual_cost).abs() <= 1e-4 * golden_cost,
        "cost {actual_cost} vs golden {golden_cost}"
    );
    let strip = |mut v: Value| {
        let report = v["report"].as_object_mut().unwrap();
        report.remove("solve_time_us");
        report.remove("iterations");
        report.remove("cost");
        v
    };
    assert_close(&strip(golden), &strip(actual), 1e-5, "");
}

/// A pose line of a circular arc of `radius` (525 mm, three segments), with the markers and
/// IMUs in `drop` missing.
fn arc_pose(radius: f64, drop: &[usize], name: &str) -> String {
    let s = [0.0, 175.0, 350.0, 525.0];
    let position: Vec<Value> = s
        .iter()
        .enumerate()
        .map(|(k, s)| {
            if drop.contains(&k) && k > 0 {
                Value::Null
            } else {
                serde_json::json!([
                    radius * (s / radius).sin(),
                    radius * (1.0 - (s / radius).cos()),
                    0.0
                ])
            }
        })
        .collect();
    let tangent: Vec<Value> = s
        .iter()
        .enumerate()
        .map(|(k, s)| {
            if drop.contains(&(k + 10)) {
                Value::Null
            } else {
                serde_json::json!([(s / radius).cos(), (s / radius).sin(), 0.0])
            }
        })
        .collect();
    serde_json::json!({"name": name, "segment_lengths": [175.0, 175.0, 175.0], "knots": {"position": position, "tangent": tangent}}).to_string()
}

#[test]
fn tracking_a_moving_arm_through_dropouts_and_garbage() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(4);
    let mut input = String::new();
    let mut good_names = Vec::new();
    for frame in 0..60 {
        if frame % 17 == 5 {
            input.push_str("{\"garbage\": \n");
        }
        // 20 % of the sensors drop out (markers 1-3 as 1..=3, IMUs as 10..=13).
        let drop: Vec<usize> = (1..=3)
            .chain(10..=13)
            .filter(|_| rng.gen_bool(0.2))
            .collect();
        let name = format!("f{frame}");
        input.push_str(&arc_pose(350.0 + 5.0 * frame as f64, &drop, &name));
        input.push('\n');
        good_names.push(name);
    }
    let mut child = Command::new(env!("CARGO_BIN_EXE_phshape"))
        .args(["track", "-", "--samples", "21"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "garbage lines make the exit code 2"
    );
    let lines = json_lines(&out);
    let names: Vec<&str> = lines.iter().map(|l| l["name"].as_str().unwrap()).collect();
    assert_eq!(names, good_names, "every good frame, in order");
    assert!(lines.iter().all(|l| l["status"] == "converged"));
    // No branch flips: consecutive frames move the backbone by little.
    for pair in lines.windows(2) {
        let (a, b) = (
            &pair[0]["samples"]["position"],
            &pair[1]["samples"]["position"],
        );
        let jump = (0..21)
            .map(|i| {
                (0..3)
                    .map(|c| (a[i][c].as_f64().unwrap() - b[i][c].as_f64().unwrap()).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .fold(0.0, f64::max);
        assert!(
            jump < 15.0,
            "{} -> {}: {jump} mm",
            pair[0]["name"],
            pair[1]["name"]
        );
    }
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("line 6: invalid pose JSON"), "{stderr}");
    let summary = stderr.lines().last().unwrap();
    assert!(
        summary.contains("64 frames:")
            && summary.contains("4 bad")
            && summary.contains("latency p50"),
        "{summary}"
    );
}

#[test]
fn tracking_answers_each_frame_before_the_next_arrives() {
    use std::io::BufRead;
    let mut child = Command::new(env!("CARGO_BIN_EXE_phshape"))
        .args(["track", "--samples", "5"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let mut stdout = std::io::BufReader::new(child.stdout.take().unwrap());
    for frame in 0..5 {
        writeln!(
            stdin,
            "{}",
            arc_pose(400.0 + frame as f64, &[], &format!("live{frame}"))
        )
        .unwrap();
        stdin.flush().unwrap();
        // The answer arrives while stdin is still open.
        let mut line = String::new();
        stdout.read_line(&mut line).unwrap();
        let v: Value = serde_json::from_str(&line).unwrap();
        assert_eq!(v["name"], format!("live{frame}"));
    }
    drop(stdin);
    assert!(child.wait().unwrap().success());
}

#[test]
fn calibration_from_markers_recovers_the_imu_frames() {
    // examples/frames.csv holds exact PyElastica material frames: the true camera frame is the
    // identity and every mounting axis is +z. Start from a wrong guess.
    let dir = std::env::temp_dir().join(format!("phshape-calibrate-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let guess = std::fs::read_to_string(repo("examples/robot.toml"))
        .unwrap()
        .replace(
            "camera_from_earth_wxyz = [1.0, 0.0, 0.0, 0.0]",
            "camera_from_earth_wxyz = [0.9961947, 0.0, 0.0871557, 0.0]",
        )
        .replace("axis = [0.0, 0.0, 1.0]", "axis = [0.1, 0.0, 1.0]");
    let robot = dir.join("guess.toml");
    std::fs::write(&robot, guess).unwrap();
    let calibrated = dir.join("calibrated.toml");
    let out = phshape(&[
        "calibrate",
        "--robot",
        robot.to_str().unwrap(),
        &repo("examples/frames.csv"),
        "-o",
        calibrated.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("RMS residual deg"));
    let robot = phshape_cli::robot::Robot::load(&calibrated).unwrap();
    let rotation_deg = robot.camera_from_earth().angle().to_degrees();
    assert!(rotation_deg < 0.2, "camera frame off by {rotation_deg} deg");
    for knot in &robot.knots {
        let axis = nalgebra::Vector3::from(knot.imu.as_ref().unwrap().axis);
        let error = axis.angle(&nalgebra::Vector3::z()).to_degrees();
        // The true tangents come from marker-only reconstructions (0.18-0.52 deg off at the
        // knots; 0.27-0.43 without the twist prior, the same mean).
        assert!(error < 0.6, "axis {axis:?} off by {error} deg");
    }
    // The calibrated file reconstructs the log.
    let run = phshape(&[
        "reconstruct",
        "--robot",
        calibrated.to_str().unwrap(),
        &repo("examples/frames.csv"),
        "--samples",
        "3",
    ]);
    assert!(run.status.success());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_json_carries_uncertainty_sensor_tests_and_estimated_lengths() {
    let pose = data("planar_c_pos_stations.json");
    let out = phshape(&["reconstruct", &pose, "--samples", "5"]);
    assert!(out.status.success());
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let knot_std = v["knots"]["std_mm"].as_array().unwrap();
    assert_eq!(knot_std.len(), 4);
    // The base is the anchor; every other knot is uncertain, within the sigmas' reach.
    assert!(knot_std[0].as_array().unwrap().iter().all(|s| s == 0.0));
    for std in &knot_std[1..] {
        let norm = std
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s.as_f64().unwrap().powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(norm > 1e-3 && norm < 5.0, "knot std {std}");
    }
    assert_eq!(v["samples"]["std_mm"].as_array().unwrap().len(), 5);
    let sensors = v["report"]["sensors"].as_array().unwrap();
    // Three markers past the anchor and four IMUs, each tested.
    assert_eq!(sensors.len(), 7, "{sensors:?}");
    for s in sensors {
        let p = s["p_value"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&p), "{s}");
        assert_eq!(s["outlier"], false, "exact data raise no alarm: {s}");
    }
    assert_eq!(v["report"]["outliers"].as_array().unwrap().len(), 0);
    assert!(v["report"].get("estimated_segment_lengths").is_none());

    let out = phshape(&["reconstruct", &pose, "--extensible", "--reject-outliers"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let lengths = v["report"]["estimated_segment_lengths"].as_array().unwrap();
    assert_eq!(lengths.len(), 3);
    for l in lengths {
        assert!((l.as_f64().unwrap() - 175.0).abs() < 1.0, "{l}");
    }
    assert_eq!(
        v["report"]["segment_length_std_mm"]
            .as_array()
            .unwrap()
            .len(),
        3
    );

    // The estimate alone: the same shape, without the posterior and the tests.
    let fast = phshape(&["reconstruct", &pose, "--samples", "5", "--no-uncertainty"]);
    assert!(fast.status.success());
    let f: Value = serde_json::from_slice(&fast.stdout).unwrap();
    assert!(f["knots"].get("std_mm").is_none() && f["samples"].get("std_mm").is_none());
    assert_eq!(f["report"]["sensors"].as_array().unwrap().len(), 0);
    let base = phshape(&["reconstruct", &pose, "--samples", "5"]);
    let b: Value = serde_json::from_slice(&base.stdout).unwrap();
    assert_close(
        &b["samples"]["position"],
        &f["samples"]["position"],
        1e-9,
        "samples.position",
    );

    let out = phshape(&["reconstruct", &pose, "--sigma-length-mm", "0"]);
    assert_eq!(out.status.code(), Some(2));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(
        v["message"].as_str().unwrap().contains("--sigma-length-mm"),
        "{v}"
    );
}

#[test]
fn bench_prints_the_tables_and_the_growth_exponent() {
    let out = phshape(&["bench", "--budget-ms", "1", "--segments", "3,6"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    for case in [
        "vision, cold, estimate",
        "IMU, warm, with tests and posterior",
        "P23 + IMUs, warm, estimate",
        "N = 6, warm",
    ] {
        assert!(
            text.contains(&format!("| {case} |")),
            "{case} missing:\n{text}"
        );
    }
    assert!(!text.contains("not converged"), "{text}");
    // Cold and warm for both estimate tables, and the default options' table.
    assert_eq!(text.matches("Time ~ N^").count(), 5, "{text}");
    assert!(
        text.contains("## Growth with N: vision, cold, with tests and posterior"),
        "{text}"
    );
    assert!(
        text.contains("## Robustness study throughput") && text.contains("| IMU |"),
        "{text}"
    );
    let bad = phshape(&["bench", "--segments", "0"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--segments"));
}
