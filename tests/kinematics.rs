//! UR5/UR10 kinematics: FK(IK(pose)) = pose, the generating joints among the solutions, unreachable and singular
//! poses.

use std::f64::consts::{PI, TAU};

use nozzle_grasp::kinematics::{Robot, Singularity, Unreachable, pose_residual};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(TAU);
    d.min(TAU - d)
}

#[test]
fn fk_of_ik_reproduces_random_poses_for_both_robots() {
    for name in ["ur5", "ur10"] {
        let robot = Robot::load(name).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        let mut checked = 0;
        let mut max_residual = 0.0f64;
        while checked < 1000 {
            let q: [f64; 6] = std::array::from_fn(|_| rng.random_range(-PI..PI));
            // Skip configurations within 1e-3 of a singularity: there the residual bound is not the test's point.
            if q[4].sin().abs() < 1e-3 || q[2].sin().abs() < 1e-3 {
                continue;
            }
            let t = robot.fk(&q);
            let sols = robot.ik(&t, &[0.0; 6]).unwrap_or_else(|e| panic!("{name}: {q:?} unreachable: {e}"));
            assert!(!sols.is_empty() && sols.len() <= 8);
            for s in &sols {
                let r = pose_residual(&robot.fk(&s.joints), &t);
                assert!(r <= 2e-9, "{name}: residual {r} for {:?} (from {q:?})", s.joints);
                assert!((s.residual - r).abs() < 1e-12);
                max_residual = max_residual.max(r);
                assert!(s.manipulability.is_finite());
            }
            let found = sols.iter().any(|s| s.joints.iter().zip(&q).all(|(a, b)| angle_diff(*a, *b) < 1e-7));
            assert!(
                found,
                "{name}: generating joints {q:?} not among {:?}",
                sols.iter().map(|s| s.joints).collect::<Vec<_>>()
            );
            checked += 1;
        }
        eprintln!("{name}: max FK(IK) residual {max_residual:e} over {checked} poses");
    }
}

#[test]
fn generic_poses_have_eight_distinct_solutions() {
    let robot = Robot::load("ur5").unwrap();
    let q = [0.3, -1.2, 1.1, -0.7, 1.2, 0.4];
    let sols = robot.ik(&robot.fk(&q), &[0.0; 6]).unwrap();
    assert_eq!(sols.len(), 8);
    let mut branches: Vec<u8> = sols.iter().map(|s| s.branch).collect();
    branches.sort();
    branches.dedup();
    assert_eq!(branches.len(), 8);
}

#[test]
fn poses_beyond_reach_are_unreachable() {
    for name in ["ur5", "ur10"] {
        let robot = Robot::load(name).unwrap();
        let mut t = robot.fk(&[0.0, -1.0, 1.0, 0.0, 1.0, 0.0]);
        t[(0, 3)] = 3.0;
        t[(1, 3)] = 0.5;
        let e = robot.ik(&t, &[0.0; 6]).unwrap_err();
        assert!(matches!(e, Unreachable::OutOfReach | Unreachable::WristOrientation), "{name}: {e}");
        // Wrist centre on the base axis.
        let mut t = nalgebra::Matrix4::identity();
        t[(2, 3)] = 0.5;
        assert_eq!(robot.ik(&t, &[0.0; 6]).unwrap_err(), Unreachable::InsideShoulderCylinder);
    }
}

#[test]
fn exact_singular_poses_give_a_reason_not_nan() {
    let robot = Robot::load("ur5").unwrap();
    // Wrist singularity: θ5 = 0.
    let q = [0.2, -1.0, 1.2, 0.3, 0.0, 0.5];
    let sols = robot.ik(&robot.fk(&q), &q).unwrap();
    assert!(sols.iter().all(|s| s.joints.iter().all(|x| x.is_finite())));
    assert!(sols.iter().any(|s| s.singularity == Some(Singularity::Wrist)));
    for s in &sols {
        assert!(s.residual < 1e-9, "{:?}", s);
        if s.singularity == Some(Singularity::Wrist) {
            assert!(s.manipulability < 1e-9, "{s:?}");
        }
    }
    // Elbow singularity: θ3 = 0 (stretched).
    let q = [0.2, -1.0, 0.0, 0.3, 1.0, 0.5];
    let sols = robot.ik(&robot.fk(&q), &[0.0; 6]).unwrap();
    assert!(sols.iter().any(|s| s.singularity == Some(Singularity::Elbow)));
    assert!(sols.iter().all(|s| s.joints.iter().all(|x| x.is_finite()) && s.residual < 1e-6));
    // The Jacobian agrees with finite differences of FK.
    let q = [0.3, -1.2, 1.1, -0.7, 1.2, 0.4];
    let j = robot.jacobian(&q);
    let h = 1e-7;
    for i in 0..6 {
        let mut qp = q;
        qp[i] += h;
        let (a, b) = (robot.fk(&q), robot.fk(&qp));
        for r in 0..3 {
            let fd = (b[(r, 3)] - a[(r, 3)]) / h;
            assert!((fd - j[(r, i)]).abs() < 1e-5, "J[{r},{i}] {} vs {fd}", j[(r, i)]);
        }
    }
}

#[test]
fn joint_limits_filter_and_wrap_solutions() {
    let mut robot = Robot::load("ur5").unwrap();
    let q = [0.3, -1.2, 1.1, -0.7, 1.2, 0.4];
    let t = robot.fk(&q);
    // With ±360° every solution has a representative near the hint.
    let hint = [3.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let sols = robot.ik(&t, &hint).unwrap();
    assert!(sols.iter().all(|s| (s.joints[0] - 3.0).abs() <= PI + 1e-12));
    // Shoulder-lift limited to [-180°, 0]: only elbow-up-type solutions survive, all within limits.
    robot.joint_limits[1] = [-PI, 0.0];
    let sols = robot.ik(&t, &[0.0; 6]).unwrap();
    assert!(!sols.is_empty() && sols.len() < 8);
    assert!(sols.iter().all(|s| s.joints[1] <= 1e-12 && robot.joint_limit_margin(&s.joints) >= -1e-12));
}

#[test]
fn ik_command_answers_for_both_robots_and_exits_3_when_unreachable() {
    let bin = env!("CARGO_BIN_EXE_nozzle-grasp");
    for robot in ["ur5", "ur10"] {
        let o = std::process::Command::new(bin)
            .args([
                "ik",
                "--robot",
                robot,
                "--position",
                "0.4",
                "0.2",
                "0.3",
                "--quaternion",
                "1",
                "0",
                "0",
                "0",
                "--json",
            ])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let sols = v["solutions"].as_array().unwrap();
        assert_eq!(sols.len(), 8);
        for s in sols {
            assert_eq!(s["joints"].as_array().unwrap().len(), 6);
            assert!(s["residual"].as_f64().unwrap() < 1e-9);
            assert!(s["manipulability"].as_f64().unwrap() > 0.0);
        }
    }
    let o = std::process::Command::new(bin)
        .args(["ik", "--robot", "ur5", "--position", "3", "0", "0", "--quaternion", "0", "0", "0", "1"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unreachable"));
    // Camera frame through the testbed setup's extrinsics.
    let o = std::process::Command::new(bin)
        .args([
            "ik",
            "--setup",
            "testbed",
            "--frame",
            "camera",
            "--position",
            "0",
            "0",
            "0.05",
            "--quaternion",
            "0",
            "0",
            "0",
            "1",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
