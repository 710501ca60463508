//! The planner end to end on synthetic D435 frames with ground truth (issue 6's accuracy targets), on a frame
//! with no nozzle, and through the `plan` command.

use crate::util;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use nozzle_grasp::cloud::PointCloud;
use nozzle_grasp::eval::grasp_error;
use nozzle_grasp::grasp::{CollisionParams, Obstacles};
use nozzle_grasp::gripper::Gripper;
use nozzle_grasp::models::{self, NozzleProfile};
use nozzle_grasp::plan::{NoGraspReason, PlanConfig, PlanError, plan};
use nozzle_grasp::segment::Rim;
use nozzle_grasp::synth::{self, Background, SensorModel, SynthParams};

#[test]
fn top_grasp_meets_the_accuracy_targets_on_every_kind_of_scene() {
    let mut n = 0;
    let mut closing = Vec::new();
    for (i, (name, bell, closeup, bg, tilt, gripper)) in [
        ("star13b", false, false, Background::None, 10.0, "robotiq-2f85"),
        ("star13b", true, true, Background::Lab, 35.0, "robotiq-2f85-sphere10"),
        ("star24c", false, false, Background::Lab, 30.0, "robotiq-2f85"),
        ("star24c", true, true, Background::Wall, 40.0, "onrobot-rg2"),
        ("star48b", false, true, Background::Lab, 25.0, "robotiq-2f85-sphere12"),
        ("star48b", true, false, Background::None, 15.0, "robotiq-2f85"),
    ]
    .into_iter()
    .enumerate()
    {
        let mut t = models::target(name).unwrap();
        if bell {
            t = t.with_profile(NozzleProfile::Bell).unwrap();
        }
        let distance = if closeup { 0.4 } else { 3.0 * t.nozzle.exit_radius + 0.2 };
        let scene = synth::render(&SynthParams {
            target: t.clone(),
            distance,
            tilt: f64::to_radians(tilt),
            tilt_azimuth: 0.7 + i as f64,
            closeup,
            background: bg,
            resolution: (848, 480),
            seed: 200 + i as u64,
            sensor: SensorModel::default(),
            flaws: Default::default(),
        });
        let g = Gripper::load(gripper).unwrap();
        let cfg = PlanConfig::new(t.clone(), g.clone());
        let label = format!("{name} bell={bell} closeup={closeup} {bg:?} {gripper}");
        let p = plan(&scene.cloud(), &cfg).unwrap_or_else(|e| panic!("{label}: {e}"));
        let top = &p.grasps[0];
        let truth_pose =
            Isometry3::from_parts(Translation3::from(scene.translation), UnitQuaternion::from_matrix(&scene.rotation));
        let tcp = top.pose.isometry();
        let e = grasp_error(&tcp, &t, &truth_pose);
        eprintln!(
            "{label}: closing {:.2}°, TCP to wall {:.2} mm, ψ {:.0}°",
            e.closing_deg,
            e.tcp_to_wall * 1e3,
            top.psi.to_degrees()
        );
        assert!(e.closing_deg < 5.0, "{label}: closing direction {:.2}° off", e.closing_deg);
        assert!(e.tcp_to_wall < 0.003, "{label}: TCP {:.2} mm from the wall", e.tcp_to_wall * 1e3);
        let [lo, hi] = cfg.candidates.psi_range;
        assert!(top.psi >= lo - 1e-12 && top.psi <= hi + 1e-12);
        assert!(top.stability.lambda_min > 0.0 && top.score > 0.0 && top.score <= 1.0);
        // Collision-free against the noise-free scene, with the nozzle model at the true rim.
        let clean = PointCloud::from_positions(
            scene.clean.iter().filter(|p| p[2].is_finite()).map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]).collect(),
        );
        let true_rim = Rim::known(
            scene.truth.rim.center,
            scene.truth.rim.axis,
            scene.truth.rim.inner_radius,
            t.nozzle.wall_thickness,
        );
        let params = CollisionParams { pregrasp_offset: cfg.collision.pregrasp_offset, ..Default::default() };
        let obs = Obstacles::new(&clean, &true_rim, &t, &g, &[], params);
        let hit = obs.check_pose(&tcp, top.opening_width, &g, t.nozzle.wall_thickness);
        assert!(hit.is_none(), "{label}: {}", hit.unwrap());
        // Alternatives are distinct and ranked.
        for w in p.grasps.windows(2) {
            assert!(w[0].score >= w[1].score - 1e-6 && w[0].cluster != w[1].cluster);
        }
        closing.push(e.closing_deg);
        n += 1;
    }
    assert_eq!(n, 6);
}

