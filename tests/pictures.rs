//! Pictures and batch work: the overlay shows the rim and the gripper where they project, the exported PLY parses
//! back with the gripper in it, the sweep plot is drawn, and batch mode continues past a bad file.

use image::Rgb;
use nalgebra::Vector3;
use nozzle_grasp::cloud::io;
use nozzle_grasp::grasp::collision::gripper_boxes;
use nozzle_grasp::gripper::Gripper;
use nozzle_grasp::models;
use nozzle_grasp::picture::{self, FINGERS, OverlayOptions, RIM};
use nozzle_grasp::plan::{PlanConfig, plan};

fn near(img: &image::RgbImage, x: f32, y: f32, c: Rgb<u8>, r: i64) -> bool {
    (-r..=r).any(|dy| {
        (-r..=r).any(|dx| {
            let (u, v) = (x.round() as i64 + dx, y.round() as i64 + dy);
            u >= 0
                && v >= 0
                && (u as u32) < img.width()
                && (v as u32) < img.height()
                && *img.get_pixel(u as u32, v as u32) == c
        })
    })
}

#[test]
fn overlay_draws_the_rim_and_the_fingers_where_they_project() {
    for (input, target) in [("data/star24c-lab-depth.png", "star24c"), ("data/star13b-closeup.ply", "star13b")] {
        let cloud = io::read(std::path::Path::new(input), None).unwrap();
        let g = Gripper::load("robotiq-2f85").unwrap();
        let p = plan(&cloud, &PlanConfig::new(models::target(target).unwrap(), g.clone())).unwrap();
        let img = picture::overlay(&cloud, &p, &g, &OverlayOptions { depth_range: None });
        let cam = picture::camera_for(&cloud);
        assert_eq!((img.width() as usize, img.height() as usize), (cam.width, cam.height), "{input}");
        // The rim colour lies on the projected rim (on most of it: the fingers may cover some).
        let mut on = 0;
        let mut total = 0;
        for k in 0..72 {
            let a = k as f64 * std::f64::consts::TAU / 72.0;
            if let Some((x, y)) = picture::project(&cam, &p.rim.mid_point(a))
                && x >= 0.0
                && y >= 0.0
                && x < img.width() as f32
                && y < img.height() as f32
            {
                total += 1;
                on += near(&img, x, y, RIM, 2) as usize;
            }
        }
        assert!(total > 10 && on * 10 >= total * 8, "{input}: rim colour at {on} of {total} projected rim points");
        // The finger colour at the projected corners of the top grasp's finger boxes.
        let top = &p.grasps[0];
        let pose = top.pose.isometry();
        let boxes = gripper_boxes(&g, p.rim.wall_thickness, 0.0, None, 0.0);
        let mut hits = 0;
        for b in boxes.iter().filter(|b| b.part != "palm") {
            for w in b.corners(&pose) {
                let (x, y) = picture::project(&cam, &w).unwrap();
                hits += near(&img, x, y, FINGERS, 2) as usize;
            }
        }
        assert!(hits >= 8, "{input}: finger colour at {hits} of 16 projected finger corners");
        // Not blank: the depth colours vary.
        let distinct: std::collections::HashSet<[u8; 3]> = img.pixels().step_by(97).map(|p| p.0).collect();
        assert!(distinct.len() > 50, "{input}: only {} colours", distinct.len());
    }
}

