//! The rim stage on synthetic D435 frames with ground truth, and `eval` over a folder of scenes.

use nalgebra::Vector3;
use nozzle_grasp::models;
use nozzle_grasp::segment::{self, NoRim, RimPrior};
use nozzle_grasp::synth::{self, Background, SensorModel, SynthParams};

fn prior(t: &models::Target) -> RimPrior {
    RimPrior::of(&t.nozzle)
}

#[test]
fn rim_is_found_on_every_kind_of_scene_with_small_errors() {
    let mut errs = (vec![], vec![], vec![]);
    let mut n = 0;
    for (i, (name, bell, closeup, bg, tilt)) in [
        ("star13b", false, false, Background::None, 10.0),
        ("star13b", true, false, Background::Lab, 35.0),
        ("star13b", false, true, Background::Wall, 25.0),
        ("star24c", false, false, Background::Lab, 30.0),
        ("star24c", true, true, Background::None, 45.0),
        ("star48b", false, true, Background::Lab, 20.0),
        ("star48b", true, false, Background::None, 15.0),
    ]
    .into_iter()
    .enumerate()
    {
        let mut t = models::target(name).unwrap();
        if bell {
            t = t.with_profile(models::NozzleProfile::Bell).unwrap();
        }
        let distance = if closeup { 0.4 } else { 3.0 * t.nozzle.exit_radius + 0.2 };
        let p = SynthParams {
            target: t.clone(),
            distance,
            tilt: f64::to_radians(tilt),
            tilt_azimuth: 0.3 + i as f64,
            closeup,
            background: bg,
            resolution: (848, 480),
            seed: 100 + i as u64,
            sensor: SensorModel::default(),
            flaws: Default::default(),
        };
        let scene = synth::render(&p);
        let rim = segment::find_rim(&scene.cloud(), &prior(&t), 1).unwrap_or_else(|e| panic!("{name} scene {i}: {e}"));
        let dc = (Vector3::from(rim.center) - Vector3::from(scene.truth.rim.center)).norm();
        let da = Vector3::from(rim.axis).dot(&Vector3::from(scene.truth.rim.axis)).clamp(-1.0, 1.0).acos().to_degrees();
        let dr = ((rim.radius - t.nozzle.exit_radius) / t.nozzle.exit_radius).abs();
        eprintln!(
            "{name} bell={bell} closeup={closeup} {bg:?}: centre {:.2} mm, axis {da:.2}°, radius {:.2} %",
            dc * 1e3,
            dr * 100.0
        );
        errs.0.push(dc);
        errs.1.push(da);
        errs.2.push(dr);
        n += 1;
    }
    let med = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    assert_eq!(n, 7);
    assert!(med(errs.0) < 0.0015, "median centre error");
    assert!(med(errs.1) < 1.0, "median axis error");
    assert!(med(errs.2) < 0.01, "median radius error");
}

#[test]
fn a_frame_without_a_nozzle_has_no_rim() {
    // A lab corner (wall at 1.7 m, floor 0.6 m below the camera) with D435 noise, and a round hole in the wall (a
    // circular edge with nothing behind it).
    let (w, h) = (848usize, 480usize);
    let intr = synth::d435_intrinsics(w, h);
    let mut rng = 7u64;
    let mut noise = || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng % 1000) as f64 / 1000.0 - 0.5
    };
    let mut pos = Vec::with_capacity(w * h);
    for v in 0..h {
        for u in 0..w {
            let d = Vector3::new((u as f64 - intr.cx) / intr.fx, (v as f64 - intr.cy) / intr.fy, 1.0);
            let mut t = 1.7 / d.z;
            if d.y > 0.0 {
                t = t.min(0.6 / d.y);
            }
            let p = d * t;
            let hole = ((p.x - 0.2).powi(2) + p.y.powi(2)).sqrt() < 0.19 && (p.z - 1.7).abs() < 1e-9;
            if hole {
                pos.push([f32::NAN; 3]);
            } else {
                let z = p.z + noise() * 0.02 * p.z * p.z;
                pos.push([(p.x * z / p.z) as f32, (p.y * z / p.z) as f32, z as f32]);
            }
        }
    }
    let cloud = nozzle_grasp::cloud::PointCloud {
        positions: pos,
        organized: Some((w, h)),
        intrinsics: Some(intr),
        ..Default::default()
    };
    let t = models::target("star24c").unwrap();
    let e = segment::find_rim(&cloud, &prior(&t), 1).unwrap_err();
    assert!(matches!(e, NoRim::Unverified { .. } | NoRim::NoCircularEdge { .. } | NoRim::ArcTooShort(_)), "{e}");
    let empty = nozzle_grasp::cloud::PointCloud::from_positions(vec![[0.0, 0.0, 1.0]; 10]);
    assert!(matches!(segment::find_rim(&empty, &prior(&t), 1), Err(NoRim::TooFewPoints(10))));
}

