//! Rim verification and the measured wall (issue 12): no grasp on scenes without an open nozzle (synthetic
//! distractors, real negatives), no rim with a wrong target, real positives found where the shared README puts them,
//! and nozzles whose wall and contour differ from their model file measured and grasped on the true wall.

use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use nozzle_grasp::cloud::{self, PointCloud};
use std::f64::consts::FRAC_PI_2;

use nozzle_grasp::eval::grasp_error_flawed;
use nozzle_grasp::gripper::Gripper;
use nozzle_grasp::models::{self, NozzleProfile, Target};
use nozzle_grasp::plan::{PlanConfig, PlanError, TargetChoice, plan};
use nozzle_grasp::segment::Source;
use nozzle_grasp::synth::{self, Background, DISTRACTORS, Distractor, SensorModel, SynthParams};

const REAL: &str = "../shared/real";

/// Centres (m) and radii (m) of regions cut out of a scene.
type Cuts = &'static [([f32; 3], f32)];

/// A positive scene: target, wall (m), bell, exit angle (degrees), close-up, background, and departures from a
/// surface of revolution and from a matte sensor (ovality, one dent, specular drop-outs).
type PositiveScene = (&'static str, f64, bool, Option<f64>, bool, Background, Departure);

/// Ovality e (semi-axes r(1 ± e)), a 1.5 mm dent 40 mm wide at the rim's +y side, specular drop-outs on the metal.
#[derive(Debug, Clone, Copy, Default)]
struct Departure {
    ovality: f64,
    dent: bool,
    specular: bool,
}

const ROUND: Departure = Departure { ovality: 0.0, dent: false, specular: false };

fn cfg(target: &Target) -> PlanConfig {
    PlanConfig::new(target.clone(), Gripper::load("robotiq-2f85").unwrap())
}

fn params(target: Target, distance: f64, tilt_deg: f64, closeup: bool, bg: Background, seed: u64) -> SynthParams {
    SynthParams {
        target,
        distance,
        tilt: tilt_deg.to_radians(),
        tilt_azimuth: 0.4 + seed as f64,
        closeup,
        background: bg,
        resolution: (848, 480),
        seed,
        sensor: SensorModel::default(),
        flaws: Default::default(),
    }
}

fn targets() -> Vec<Target> {
    ["star13b", "star24c", "star48b"].iter().map(|n| models::target(n).unwrap()).collect()
}

/// Plans every distractor for every built-in target; returns how many got a grasp (should be none).
fn distractors(tilt: f64, bg: Background, closeup: bool, seed: u64) -> usize {
    let mut grasps = 0;
    for t in targets() {
        for kind in DISTRACTORS {
            let d = if closeup { 0.4 } else { 4.0 * t.nozzle.exit_radius };
            let scene = synth::render_distractor(kind, &params(t.clone(), d, tilt, closeup, bg, seed));
            match plan(&scene.cloud(), &cfg(&t)) {
                Ok(p) => {
                    grasps += 1;
                    eprintln!("{kind:?} as {}: a rim of {:.1} mm and a grasp", t.name, p.rim.radius * 1e3)
                }
                Err(e) => eprintln!("{kind:?} as {}: {e}", t.name),
            }
        }
    }
    grasps
}

#[test]
fn no_distractor_gets_a_grasp() {
    assert_eq!(distractors(30.0, Background::Lab, false, 3), 0);
}

#[test]
#[ignore = "slow: 42 more distractor scenes (cargo test --release -- --ignored)"]
fn no_distractor_gets_a_grasp_in_other_views() {
    assert_eq!(distractors(12.0, Background::None, false, 8) + distractors(40.0, Background::Wall, true, 9), 0);
}

#[test]
fn every_sample_with_a_wrong_target_has_no_rim_and_names_the_right_one() {
    let known = targets();
    for entry in std::fs::read_dir("data").unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        if !name.ends_with("-depth.png") {
            continue;
        }
        let cloud = cloud::io::read(&path, None).unwrap();
        let right = models::target(name.split('-').next().unwrap()).unwrap().name;
        for t in &known {
            // Alone, a wrong target gets no rim; with the other known targets, the error names the right one.
            let r = plan(&cloud, &cfg(t));
            let mut with_known = cfg(t);
            with_known.known_targets = known.clone();
            let named = plan(&cloud, &with_known);
            if t.name == right {
                assert!(r.is_ok(), "{name} as {}: {}", t.name, r.unwrap_err());
                assert!(named.is_ok());
            } else {
                assert!(
                    matches!(r, Err(PlanError::NoRim(_))),
                    "{name} as {}: expected no rim, got {:?}",
                    t.name,
                    r.map(|p| p.rim.radius)
                );
                match named {
                    Err(PlanError::OtherTarget { likely, .. }) => {
                        assert_eq!(likely.target, right, "{name} as {}", t.name);
                        assert!(likely.confidence >= 0.5);
                    }
                    other => panic!("{name} as {}: expected the right target named, got {other:?}", t.name),
                }
            }
        }
        // Container-sized custom targets (a bowl, a pot, a cup) find no rim on a nozzle either.
        for c in ["bowl", "pot", "cup"] {
            let r = plan(&cloud, &cfg(&container(c)));
            assert!(matches!(r, Err(PlanError::NoRim(_))), "{name} as {c}: {:?}", r.map(|p| p.rim.radius));
        }
        // Auto: the right target is chosen, whichever is configured first.
        for first in &known {
            let mut auto = cfg(first);
            auto.known_targets = known.clone();
            auto.target_choice = TargetChoice::Auto;
            let p = plan(&cloud, &auto).unwrap_or_else(|e| panic!("{name} auto from {}: {e}", first.name));
            assert_eq!(p.target_selection.chosen, right, "{name} auto from {}", first.name);
            assert_eq!(p.target_selection.tried.len(), 3);
        }
    }
}

