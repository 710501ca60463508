//! The command line: `score` (pinch flags and contacts files), `sweep`, errors and exit codes.

use std::io::Write;
use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nozzle-grasp")).args(args).output().expect("binary runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn json(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("not JSON ({e}): {}", stdout(o)))
}

fn temp_file(text: &str) -> tempfile::NamedTempFile {
    let mut f = tempfile::Builder::new().suffix(".json").tempfile().unwrap();
    f.write_all(text.as_bytes()).unwrap();
    f
}

/// The §6 pinch at t = 0, ψ = 0, with given stiffness, as a contacts file.
fn pinch_contacts_json(extra_first: &str) -> String {
    format!(
        r#"{{
  "reference_point": [0, 0, 0],
  "target": {{ "mass": 19.7, "com": [0.0, -0.52, -0.19],
              "inertia": [[1.94, 0, 0], [0, 1.04, 0], [0, 0, 1.94]] }},
  "gravity": [0, 0, 0],
  "contacts": [
    {{ "position": [0, 0, 0], "object_normal": [0, 0, 1], "object_direction": [1, 0, 0],
      "object_curvatures": [25.0, 0.0], "finger_curvatures": [100.0, 100.0], "psi": 0.0,
      "normal_force": 180.0 {extra_first},
      "stiffness": {{ "normal": 2.5e7, "tangential": 2.0e7, "torsional": 2.5 }} }},
    {{ "position": [0, 0, 0], "object_normal": [0, 0, -1], "object_direction": [1, 0, 0],
      "object_curvatures": [-25.0, 0.0], "finger_curvatures": [100.0, 100.0],
      "normal_force": 180.0, "finger_material": "aluminium", "object_material": {{"youngs_modulus": 7e10, "poisson_ratio": 0.33}},
      "stiffness": {{ "normal": 2.5e7, "tangential": 2.0e7, "torsional": 2.5 }} }}
  ]
}}"#
    )
}

