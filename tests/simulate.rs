//! `simulate`: the pull simulation of a planned grasp from its report (the hand-calculation checks are the `sim`
//! module's unit tests).

use std::process::Command;

fn planned(dir: &std::path::Path) -> std::path::PathBuf {
    let report = dir.join("r.json");
    let o = Command::new(env!("CARGO_BIN_EXE_nozzle-grasp"))
        .args(["plan", "data/star13b-closeup.ply", "--gripper", "robotiq-2f85-sphere10", "--top", "2", "--json"])
        .arg(&report)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    report
}

#[test]
fn simulate_replays_the_pull_on_a_planned_grasp_and_says_hold_or_slip_by_its_exit_code() {
    let dir = tempfile::tempdir().unwrap();
    let report = planned(dir.path());
    let (csv, png, json) = (dir.path().join("s.csv"), dir.path().join("s.png"), dir.path().join("s.json"));
    let o = Command::new(env!("CARGO_BIN_EXE_nozzle-grasp"))
        .arg("simulate")
        .arg(&report)
        .args(["--grasp", "2", "--profile", "fast", "--csv"])
        .arg(&csv)
        .arg("--plot")
        .arg(&png)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let run = &v["runs"][0];
    let held = run["held"].as_bool().unwrap();
    assert_eq!(o.status.code(), Some(if held { 0 } else { 6 }), "{text}");
    assert_eq!((v["grasp"].as_u64(), v["mu"].as_f64(), v["grip_force_n"].as_f64()), (Some(2), Some(0.35), Some(150.0)));
    assert_eq!(run["profile"], "fast");
    assert!(text.contains("fast (1.0 m/s²): ") && text.contains("slip outer"), "{text}");
    // The slips are small on a held grasp and the series covers the 0.3 m pull (5.1 s at the fast profile).
    let d_max = run["d_max_m"].as_array().unwrap();
    assert!(d_max.iter().all(|d| d.as_f64().unwrap() >= 0.0));
    let rows: Vec<String> = std::fs::read_to_string(&csv).unwrap().lines().map(String::from).collect();
    assert!(rows[0].starts_with("profile,t_s,wrist_m,"));
    let last: Vec<f64> = rows.last().unwrap().split(',').skip(1).map(|x| x.parse().unwrap()).collect();
    assert!(last[0] > 5.0 && (last[1] - 0.3).abs() < 1e-6, "{last:?}");
    let img = image::open(&png).unwrap();
    assert_eq!((img.width(), img.height()), (900, 640));
}

#[test]
fn a_weak_grip_slips_and_exits_6_and_a_bad_report_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let report = planned(dir.path());
    // The same grasp with a 2 N grip and μ 0.05: 2 μ F = 0.2 N cannot accelerate 5.8 kg at 1 m/s².
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    v["grasps"][0]["pull"]["grip_force_n"] = 2.0.into();
    v["grasps"][0]["pull"]["mu"] = 0.05.into();
    let weak = dir.path().join("weak.json");
    std::fs::write(&weak, v.to_string()).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_nozzle-grasp"))
        .arg("simulate")
        .arg(&weak)
        .args(["--profile", "fast"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(6), "{text}");
    assert!(text.contains("SLIPS"), "{text}");
    // Not a report, or no such grasp: exit 2 with the file named.
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "{\"grasps\": 3}").unwrap();
    // A failure report (the plan found no rim) says so.
    let failed = dir.path().join("failed.json");
    let o = Command::new(env!("CARGO_BIN_EXE_nozzle-grasp"))
        .args(["plan", "data/star13b-cone-depth.png", "--target", "star48b", "--json"])
        .arg(&failed)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(4));
    for (file, rank, want) in [
        (&bad, "1", "not a plan report"),
        (&report, "9", "no grasp of rank 9"),
        (&failed, "1", "the plan gave no grasp (no rim of STAR-48B"),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_nozzle-grasp"))
            .arg("simulate")
            .arg(file)
            .args(["--grasp", rank])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(&file.display().to_string()) && err.contains(want), "{err}");
    }
}