#[test]
fn auto_on_a_negative_tries_every_target_and_finds_none() {
    let t = models::target("star24c").unwrap();
    let scene =
        synth::render_distractor(Distractor::ClosedCan, &params(t.clone(), 0.7, 30.0, false, Background::Lab, 5));
    let mut auto = cfg(&t);
    auto.known_targets = targets();
    auto.target_choice = TargetChoice::Auto;
    match plan(&scene.cloud(), &auto) {
        Err(PlanError::NoKnownRim { tried, .. }) => {
            assert_eq!(tried.len(), 3);
            assert!(tried.iter().all(|t| t.confidence.is_none() && t.rejected.is_some()));
        }
        other => panic!("expected no known rim, got {:?}", other.map(|p| p.rim.radius)),
    }
}

fn container(name: &str) -> Target {
    models::target(&format!("tests/targets/{name}.toml")).unwrap()
}

fn read_real(rel: &str) -> Option<PointCloud> {
    let p = Path::new(REAL).join(rel);
    if !p.exists() {
        panic!("{}: the real scans must be beside the checkout (../shared/real)", p.display());
    }
    Some(cloud::io::read(&p, None).unwrap())
}

#[test]
fn real_open_containers_are_found_where_the_readme_puts_them() {
    // (file, target, README centre in m)
    let cases = [
        ("6dof_graspnet/red_mug-depth.png", "cup", [0.034, -0.020, 0.465]),
        ("6dof_graspnet/green_bowl-depth.png", "bowl", [0.020, -0.011, 0.485]),
        ("6dof_graspnet/white_bowl-depth.png", "bowl", [0.054, 0.025, 0.522]),
        ("6dof_graspnet/white_bowl_view2-depth.png", "bowl", [0.056, 0.002, 0.528]),
        ("mosd/learn33.pcd", "bowl", [-0.300, 0.005, 0.881]),
        ("mosd/learn34.pcd", "bowl", [0.055, 0.144, 0.681]),
        ("mosd/learn36.pcd", "pot", [0.041, 0.089, 0.736]),
        ("mosd/learn37.pcd", "pot", [0.098, 0.092, 0.733]),
        ("mosd/learn38.pcd", "pot", [0.098, 0.092, 0.733]),
        ("mosd/learn39.pcd", "cup", [-0.076, 0.157, 0.636]),
    ];
    for (file, t, c) in cases {
        let cloud = read_real(file).unwrap();
        let rim = match plan(&cloud, &cfg(&container(t))) {
            Ok(p) => p.rim,
            Err(PlanError::NoGrasp { rim, .. }) => *rim,
            Err(e) => panic!("{file} as {t}: {e}"),
        };
        let e =
            ((rim.center[0] - c[0]).powi(2) + (rim.center[1] - c[1]).powi(2) + (rim.center[2] - c[2]).powi(2)).sqrt();
        eprintln!(
            "{file} as {t}: centre {:.1} mm from the README's, r {:.1} mm, confidence {:.2}",
            e * 1e3,
            rim.radius * 1e3,
            rim.confidence
        );
        assert!(e < 0.010, "{file}: centre {:.1} mm off", e * 1e3);
        assert!(rim.confidence >= 0.5 && rim.confidence <= 1.0);
    }
}