#[test]
fn score_json_prints_the_nominal_star24c_pinch() {
    let o = run(&["score", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    let eig: Vec<f64> = v["eigenvalues"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert_eq!(eig.len(), 6);
    assert!(eig.windows(2).all(|w| w[0] <= w[1]));
    assert_eq!(v["lambda_min"].as_f64().unwrap(), eig[0]);
    assert_eq!(v["class"], "stable");
    assert!(v["softest_mode_hz"].as_f64().unwrap() > 0.0);
    assert_eq!(v["stiffness_matrix"].as_array().unwrap().len(), 6);
    assert_eq!(v["mass_matrix"][0].as_array().unwrap().len(), 6);
    assert_eq!(v["net_wrench"].as_array().unwrap().len(), 6);
    assert!(v["asymmetry"].as_f64().unwrap() < 1e-12);
    assert_eq!(v["input"]["target"], "STAR-24C");
    for c in v["contacts"].as_array().unwrap() {
        for k in ["k_n", "k_t", "k_theta", "contact_radius"] {
            assert!(c[k].as_f64().unwrap() > 0.0, "{k}");
        }
    }
    // The human summary names the result.
    let o = run(&["score"]);
    assert!(stdout(&o).contains("lambda_min") && stdout(&o).contains("stable"));
}

#[test]
fn score_contacts_agrees_with_the_closed_form() {
    let f = temp_file(&pinch_contacts_json(""));
    let o = run(&["score", "--contacts", f.path().to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    let k = |i: usize, j: usize| v["stiffness_matrix"][i][j].as_f64().unwrap();
    let (f_n, rf, r, kt, kn, kth) = (180.0, 0.01, 0.04, 2.0e7, 2.5e7, 2.5);
    let kf = 1.0 / rf;
    let expect = [
        ((0, 0), 2.0 * kt - f_n / (rf + r) + f_n / (r - rf)),
        ((1, 1), 2.0 * kt),
        ((2, 2), 2.0 * kn),
        ((3, 3), 2.0 * f_n * rf),
        ((4, 4), f_n * rf * r / (rf + r) + f_n * rf * r / (r - rf)),
        ((5, 5), 2.0 * kth),
        ((0, 4), f_n * (kf / (kf + 1.0 / r) - kf / (kf - 1.0 / r))),
    ];
    for ((i, j), e) in expect {
        assert!((k(i, j) - e).abs() < 1e-9 * e.abs(), "K[{i},{j}] {} vs {e}", k(i, j));
    }
    assert_eq!(v["contacts"][0]["stiffness_source"], "given");
}

#[test]
fn malformed_contacts_files_name_the_field_and_exit_2() {
    let cases: Vec<(String, &str)> = vec![
        (pinch_contacts_json("").replace(r#""normal_force": 180.0 ,"#, ""), "normal_force"),
        (pinch_contacts_json(r#", "tangential_force": "x""#), "contacts[0].tangential_force"),
        (pinch_contacts_json(r#", "colour": 1"#), "colour"),
        (
            pinch_contacts_json("").replacen(
                r#""object_direction": [1, 0, 0]"#,
                r#""object_direction": [0, 0.2, 1]"#,
                1,
            ),
            "contacts[0].object_direction",
        ),
        (
            pinch_contacts_json("").replacen(r#""normal_force": 180.0"#, r#""normal_force": -5"#, 1),
            "contacts[0].normal_force",
        ),
        (
            pinch_contacts_json("").replace(r#""finger_material": "aluminium""#, r#""finger_material": "cheese""#),
            "contacts[1].finger_material",
        ),
        (pinch_contacts_json("").replace(r#""mass": 19.7"#, r#""mass": 0"#), "target"),
        ("{ not json".to_string(), "line 1"),
    ];
    for (text, needle) in cases {
        let f = temp_file(&text);
        let o = run(&["score", "--contacts", f.path().to_str().unwrap()]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{needle}: {err}");
        assert!(err.contains(needle), "expected '{needle}' in: {err}");
        assert!(err.contains(f.path().file_name().unwrap().to_str().unwrap()), "file not named: {err}");
        assert!(!err.contains("panicked"));
    }
    let o = run(&["score", "--contacts", "/nonexistent/grasp.json"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/nonexistent/grasp.json"));
}

#[test]
fn invalid_contacts_are_reported_with_their_reason() {
    // Finger radius larger than the inner wall radius: a two-point contact.
    let o = run(&["score", "--finger-radius", "0.05"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("contact 1") && stderr(&o).contains("two points"), "{}", stderr(&o));
    // Planar pads need a stiffness, then score through the line-contact limit and say so.
    let o = run(&["score", "--finger-radius", "planar"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("planar"), "{}", stderr(&o));
    let o = run(&["score", "--finger-radius", "planar", "--stiffness", "2.5e7", "2e7", "2.5", "--wall", "0"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("marginal") && stdout(&o).contains("line-contact limit"), "{}", stdout(&o));
    let o = run(&["score", "--target", "nonesuch"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("star24c"));
}

#[test]
fn unbalanced_grasp_is_flagged_not_symmetrised() {
    let text = pinch_contacts_json("").replacen(r#""normal_force": 180.0"#, r#""normal_force": 150.0"#, 1);
    let f = temp_file(&text);
    let o = run(&["score", "--contacts", f.path().to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    assert_eq!(v["balanced"], false);
    assert!((v["net_wrench"][2].as_f64().unwrap() - 30.0).abs() < 1e-9);
    let k = |i: usize, j: usize| v["stiffness_matrix"][i][j].as_f64().unwrap();
    assert!(((k(0, 4) - k(4, 0)).abs() - 30.0).abs() < 1e-9);
    let o = run(&["score", "--contacts", f.path().to_str().unwrap()]);
    assert!(stdout(&o).contains("NOT balanced"));
}

#[test]
fn sweep_prints_every_parameter_and_writes_csv() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("sweep.csv");
    let o = run(&["sweep", "--csv", csv.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    for p in ["force", "finger-radius", "nozzle-radius", "psi", "mass"] {
        assert!(out.contains(p), "{p} missing");
    }
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<&str> = text.lines().collect();
    assert!(rows[0].starts_with("parameter,value,unit"));
    // Force rows rise monotonically (claim 1).
    let forces: Vec<f64> = rows
        .iter()
        .filter(|r| r.starts_with("force,"))
        .map(|r| r.split(',').nth(4).unwrap().parse().unwrap())
        .collect();
    assert!(forces.len() >= 5 && forces.windows(2).all(|w| w[1] > w[0]), "{forces:?}");
    // The invalid finger radius (beyond the inner wall) is a row with a reason, not a number.
    assert!(rows.iter().any(|r| r.starts_with("finger-radius,0.045") && r.contains("two points")));
    let o = run(&["sweep", "--parameter", "psi", "--values", "-20,0,20", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    let l: Vec<f64> = v.as_array().unwrap().iter().map(|r| r["lambda_min"].as_f64().unwrap()).collect();
    assert_eq!(l.len(), 3);
    assert!((l[0] - l[1]).abs() < 1e-8 * l[1] && (l[2] - l[1]).abs() < 1e-8 * l[1]);
}