#[test]
fn exported_ply_parses_back_with_the_gripper_in_place() {
    let cloud = io::read(std::path::Path::new("data/star13b-cone-depth.png"), None).unwrap();
    let g = Gripper::load("robotiq-2f85-sphere10").unwrap();
    let p = plan(&cloud, &PlanConfig::new(models::target("star13b").unwrap(), g.clone())).unwrap();
    let scene = picture::scene_cloud(&cloud, &p, &g, 0.002);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scene.ply");
    io::write_ply(&path, &scene, &[]).unwrap();
    let back = io::read(&path, None).unwrap();
    assert_eq!(back.len(), scene.len());
    assert!(back.len() > cloud.valid_count() + 1000);
    let colours = back.colors.expect("colours survive");
    let tcp = Vector3::from(p.grasps[0].pose.position);
    let finger_pts: Vec<_> = back
        .positions
        .iter()
        .zip(&colours)
        .filter(|(_, c)| **c == [255, 40, 200])
        .map(|(p, _)| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        .collect();
    assert!(!finger_pts.is_empty());
    assert!(finger_pts.iter().all(|q| (q - tcp).norm() < 0.1), "fingers sit at the TCP");
}

#[test]
fn sweep_plot_has_one_panel_per_parameter_and_draws_the_curves() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep.png");
    let bin = env!("CARGO_BIN_EXE_nozzle-grasp");
    let o = std::process::Command::new(bin).args(["sweep", "--plot"]).arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = image::open(&out).unwrap().to_rgb8();
    assert_eq!((img.width(), img.height()), (1260, 680), "3 × 2 panels");
    let blue = img.pixels().filter(|p| p.0 == [0, 0, 255]).count();
    let red = img.pixels().filter(|p| p.0 == [255, 0, 0]).count();
    assert!(blue > 2000 && red > 50, "curves {blue}, nominal marks {red}");
}

#[test]
fn batch_plan_goes_past_a_bad_file_and_reports_every_input() {
    let dir = tempfile::tempdir().unwrap();
    for f in ["star13b-cone-depth.png", "star13b-cone-intrinsics.json", "star13b-closeup.ply"] {
        std::fs::copy(format!("data/{f}"), dir.path().join(f)).unwrap();
    }
    std::fs::write(dir.path().join("broken.ply"), b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n")
        .unwrap();
    let bin = env!("CARGO_BIN_EXE_nozzle-grasp");
    let pics = dir.path().join("pics");
    let o = std::process::Command::new(bin)
        .args(["plan", "--target", "star13b", "--json", "-", "--image"])
        .arg(&pics)
        .arg(dir.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "a bad input fails the batch: {err}");
    let lines: Vec<serde_json::Value> =
        String::from_utf8_lossy(&o.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 3, "one JSON line per input");
    assert_eq!(lines.iter().filter(|v| !v["grasps"].as_array().unwrap().is_empty()).count(), 2);
    assert!(
        lines.iter().any(|v| v["error"]["stage"] == "read" && v["input"].as_str().unwrap().ends_with("broken.ply"))
    );
    assert!(err.contains("3 inputs: 2 with a grasp, 1 bad input") && err.contains("broken.ply"), "{err}");
    assert!(pics.join("star13b-cone-depth.png").exists() && pics.join("star13b-closeup.png").exists());
    // -q: nothing on stderr but the errors, the JSON unchanged; no progress bar when piped.
    let o = std::process::Command::new(bin)
        .args(["-q", "plan", "--target", "star13b", "--json", "-"])
        .arg(dir.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("inputs:") && err.contains("error: ") && err.lines().count() == 1, "{err}");
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 3);
}

#[test]
fn a_failed_plan_still_draws_what_it_saw_and_what_rejected_it() {
    // A real indoor frame with no container (../shared/real/negatives): no rim, exit 4, and with --image a picture
    // of the frame with its depth-edge points (light grey) and the rejected hypotheses (cyan).
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fail.png");
    let bin = env!("CARGO_BIN_EXE_nozzle-grasp");
    let o = std::process::Command::new(bin)
        .args(["plan", "../shared/real/negatives/capture0001.pcd", "--target", "star13b", "--image"])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(4), "{err}");
    let img = image::open(&out).expect("a picture on failure").to_rgb8();
    let near = |p: &image::Rgb<u8>, c: [u8; 3]| (0..3).all(|k| (p.0[k] as i32 - c[k] as i32).abs() < 40);
    let edges = img.pixels().filter(|p| near(p, [235, 235, 235])).count();
    let rejected = img.pixels().filter(|p| near(p, [0, 230, 255])).count();
    assert!(edges > 1000 && rejected > 50, "edge pixels {edges}, hypothesis pixels {rejected}");
}