#[test]
fn a_frame_without_a_nozzle_gives_no_grasp_and_says_why() {
    // A wall at 1.5 m and a floor: no circular edge.
    let (w, h) = (424usize, 240usize);
    let intr = synth::d435_intrinsics(w, h);
    let mut pos = Vec::with_capacity(w * h);
    for v in 0..h {
        for u in 0..w {
            let d = nalgebra::Vector3::new((u as f64 - intr.cx) / intr.fx, (v as f64 - intr.cy) / intr.fy, 1.0);
            let mut t = 1.5 / d.z;
            if d.y > 0.0 {
                t = t.min(0.5 / d.y);
            }
            let p = d * t;
            pos.push([p.x as f32, p.y as f32, p.z as f32]);
        }
    }
    let cloud = PointCloud { positions: pos, organized: Some((w, h)), intrinsics: Some(intr), ..Default::default() };
    let cfg = PlanConfig::new(models::target("star24c").unwrap(), Gripper::load("robotiq-2f85").unwrap());
    let e = plan(&cloud, &cfg).unwrap_err();
    assert!(matches!(e, PlanError::NoRim(_)), "{e}");
    assert!(e.to_string().starts_with("no rim: "), "{e}");
}

#[test]
fn plan_is_deterministic_and_a_gripper_too_small_for_the_wall_gives_no_grasp() {
    let cloud = nozzle_grasp::cloud::io::read(std::path::Path::new("data/star13b-cone-depth.png"), None).unwrap();
    let t = models::target("star13b").unwrap();
    let cfg = PlanConfig::new(t.clone(), Gripper::load("robotiq-2f85-sphere10").unwrap());
    let a = plan(&cloud, &cfg).unwrap();
    let b = plan(&cloud, &cfg).unwrap();
    assert_eq!(a.grasps, b.grasps);
    assert_eq!(a.rim, b.rim);
    let text = include_str!("../models/grippers/robotiq-2f85.toml").replace("stroke = 0.085", "stroke = 0.003");
    let tiny = Gripper::from_toml(&text, std::path::Path::new("tiny.toml")).unwrap();
    let e = plan(&cloud, &PlanConfig::new(t, tiny)).unwrap_err();
    assert!(e.to_string().contains("no candidates"), "{e}");
    let PlanError::NoGrasp { reason, .. } = &e else { panic!("{e}") };
    assert!(matches!(reason, NoGraspReason::NoCandidates { stroke_m, .. } if *stroke_m == 0.003), "{reason:?}");
    assert_eq!(reason.stage(), "candidates");
}