#[test]
fn tracking_on_real_scans_keeps_their_rims_and_finds_none_where_they_were_cut_out() {
    use nozzle_grasp::plan::{RimHint, RimSearchKind, plan_from};
    // Real RealSense depth images and Kinect PCDs (whose intrinsics are fitted to their points): each open
    // container's rim, hinted with the full search's rim, is tracked (found in the region about the hinted circle,
    // with that region as the support count's domain) and is the full search's rim. With the container cut out of
    // the frame, the same hint finds no rim there, nor anywhere else.
    let cases = [
        ("6dof_graspnet/red_mug-depth.png", "cup", [0.034, -0.020, 0.465], 0.09),
        ("6dof_graspnet/green_bowl-depth.png", "bowl", [0.020, -0.011, 0.485], 0.15),
        ("6dof_graspnet/white_bowl-depth.png", "bowl", [0.054, 0.025, 0.522], 0.15),
        ("6dof_graspnet/white_bowl_view2-depth.png", "bowl", [0.056, 0.002, 0.528], 0.15),
        ("mosd/learn34.pcd", "bowl", [0.055, 0.144, 0.681], 0.15),
        ("mosd/learn37.pcd", "pot", [0.098, 0.092, 0.733], 0.16),
    ];
    for (file, t, c, cut) in cases {
        let cloud = read_real(file).unwrap();
        assert!(cloud.intrinsics.is_some(), "{file}: intrinsics read or fitted");
        let cfg = cfg(&container(t));
        let rim_of = |r: Result<nozzle_grasp::plan::Plan, PlanError>| match r {
            Ok(p) => (p.rim, p.rim_search),
            Err(PlanError::NoGrasp { rim, .. }) => (*rim, RimSearchKind::Tracked),
            Err(e) => panic!("{file} as {t}: {e}"),
        };
        let (full, _) = rim_of(plan(&cloud, &cfg));
        let hint = RimHint::of_rim(&cfg.target.name, &full);
        let (tracked, kind) = rim_of(plan_from(&cloud, &cfg, Some(&hint)));
        assert_eq!(kind, RimSearchKind::Tracked, "{file}");
        // The same lip: its centre and outer edge. (Its inner radius may not be: on the white bowl one lip edge
        // point more or less flips the wall from measured, 1.3 mm, to the model's 5 mm.)
        let d = (0..3).map(|i| (tracked.center[i] - full.center[i]).powi(2)).sum::<f64>().sqrt();
        let outer = (tracked.wall.outer_radius - full.wall.outer_radius).abs();
        assert!(d < 1e-3 && outer < 1e-3, "{file}: tracked {d} m from the full rim, outer edge {outer} m");
        assert!(tracked.confidence >= 0.5, "{file}");
        let gone = mask(cloud, &[(c.map(|x| x as f32), cut)]);
        let r = plan_from(&gone, &cfg, Some(&hint));
        assert!(matches!(r, Err(PlanError::NoRim(_))), "{file} with the {t} cut out: {:?}", r.map(|p| p.rim));
    }
}

#[test]
fn an_organized_kinect_pcd_gets_the_intrinsics_it_was_made_with_and_a_warped_one_none() {
    // PCL's Kinect frames are back-projected with f = 525 px about the image centre (319.5, 239.5); the fit finds
    // them. Moving one point by a pixel's worth breaks the pinhole model, and no intrinsics are claimed.
    for f in ["mosd/learn33.pcd", "negatives/capture0002.pcd"] {
        let cloud = read_real(f).unwrap();
        let i = cloud.intrinsics.expect(f);
        assert!((i.fx - 525.0).abs() < 1e-3 && (i.fy - 525.0).abs() < 1e-3, "{f}: {i:?}");
        assert!((i.cx - 319.5).abs() < 1e-3 && (i.cy - 239.5).abs() < 1e-3, "{f}: {i:?}");
        assert_eq!((i.width, i.height), (640, 480));
        let mut warped = cloud.clone();
        let k = warped.positions.iter().position(cloud::is_finite).unwrap();
        warped.positions[k][0] += warped.positions[k][2] / 525.0;
        assert_eq!(nozzle_grasp::cloud::sensor::fit_intrinsics(&warped), None, "{f}");
    }
}

/// Points within `r` of each centre made invalid: the scene without its open containers.
fn mask(mut cloud: PointCloud, centres: &[([f32; 3], f32)]) -> PointCloud {
    for p in cloud.positions.iter_mut() {
        if centres.iter().any(|(c, r)| (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2) < r * r) {
            *p = [f32::NAN; 3];
        }
    }
    cloud
}