#[test]
fn eval_prints_a_table_and_json_over_a_folder() {
    let dir = tempfile::tempdir().unwrap();
    let bin = env!("CARGO_BIN_EXE_nozzle-grasp");
    for (name, extra) in [
        ("a", vec!["--target", "star13b", "--distance", "0.45", "--tilt-deg", "20"]),
        ("b", vec!["--target", "star24c", "--closeup", "--distance", "0.4", "--tilt-deg", "30", "--png"]),
        ("c", vec!["--target", "star13b", "--scene", "closed-can", "--distance", "0.5", "--tilt-deg", "25"]),
        ("d", vec!["--target", "star24c", "--scene", "disk", "--distance", "0.7", "--tilt-deg", "35"]),
    ] {
        let prefix = dir.path().join(name);
        let o = std::process::Command::new(bin)
            .arg("synth")
            .args(&extra)
            .args(["-o", prefix.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let o = std::process::Command::new(bin).args(["eval", dir.path().to_str().unwrap()]).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && out.contains("2 scenes, rim found in 100 %"), "{out}");
    assert!(out.contains("2 negative scenes: 0 with a rim, 0 with a grasp (false positives)"), "{out}");
    let o = std::process::Command::new(bin).args(["eval", dir.path().to_str().unwrap(), "--json"]).output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["summary"]["scenes"], 2);
    assert_eq!(v["summary"]["negatives"], 2);
    assert_eq!(v["summary"]["false_positives"], 0);
    // Both walls are seen at these ranges: measured, and within a millimetre of the 2 mm the scenes drew.
    assert_eq!(v["summary"]["wall_measured_rate"], 1.0);
    assert!(v["summary"]["wall_error_mm"][1].as_f64().unwrap() < 1.0, "{}", v["summary"]);
    for r in v["results"].as_array().unwrap() {
        let negative = r["negative"].as_bool().unwrap();
        assert_eq!(r["confidence"].is_null(), negative, "{r}");
    }
    assert!(v["summary"]["center_error_mm"][0].as_f64().unwrap() < 3.0);
    let o = std::process::Command::new(bin).args(["eval", "/nonexistent"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn a_prefilter_boundary_is_not_a_depth_edge() {
    // A floor tilted away from the camera (z from 0.8 to 1.6 m down the image) cut by a depth range at 1.2 m: the
    // cut is a line of valid pixels next to invalid ones. Judged by itself the filtered floor has an edge there;
    // judged in the unfiltered scene it has none, and a real step in the floor is still found.
    use nozzle_grasp::cloud::{Intrinsics, PointCloud};
    use nozzle_grasp::plan::Prefilter;
    let (w, h) = (120usize, 90usize);
    let intr = Intrinsics { fx: 400.0, fy: 400.0, cx: 59.5, cy: 44.5, width: w, height: h, depth_scale: 0.001 };
    let mut pos = Vec::with_capacity(w * h);
    for v in 0..h {
        // A 20 cm step down (farther) between rows 70 and 71.
        let z = 0.8 + 0.8 * v as f64 / h as f64 + if v > 70 { 0.2 } else { 0.0 };
        for u in 0..w {
            pos.push([
                ((u as f64 - intr.cx) * z / intr.fx) as f32,
                ((v as f64 - intr.cy) * z / intr.fy) as f32,
                z as f32,
            ]);
        }
    }
    let scene = PointCloud { positions: pos, organized: Some((w, h)), intrinsics: Some(intr), ..Default::default() };
    let cut = Prefilter { depth_range_m: Some([0.3, 1.2]), ..Default::default() };
    let (filtered, _) = cut.apply(&scene);
    let alone = segment::edge_points(&filtered);
    let judged = segment::edge_points_seen_in(&filtered, &scene, None);
    assert!(alone.len() > 100, "the cut looks like an edge by itself: {}", alone.len());
    assert!(judged.is_empty(), "{} edge points at the filter's boundary", judged.len());
    let wide = Prefilter { depth_range_m: Some([0.3, 5.0]), ..Default::default() };
    let (all, _) = wide.apply(&scene);
    let step = segment::edge_points_seen_in(&all, &scene, None);
    assert!(step.len() > 100 && step.iter().all(|e| e.toward_far == [0, 1]), "{}", step.len());
}

#[test]
fn the_annulus_spans_hold_every_pixel_near_the_circle_and_scan_as_the_whole_image_does() {
    // A STAR-24C lab frame: a circle near its rim, 4 cm of reach. Every valid pixel whose point lies within the
    // reach of the circle is in a span; the spans are disjoint and in image order; and the edge points of spans
    // covering the whole image are the whole image's.
    let t = models::target("star24c").unwrap();
    let scene = synth::render(&crate::util::lab_scene(&t, 0.75, 0.5, 0.7, (848, 480), 3));
    let cloud = scene.cloud();
    let (w, h) = cloud.organized.unwrap();
    let (centre, axis) = (scene.translation, scene.rotation.column(2).into_owned());
    let (radius, reach) = (t.nozzle.exit_radius, 0.04);
    let spans = segment::annulus_spans(&cloud, &centre, &axis, radius, reach).unwrap();
    let mut inside = vec![false; w * h];
    let mut last = (0, 0);
    for &[v, u0, u1] in &spans {
        assert!((v, u0) >= last && u0 < u1 && u1 <= w, "disjoint, in order: {:?} after {last:?}", (v, u0));
        last = (v, u1);
        inside[v * w + u0..v * w + u1].iter_mut().for_each(|x| *x = true);
    }
    let mut near = 0;
    for (k, p) in cloud.positions.iter().enumerate() {
        let q = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) - centre;
        if !q.iter().all(|x| x.is_finite()) {
            continue;
        }
        let hgt = q.dot(&axis);
        let d = ((q - axis * hgt).norm() - radius).hypot(hgt);
        if d < reach {
            near += 1;
            assert!(inside[k], "pixel {k} at {d} m from the circle is outside the spans");
        }
    }
    assert!(near > 3000, "{near} pixels near the circle");
    let covered = inside.iter().filter(|x| **x).count();
    assert!(covered < w * h / 3, "the spans are the annulus, not the frame: {covered} px");
    let all: Vec<[usize; 3]> = (0..h).map(|v| [v, 0, w]).collect();
    let whole = segment::edge_points(&cloud);
    assert_eq!(segment::edge_points_in_spans(&cloud, &cloud, &all), whole);
    // The annulus's own edge points are the whole image's that lie in its spans.
    let key = |p: &[f32; 3]| p.map(f32::to_bits);
    let in_spans: std::collections::HashSet<[u32; 3]> =
        (0..w * h).filter(|&k| inside[k]).map(|k| key(&cloud.positions[k])).collect();
    let expected: Vec<_> =
        whole.iter().filter(|e| in_spans.contains(&key(&e.p.map(|x| x as f32).into()))).copied().collect();
    assert!(expected.len() > 100, "{} edge points in the annulus", expected.len());
    assert_eq!(segment::edge_points_in_spans(&cloud, &cloud, &spans), expected);
    // Every row cut into pieces of 1 to 40 pixels (several spans a row, each with its own columns, many narrower
    // than the scan's four-pixel lanes): the whole image's points, for the cloud alone and for a prefiltered copy
    // judged against it.
    let mut s: u64 = 3;
    let mut pieces = Vec::new();
    for v in 0..h {
        let mut u = 0;
        while u < w {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let n = 1 + (s >> 33) as usize % 40;
            pieces.push([v, u, (u + n).min(w)]);
            u += n;
        }
    }
    assert_eq!(segment::edge_points_in_spans(&cloud, &cloud, &pieces), whole);
    // One wide span a row (more than half of it: the SIMD lanes' path), its ends different in every row, so that the
    // depth rows a span reads seldom serve the next: the whole image's points within the spans.
    let wide: Vec<[usize; 3]> = (0..h)
        .map(|v| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            [v, (s >> 33) as usize % 150, w - (s >> 40) as usize % 150]
        })
        .collect();
    let in_wide: std::collections::HashSet<[u32; 3]> = wide
        .iter()
        .flat_map(|&[v, u0, u1]| (u0..u1).map(move |u| v * w + u))
        .map(|k| key(&cloud.positions[k]))
        .collect();
    let expected: Vec<_> =
        whole.iter().filter(|e| in_wide.contains(&key(&e.p.map(|x| x as f32).into()))).copied().collect();
    assert!(expected.len() > 1000, "{} edge points in the wide spans", expected.len());
    assert_eq!(segment::edge_points_in_spans(&cloud, &cloud, &wide), expected);
    let mut near = cloud.clone();
    near.positions.iter_mut().filter(|p| p[2] > 1.6).for_each(|p| *p = [f32::NAN; 3]);
    let judged = segment::edge_points_seen_in(&near, &cloud, None);
    assert!(!judged.is_empty() && judged != whole);
    assert_eq!(segment::edge_points_in_spans(&near, &cloud, &pieces), judged);
}

#[test]
fn an_unorganized_cloud_in_any_order_has_the_depth_edges_of_its_image() {
    // The shipped lab frame (nominal D435 848×480 intrinsics, which an unorganized cloud is re-projected with),
    // its valid points shuffled and the image forgotten: the re-projection puts each point back on its pixel, so
    // the edge points are the organized frame's, in image order.
    let organized = nozzle_grasp::cloud::io::read(std::path::Path::new("data/star24c-lab-depth.png"), None).unwrap();
    let mut pts: Vec<[f32; 3]> = organized.positions.iter().copied().filter(nozzle_grasp::cloud::is_finite).collect();
    let mut s: u64 = 7;
    for i in (1..pts.len()).rev() {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        pts.swap(i, (s >> 33) as usize % (i + 1));
    }
    let loose = nozzle_grasp::cloud::PointCloud::from_positions(pts);
    let (a, b) = (segment::edge_points(&organized), segment::edge_points(&loose));
    assert!(a.len() > 1000, "{} edge points", a.len());
    assert_eq!(a, b);
}