#[test]
fn plan_command_prints_a_summary_writes_the_design_json_and_uses_distinct_exit_codes() {
    let bin = env!("CARGO_BIN_EXE_nozzle-grasp");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.json");
    let o = std::process::Command::new(bin)
        .args(["plan", "data/star24c-lab-depth.png", "--setup", "testbed", "--top", "3", "--json"])
        .arg(&out)
        .output()
        .unwrap();
    // The testbed's nominal extrinsics put this frame's nozzle (0.75 m from the camera) beyond the UR5: the plan
    // says so with its own exit code; a setup with the camera nearer the base reaches it.
    let text = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.code() == Some(0) || o.status.code() == Some(5), "{text}{err}");
    let setup = include_str!("../models/setups/testbed.toml")
        .replace("translation = [0.6, 0.0, 0.5]", "translation = [-0.25, 0.0, 0.45]");
    let setup_path = dir.path().join("near.toml");
    std::fs::write(&setup_path, setup).unwrap();
    let o = std::process::Command::new(bin)
        .args(["plan", "data/star24c-lab-depth.png", "--top", "3", "--setup"])
        .arg(&setup_path)
        .arg("--json")
        .arg(&out)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.contains("best grasp #1") && text.contains("rim: centre"), "{text}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    for k in ["input", "points", "points_used", "rim", "grasps", "timing_ms"] {
        assert!(!v[k].is_null(), "{k} missing");
    }
    for k in ["center", "axis", "radius", "wall_thickness", "inliers", "arc_coverage_deg", "fit_rms"] {
        assert!(!v["rim"][k].is_null(), "rim.{k} missing");
    }
    let g = &v["grasps"][0];
    assert_eq!(g["rank"], 1);
    assert_eq!(g["pose"]["frame"], "camera");
    assert_eq!(g["pose_base"]["frame"], "base");
    assert!(g["reachability"]["reachable"].as_bool().unwrap());
    let q: Vec<f64> = g["pose"]["orientation_xyzw"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert!((q.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-9);
    assert_eq!(g["pose"]["rotation"].as_array().unwrap().len(), 3);
    assert_eq!(g["contacts"].as_array().unwrap().len(), 2);
    assert_eq!(g["contacts"][0]["side"], "outer");
    assert_eq!(g["stability"]["eigenvalues"].as_array().unwrap().len(), 6);
    for k in ["read", "segment", "candidates", "score", "select", "total"] {
        assert!(v["timing_ms"][k].as_f64().is_some(), "timing {k}");
    }
    // JSON on stdout.
    let o = std::process::Command::new(bin)
        .args(["plan", "data/star13b-cone-depth.png", "--target", "star13b", "--json", "-"])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["grasps"].as_array().unwrap().len() >= 2);
    // A cloud with no nozzle: exit 4 and the reason; a bad file: exit 2.
    let ply = dir.path().join("wall.ply");
    let pts: Vec<[f32; 3]> = (0..4000).map(|i| [(i % 80) as f32 * 0.01, (i / 80) as f32 * 0.01, 1.0]).collect();
    nozzle_grasp::cloud::io::write_ply(&ply, &PointCloud::from_positions(pts), &[]).unwrap();
    let o = std::process::Command::new(bin).arg("plan").arg(&ply).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(4), "{err}");
    assert!(err.contains("no rim") && err.contains("wall.ply"), "{err}");
    let o = std::process::Command::new(bin).args(["plan", "/nonexistent.ply"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn the_prefilter_keeps_the_frame_organized_and_only_what_it_is_told() {
    use nozzle_grasp::plan::Prefilter;
    let cloud = nozzle_grasp::cloud::io::read(std::path::Path::new("data/star24c-lab-depth.png"), None).unwrap();
    let t = models::target("star24c").unwrap();
    let base = PlanConfig::new(t.clone(), Gripper::load("robotiq-2f85").unwrap());
    let plain = plan(&cloud, &base).unwrap();
    // A depth range around the nozzle (0.75 m) drops the lab wall and floor but finds the same rim.
    let mut near = base.clone();
    near.prefilter = Prefilter { depth_range_m: Some([0.4, 1.0]), ..Default::default() };
    let p = plan(&cloud, &near).unwrap();
    assert!(p.counts.prefiltered > 100_000, "{}", p.counts.prefiltered);
    assert_eq!(p.points, cloud.len(), "still the organized frame");
    let d = (nalgebra::Vector3::from(p.rim.center) - nalgebra::Vector3::from(plain.rim.center)).norm();
    assert!(d < 0.002 && (p.rim.radius - plain.rim.radius).abs() < 0.001, "rim moved {d}");
    // A range that excludes the nozzle leaves no rim.
    let mut far = base.clone();
    far.prefilter = Prefilter { depth_range_m: Some([1.2, 5.0]), ..Default::default() };
    assert!(matches!(plan(&cloud, &far), Err(PlanError::NoRim(_))));
}

#[test]
fn a_moving_nozzle_is_tracked_and_a_lost_track_is_reacquired() {
    use nozzle_grasp::plan::{RimHint, RimSearchKind, plan_from};
    use nozzle_grasp::track::RimTracker;
    // A STAR-24C in front of the lab wall, drifting 8 mm and 1° per frame, with fresh sensor noise each frame.
    let t = models::target("star24c").unwrap();
    let cfg = PlanConfig::new(t.clone(), Gripper::load("robotiq-2f85").unwrap());
    let frame = |k: usize| {
        let s = util::lab_scene(
            &t,
            0.75 + 0.008 * k as f64,
            (25.0 + k as f64).to_radians(),
            0.7,
            (848, 480),
            40 + k as u64,
        );
        synth::render(&s).cloud()
    };
    let mut tracker = RimTracker::default();
    for k in 0..4 {
        let cloud = frame(k);
        let tracked = tracker.plan(&cloud, &cfg).unwrap();
        let full = plan(&cloud, &cfg).unwrap();
        assert_eq!(tracked.rim_search, if k == 0 { RimSearchKind::Full } else { RimSearchKind::Tracked }, "frame {k}");
        assert_eq!(full.rim_search, RimSearchKind::Full);
        // The tracked search finds the rim that the whole-frame search finds.
        let d: f64 = (0..3).map(|i| (tracked.rim.center[i] - full.rim.center[i]).powi(2)).sum::<f64>().sqrt();
        assert!(d < 1e-3 && (tracked.rim.radius - full.rim.radius).abs() < 5e-4, "frame {k}: {d} m apart");
        assert!(tracked.rim.confidence >= 0.5);
    }
    // A hint where there is no rim (half a metre off): the whole frame is searched, and the answer is the full one.
    let cloud = frame(0);
    let full = plan(&cloud, &cfg).unwrap();
    let off = RimHint { target: "star24c".into(), center: [0.5, 0.3, 1.2], ..RimHint::of(&full) };
    let p = plan_from(&cloud, &cfg, Some(&off)).unwrap();
    assert_eq!(p.rim_search, RimSearchKind::Reacquired);
    assert_eq!(p.rim, full.rim);
    assert_eq!(p.grasps, full.grasps);
    // A hint naming a target that is not known: the same.
    let unknown = RimHint { target: "no-such".into(), ..RimHint::of(&full) };
    assert_eq!(plan_from(&cloud, &cfg, Some(&unknown)).unwrap().rim_search, RimSearchKind::Reacquired);
}

#[test]
fn every_reported_grasp_has_a_pull_resistance_within_the_friction_bound() {
    // data/star24c-lab with flat pads: the pull straight out of the exit, line contacts, μ 1.0 (silicone on
    // aluminium); a_max is positive and at most the pure-friction bound 2 μ F / m; the margin is a_max over the
    // profile's acceleration. With 10 mm PLA spheres the contacts are Hertz patches and μ is 0.35.
    let cloud = nozzle_grasp::cloud::io::read(std::path::Path::new("data/star24c-lab-depth.png"), None).unwrap();
    let t = models::target("star24c").unwrap();
    for (gripper, model, mu) in [("robotiq-2f85", "line", 1.0), ("robotiq-2f85-sphere10", "hertz_patch", 0.35)] {
        let g = Gripper::load(gripper).unwrap();
        let mut cfg = PlanConfig::new(t.clone(), g.clone());
        cfg.profile = "fast".parse().unwrap();
        let p = plan(&cloud, &cfg).unwrap();
        let bound = 2.0 * mu * g.force / t.mass.mass;
        for gr in &p.grasps {
            let pull = gr.pull.as_ref().expect("a pull resistance");
            assert_eq!((pull.contact_model, pull.mu, pull.direction_source), (model, mu, "exit_axis"), "{gripper}");
            let a = pull.resistance.a_max_m_s2;
            assert!(a > 0.0 && a <= bound * (1.0 + 1e-6), "{gripper}: a_max {a} vs bound {bound}");
            assert!((pull.margin - a / 1.0).abs() < 1e-12);
            let d = nalgebra::Vector3::from(pull.direction).dot(&nalgebra::Vector3::from(p.rim.axis));
            assert!((d - 1.0).abs() < 1e-9, "pulled along the rim's axis");
            assert_eq!(pull.resistance.normal_forces_n.len(), 2);
            let squeeze: f64 = pull.resistance.normal_forces_n.iter().sum();
            assert!((squeeze - 2.0 * g.force).abs() < 1e-3 * g.force, "the squeeze stays the gripper's");
        }
    }
    assert!("0".parse::<nozzle_grasp::score::pull::PullProfile>().is_err());
}

#[test]
fn each_sample_has_a_setup_that_reaches_its_rim() {
    // data/NAME-setup.toml (written by synth): the testbed with its camera placed for that view. Every sample then
    // plans with reachability: reachable grasps, base-frame poses, and the pull toward the base.
    for name in ["star24c-lab", "star13b-cone", "star48b-bell-wall", "star13b-closeup", "star48b-closeup"] {
        let setup = nozzle_grasp::reachability::Setup::load(&format!("data/{name}-setup.toml")).unwrap();
        let choice =
            nozzle_grasp::plan::ModelChoice { setup: Some(format!("data/{name}-setup.toml")), ..Default::default() };
        let cfg = PlanConfig::resolve(&choice).unwrap();
        assert_eq!(cfg.target.name, models::target(&setup.target).unwrap().name);
        let cloud =
            nozzle_grasp::cloud::io::read(std::path::Path::new(&format!("data/{name}-depth.png")), None).unwrap();
        let p = plan(&cloud, &cfg).unwrap_or_else(|e| panic!("{name}: {e}"));
        for g in &p.grasps {
            assert!(g.reachability.as_ref().is_some_and(|r| r.reachable), "{name}");
            assert!(g.pose_base.is_some(), "{name}");
            assert_eq!(g.pull.as_ref().unwrap().direction_source, "to_base", "{name}");
        }
        // The rim sits where the setup puts it: 0.55 m in front of the base, 0.2 m up.
        let c = setup.camera_to_base * nalgebra::Point3::from(nalgebra::Vector3::from(p.rim.center));
        let want = nalgebra::Vector3::from(nozzle_grasp::reachability::TESTBED_RIM_IN_BASE);
        assert!((c.coords - want).norm() < 0.01, "{name}: rim at {c:?}");
    }
}

#[test]
fn a_fingertip_wider_than_the_bell_is_declined_by_the_stability_stage_as_unscorable_not_as_unstable() {
    // A 0.2 m sphere inside STAR-13B's ~70 mm bell cannot make a single contact (claim 3's limit): every candidate
    // fails to score, and the reason says so instead of counting them as unstable.
    let cloud = nozzle_grasp::cloud::io::read(std::path::Path::new("data/star13b-cone-depth.png"), None).unwrap();
    let text = include_str!("../models/grippers/robotiq-2f85-sphere10.toml").replace("radius = 0.010", "radius = 0.2");
    let big = Gripper::from_toml(&text, std::path::Path::new("big.toml")).unwrap();
    let e = plan(&cloud, &PlanConfig::new(models::target("star13b").unwrap(), big)).unwrap_err();
    let PlanError::NoGrasp { reason, counts, .. } = &e else { panic!("{e}") };
    assert!(matches!(reason, NoGraspReason::Unscorable { .. }), "{e}");
    assert_eq!((counts.unstable, counts.unscorable), (0, counts.candidates), "{e}");
    assert_eq!(reason.stage(), "stability");
}

#[test]
fn the_score_is_stiffness_times_pull_times_reach_and_only_the_pull_geometry_tells_azimuths_apart() {
    let cloud = nozzle_grasp::cloud::io::read(std::path::Path::new("data/star24c-lab-depth.png"), None).unwrap();
    let resolve = |setup: Option<&str>, pull: &str| {
        let choice = nozzle_grasp::plan::ModelChoice {
            setup: setup.map(String::from),
            targets: vec!["star24c".into()],
            pull_direction: pull.parse().unwrap(),
            ..Default::default()
        };
        PlanConfig::resolve(&choice).unwrap()
    };
    // Without a setup the pull is along the axis: flat pads give every azimuth the same λ_min and a_max, so the
    // clusters' best are equivalent by the rim's symmetry and the report says so rather than preferring one.
    let free = plan(&cloud, &resolve(None, "default")).unwrap();
    assert!(free.grasps.len() >= 3);
    for g in &free.grasps {
        let (t, pull) = (&g.score_terms, g.pull.as_ref().unwrap());
        assert_eq!(pull.direction_source, "exit_axis");
        assert!((t.pull.unwrap() - pull.margin / (1.0 + pull.margin)).abs() < 1e-12);
        assert!(t.reach.is_none());
        assert!((g.score - t.stiffness * t.pull.unwrap()).abs() < 1e-12, "{t:?}");
        assert_eq!(g.equivalent_to_rank, (g.rank > 1).then_some(1), "grasp {}", g.rank);
    }
    assert!(free.warnings.iter().any(|w| w.contains("are equivalent")), "{:?}", free.warnings);
    // Toward the robot base the pull's angle to each grasp differs: the ranking follows the combined score, the
    // pull term differs between the grasps by more than the equivalence tolerance, and the best holds more than
    // the others (the flat pads' stiffness is the same everywhere).
    let based = plan(&cloud, &resolve(Some("data/star24c-lab-setup.toml"), "default")).unwrap();
    let terms: Vec<_> = based.grasps.iter().map(|g| g.score_terms).collect();
    for (g, t) in based.grasps.iter().zip(&terms) {
        assert!((g.score - t.combined()).abs() < 1e-12 && t.reach.is_some() && t.pull.is_some(), "{t:?}");
        assert_eq!(g.pull.as_ref().unwrap().direction_source, "to_base");
    }
    assert!(based.grasps.windows(2).all(|w| w[0].score >= w[1].score));
    let pulls: Vec<f64> = terms.iter().map(|t| t.pull.unwrap()).collect();
    let spread = pulls.iter().cloned().fold(0.0, f64::max) - pulls.iter().cloned().fold(1.0, f64::min);
    assert!(spread > 0.01, "pull terms {pulls:?}");
    let margin = |g: &nozzle_grasp::plan::GraspReport| g.pull.as_ref().unwrap().margin;
    assert!(based.grasps[1..].iter().all(|g| margin(&based.grasps[0]) > margin(g)), "{pulls:?}");
    // --pull-dir overrides the setup's: along the axis again, or a given camera-frame direction.
    let axis = plan(&cloud, &resolve(Some("data/star24c-lab-setup.toml"), "axis")).unwrap();
    assert!(axis.grasps.iter().all(|g| g.pull.as_ref().unwrap().direction_source == "exit_axis"));
    let given = plan(&cloud, &resolve(None, "0,0,-2")).unwrap();
    let p = given.grasps[0].pull.as_ref().unwrap();
    assert_eq!((p.direction_source, p.direction), ("given", [0.0, 0.0, -1.0]));
    assert!("0,0,0".parse::<nozzle_grasp::plan::PullDirection>().is_err());
    assert!("up".parse::<nozzle_grasp::plan::PullDirection>().is_err());
}

/// A steady STAR-24C lab view, frame `k`: the same pose, fresh sensor noise.
fn steady_frame(t: &nozzle_grasp::models::Target, k: u64) -> PointCloud {
    synth::render(&util::lab_scene(t, 0.75, 0.5, 0.7, (848, 480), 60 + k)).cloud()
}

/// Where a grasp takes the rim: (azimuth, ψ, insertion depth) in µrad and µm.
fn key(g: &nozzle_grasp::plan::GraspReport) -> (i64, i64, i64) {
    ((g.azimuth * 1e6).round() as i64, (g.psi * 1e6).round() as i64, (g.insertion_depth * 1e6).round() as i64)
}

#[test]
fn a_steady_view_holds_the_full_searchs_grasps_and_searches_in_full_every_nth_frame() {
    use nozzle_grasp::plan::{GraspSearchKind, RimSearchKind};
    use nozzle_grasp::track::RimTracker;
    let t = models::target("star24c").unwrap();
    let cfg = PlanConfig::new(t.clone(), Gripper::load("robotiq-2f85").unwrap());
    let mut tracker = RimTracker::default();
    tracker.full_every = 3;
    let mut kinds = Vec::new();
    let mut last: Vec<(i64, i64, i64)> = Vec::new();
    for k in 0..6 {
        let scene = synth::render(&util::lab_scene(&t, 0.75, 0.5, 0.7, (848, 480), 60 + k));
        let cloud = scene.cloud();
        let p = tracker.plan(&cloud, &cfg).unwrap();
        let full = plan(&cloud, &cfg).unwrap();
        kinds.push(p.grasp_search);
        if p.grasp_search == GraspSearchKind::Held {
            // The last frame's grasps were the only candidates, and each still passes; the rim is symmetric, so
            // the full search's best differs from the held best only by the noise (scores within 0.005).
            assert_eq!(p.rim_search, RimSearchKind::Tracked);
            assert_eq!(p.counts.candidates, last.len(), "frame {k}");
            assert!(p.grasps.iter().all(|g| last.contains(&key(g))), "frame {k}: a grasp not held");
            assert_eq!(p.grasps.len(), last.len(), "frame {k}: every held grasp passes on a steady view");
            let (a, b) = (&p.grasps[0], &full.grasps[0]);
            assert!((a.score - b.score).abs() < 0.005, "frame {k}: score {} vs {}", a.score, b.score);
            let truth = Isometry3::from_parts(
                Translation3::from(scene.translation),
                UnitQuaternion::from_matrix(&scene.rotation),
            );
            let e = grasp_error(&a.pose.isometry(), &t, &truth);
            assert!(e.closing_deg < 5.0 && e.tcp_to_wall < 0.003, "frame {k}: {e:?}");
        } else {
            assert_eq!(p.grasps.iter().map(key).collect::<Vec<_>>(), full.grasps.iter().map(key).collect::<Vec<_>>());
        }
        last = p.grasps.iter().map(key).collect();
    }
    use GraspSearchKind::{Full, Held};
    assert_eq!(kinds, [Full, Held, Held, Full, Held, Held]);
}

/// The pixels whose rays pass within `r` (m) of `p` (camera frame) see a surface at `p`'s depth: a blob in front of
/// whatever was there.
fn blob(cloud: &mut PointCloud, p: nalgebra::Vector3<f64>, r: f64) {
    let (w, _) = cloud.organized.unwrap();
    let i = cloud.intrinsics.unwrap();
    for (k, q) in cloud.positions.iter_mut().enumerate() {
        let (u, v) = ((k % w) as f64, (k / w) as f64);
        let ray = nalgebra::Vector3::new((u - i.cx) / i.fx, (v - i.cy) / i.fy, 1.0);
        let at = ray * p.z;
        if (at - p).norm() < r {
            *q = [at.x as f32, at.y as f32, at.z as f32];
        }
    }
}

#[test]
fn a_held_grasp_that_now_collides_is_dropped_and_when_all_do_every_candidate_is_searched() {
    use nozzle_grasp::plan::{GraspSearchKind, RimHint, plan_from};
    let t = models::target("star24c").unwrap();
    let cfg = PlanConfig::new(t.clone(), Gripper::load("robotiq-2f85").unwrap());
    let first = plan(&steady_frame(&t, 0), &cfg).unwrap();
    assert!(first.grasps.len() >= 2, "several clusters to hold");
    let hint = RimHint::of(&first);
    // Something appears where the best grasp's fingers go (4 cm back along its approach).
    let in_the_way = |g: &nozzle_grasp::plan::GraspReport| {
        let tcp = g.pose.isometry();
        tcp.translation.vector - tcp.rotation * nalgebra::Vector3::z() * 0.04
    };
    let mut cloud = steady_frame(&t, 1);
    blob(&mut cloud, in_the_way(&first.grasps[0]), 0.03);
    let p = plan_from(&cloud, &cfg, Some(&hint)).unwrap();
    assert_eq!(p.grasp_search, GraspSearchKind::Held);
    assert!(p.counts.collision.values().sum::<usize>() >= 1, "{:?}", p.counts.collision);
    assert!(!p.grasps.iter().any(|g| key(g) == key(&first.grasps[0])), "the blocked grasp is not offered");
    assert!(2 * p.grasps.len() >= first.grasps.len() && p.grasps.len() < first.grasps.len(), "the others still are");
    assert!(p.grasps.iter().all(|g| first.grasps.iter().any(|f| key(f) == key(g))), "and only they");
    // With every held grasp blocked (or more than half of them) the frame searches every candidate, and finds a
    // grasp elsewhere.
    let mut cloud = steady_frame(&t, 1);
    for g in &first.grasps {
        blob(&mut cloud, in_the_way(g), 0.03);
    }
    let p = plan_from(&cloud, &cfg, Some(&hint)).unwrap();
    assert_eq!(p.grasp_search, GraspSearchKind::Full);
    assert!(p.counts.candidates > 100);
    for g in &p.grasps {
        assert!(first.grasps.iter().all(|f| key(f) != key(g)), "a grasp the blobs block: {:?}", key(g));
    }
}

#[test]
fn obstacles_read_about_a_few_candidates_check_them_as_the_whole_reach_does() {
    // A lab frame with a blob by the rim: for sets of up to 8 candidates, the obstacles read only about their
    // boxes give each of them the same check (collision or not, with the same point count) as those read over
    // the reach of every candidate.
    use nozzle_grasp::grasp::candidates::{CandidateParams, generate};
    let t = models::target("star24c").unwrap();
    let g = Gripper::load("robotiq-2f85").unwrap();
    let mut cloud = steady_frame(&t, 2);
    let p = plan(&cloud, &PlanConfig::new(t.clone(), g.clone())).unwrap();
    let tcp = p.grasps[0].pose.isometry();
    blob(&mut cloud, tcp.translation.vector - tcp.rotation * nalgebra::Vector3::z() * 0.05, 0.04);
    let cands = generate(&p.rim, &t, &g, &CandidateParams::default(), |_| true);
    let params = CollisionParams::default();
    let wall = t.nozzle.wall_thickness;
    let all = Obstacles::new(&cloud, &p.rim, &t, &g, &cands, params);
    let mut hits = 0;
    for (k, few) in cands.chunks(7).step_by(13).enumerate() {
        let some: Vec<_> = few.iter().take(1 + k % 8).cloned().collect();
        let mine = Obstacles::new(&cloud, &p.rim, &t, &g, &some, params);
        assert!(mine.len() <= all.len(), "fewer points read: {} of {}", mine.len(), all.len());
        for c in &some {
            let r = all.check(c, &g, wall);
            hits += usize::from(r.is_some());
            assert_eq!(mine.check(c, &g, wall), r, "azimuth {} ψ {} depth {}", c.azimuth, c.psi, c.insertion_depth);
        }
    }
    assert!(hits > 0, "some of them collide");
}