#[test]
fn real_negatives_get_no_grasp_with_any_plausible_target() {
    let mut scenes: Vec<(String, PointCloud)> = Vec::new();
    for f in [
        "6dof_graspnet/closed_tin-depth.png",
        "negatives/capture0001.pcd",
        "negatives/capture0002.pcd",
        "negatives/capture0003.pcd",
    ] {
        scenes.push((f.into(), read_real(f).unwrap()));
    }
    // mOSD scenes with their open containers cut out: tins, lidded pots, an upturned bowl, the table.
    let open: [(&str, Cuts); 5] = [
        (
            "mosd/learn33.pcd",
            &[([-0.300, 0.005, 0.881], 0.15), ([0.110, 0.094, 0.744], 0.09), ([0.218, 0.017, 0.847], 0.09)],
        ),
        ("mosd/learn34.pcd", &[([0.055, 0.144, 0.681], 0.15)]),
        ("mosd/learn37.pcd", &[([0.098, 0.092, 0.733], 0.16)]),
        ("mosd/learn38.pcd", &[([0.098, 0.092, 0.733], 0.16)]),
        ("mosd/learn39.pcd", &[([-0.076, 0.157, 0.636], 0.09), ([-0.079, 0.049, 0.807], 0.09)]),
    ];
    for (f, c) in open {
        scenes.push((format!("{f} (open containers cut out)"), mask(read_real(f).unwrap(), c)));
    }
    let mut targets = vec![models::target("star13b").unwrap()];
    targets.extend(["bowl", "pot", "cup"].map(container));
    let mut n = 0;
    for (name, cloud) in &scenes {
        for t in &targets {
            n += 1;
            let r = plan(cloud, &cfg(t));
            eprintln!(
                "{name} as {}: {}",
                t.name,
                r.as_ref().map_or_else(|e| e.to_string(), |p| format!("GRASP on r {:.1} mm", p.rim.radius * 1e3))
            );
            assert!(r.is_err(), "{name} as {}: a grasp on a scene with no open container", t.name);
        }
    }
    assert_eq!(n, 36);
}

/// A nozzle that departs from its model file: the rendered target, and the model the planner is given.
fn mismatched(name: &str, wall: f64, bell: bool, angle_deg: Option<f64>) -> (Target, Target) {
    let model = models::target(name).unwrap();
    let mut truth = model.clone();
    if bell {
        truth = truth.with_profile(NozzleProfile::Bell).unwrap();
    }
    let truth = truth.with_contour(Some(wall), angle_deg.map(f64::to_radians)).unwrap();
    (truth, model)
}

struct Outcome {
    radius_pct: f64,
    wall_err: Option<f64>,
    closing_deg: f64,
    tcp_mm: f64,
}

fn run_positive(
    truth: &Target,
    model: &Target,
    closeup: bool,
    bg: Background,
    seed: u64,
    dep: Departure,
) -> Result<Outcome, String> {
    let d = if closeup { 0.4 } else { 3.0 * truth.nozzle.exit_radius + 0.2 };
    let mut sp = params(truth.clone(), d, 25.0 + (seed % 3) as f64 * 8.0, closeup, bg, seed);
    sp.flaws.ovality = dep.ovality;
    if dep.dent {
        sp.flaws.dents.push(synth::Dent { azimuth: FRAC_PI_2, below_exit: 0.02, depth: 0.0015, width: 0.04 });
    }
    if dep.specular {
        sp.sensor.specular_dropout = 0.7;
    }
    let scene = synth::render(&sp);
    let p = plan(&scene.cloud(), &cfg(model)).map_err(|e| e.to_string())?;
    let pose =
        Isometry3::from_parts(Translation3::from(scene.translation), UnitQuaternion::from_matrix(&scene.rotation));
    let e = grasp_error_flawed(&p.grasps[0].pose.isometry(), truth, &pose, &sp.flaws);
    let w = &p.rim.wall;
    if std::env::var("DEBUG_WALL").is_ok() {
        eprintln!("{w:#?}\ntrue r {} t {}", truth.nozzle.exit_radius, truth.nozzle.wall_thickness);
    }
    Ok(Outcome {
        radius_pct: (p.rim.radius / truth.nozzle.exit_radius - 1.0) * 100.0,
        wall_err: (w.thickness_source == Source::Measured).then_some(w.thickness - truth.nozzle.wall_thickness),
        closing_deg: e.closing_deg,
        tcp_mm: e.tcp_to_wall * 1e3,
    })
}

/// Plans every scene and prints its errors; a failing scene is reported and counted, not raised at once, so a run
/// shows all of them. Panics at the end if any scene failed or broke a per-scene bound. For diagnosis,
/// `ONLY=9,10` runs only those scene indices and `DEBUG_WALL=1` prints each wall measurement.
fn positives(scenes: &[PositiveScene]) -> Vec<Outcome> {
    let mut out = Vec::new();
    let mut failures = Vec::new();
    for (i, &(name, wall, bell, angle, closeup, bg, dep)) in scenes.iter().enumerate() {
        if std::env::var("ONLY").is_ok_and(|v| !v.split(',').any(|x| x == i.to_string())) {
            continue;
        }
        let (truth, model) = mismatched(name, wall, bell, angle);
        let label = format!(
            "{i}: {name} wall {:.0} mm bell={bell} angle={angle:?} closeup={closeup} {bg:?} {dep:?}",
            wall * 1e3
        );
        match run_positive(&truth, &model, closeup, bg, 40 + i as u64, dep) {
            Ok(o) => {
                eprintln!(
                    "{label}: radius {:+.2} %, wall {}, closing {:.2}°, TCP {:.2} mm",
                    o.radius_pct,
                    o.wall_err.map_or("model".into(), |e| format!("{:+.2} mm", e * 1e3)),
                    o.closing_deg,
                    o.tcp_mm
                );
                // Per scene: the bounds the issue sets for the worst case.
                if o.closing_deg >= 3.0 {
                    failures.push(format!("{label}: closing {:.2}°", o.closing_deg));
                }
                if o.tcp_mm >= 2.5 {
                    failures.push(format!("{label}: TCP {:.2} mm off the true mid-wall", o.tcp_mm));
                }
                if let Some(e) = o.wall_err.filter(|e| e.abs() >= 0.001) {
                    failures.push(format!("{label}: wall off by {:.2} mm", e * 1e3));
                }
                out.push(o);
            }
            Err(e) => {
                eprintln!("{label}: FAILED {e}");
                failures.push(format!("{label}: {e}"));
            }
        }
    }
    assert!(failures.is_empty(), "{} of {} scenes failed:\n{}", failures.len(), scenes.len(), failures.join("\n"));
    out
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn thick_walls_and_other_contours_are_measured_and_grasped() {
    let o = positives(&[
        ("star13b", 0.006, false, Some(15.0), false, Background::Lab, ROUND),
        ("star24c", 0.008, false, None, true, Background::None, Departure { ovality: 0.01, ..ROUND }),
        ("star48b", 0.005, true, Some(12.0), true, Background::Lab, Departure { specular: true, ..ROUND }),
        ("star24c", 0.004, true, None, false, Background::Wall, Departure { ovality: -0.008, dent: true, ..ROUND }),
    ]);
    assert!(median(o.iter().map(|o| o.radius_pct.abs()).collect()) < 0.3);
}

#[test]
#[ignore = "slow: the issue's 48-scene set, with ovality, dents and specular drop-outs (cargo test --release -- --ignored)"]
fn the_48_scene_set_meets_the_targets() {
    let mut scenes = Vec::new();
    let walls = [0.002, 0.004, 0.006, 0.010];
    // Half the scenes oval (±1 %, ±0.6 %), a quarter dented, a quarter with specular drop-outs.
    let departure = |n: usize| Departure {
        ovality: [0.0, 0.01, -0.006, 0.0, -0.01, 0.006][n % 6],
        dent: n % 4 == 1,
        specular: n % 4 == 2,
    };
    for name in ["star13b", "star24c", "star48b"] {
        for (k, &wall) in walls.iter().enumerate() {
            for (closeup, bg) in [(false, Background::Lab), (true, Background::None)] {
                let bell = k % 2 == 1;
                let angle = [None, Some(14.0), Some(12.0), Some(6.0)][k];
                scenes.push((name, wall, bell, angle, closeup, bg, departure(scenes.len())));
                let bg2 = if closeup { Background::Wall } else { Background::None };
                scenes.push((name, wall, !bell, None, closeup, bg2, departure(scenes.len())));
            }
        }
    }
    assert_eq!(scenes.len(), 48);
    let o = positives(&scenes);
    assert!(median(o.iter().map(|o| o.radius_pct.abs()).collect()) < 0.3);
    assert!(median(o.iter().map(|o| o.closing_deg).collect()) < 1.0);
    assert!(median(o.iter().map(|o| o.tcp_mm).collect()) < 1.0);
}
