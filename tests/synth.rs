//! Synthetic D435 scenes: determinism, self-consistent ground truth, and the noise model.

use nalgebra::Vector3;
use nozzle_grasp::models;
use nozzle_grasp::synth::{self, Background, SensorModel, SynthParams, label};

fn params(
    target: &str,
    distance: f64,
    tilt_deg: f64,
    closeup: bool,
    background: Background,
    artefacts: bool,
) -> SynthParams {
    SynthParams {
        target: models::target(target).unwrap(),
        distance,
        tilt: tilt_deg.to_radians(),
        tilt_azimuth: 0.7,
        closeup,
        background,
        resolution: (424, 240),
        seed: 11,
        sensor: SensorModel { artefacts, ..Default::default() },
        flaws: Default::default(),
    }
}

#[test]
fn same_seed_same_frame_other_seed_other_noise() {
    let p = params("star24c", 0.7, 30.0, false, Background::Lab, true);
    let (a, b) = (synth::render(&p), synth::render(&p));
    assert_eq!(a.depth, b.depth);
    assert_eq!(a.truth, b.truth);
    let c = synth::render(&SynthParams { seed: 12, ..p });
    assert_ne!(a.depth, c.depth);
}

#[test]
fn clean_points_lie_on_their_labelled_surfaces_and_the_truth_matches_the_pose() {
    for (target, closeup, tilt, profile_bell) in
        [("star24c", false, 40.0, false), ("star13b", true, 25.0, false), ("star48b", false, 15.0, true)]
    {
        let mut p = params(target, if closeup { 0.35 } else { 0.9 }, tilt, closeup, Background::None, false);
        if profile_bell {
            p.target = p.target.with_profile(models::NozzleProfile::Bell).unwrap();
        }
        let s = synth::render(&p);
        let n = &p.target.nozzle;
        let r_out = |z: f64| n.inner_radius(-z) + n.wall_thickness / n.half_angle(-z).cos();
        let mut checked = [0usize; 6];
        for (i, c) in s.clean.iter().enumerate() {
            if !c[0].is_finite() {
                continue;
            }
            let q = s.rotation.transpose() * (Vector3::from(*c) - s.translation);
            let rho = q.xy().norm();
            let err = match s.labels[i] {
                label::INNER => (rho - n.inner_radius(-q.z)).abs(),
                label::OUTER => (rho - r_out(q.z)).abs(),
                label::RIM => {
                    assert!(rho >= n.exit_radius - 1e-6 && rho <= r_out(0.0) + 1e-6, "rim point off the annulus");
                    q.z.abs()
                }
                _ => continue,
            };
            assert!(err < 1e-6, "{target}: label {} off its surface by {err} m", s.labels[i]);
            checked[s.labels[i] as usize] += 1;
        }
        assert!(checked[label::INNER as usize] > 500 && checked[label::RIM as usize] > 20, "{target}: {checked:?}");
        // The truth is the pose: centre = translation (full view), axis = R z, tilt from the optical axis.
        let t = &s.truth;
        let axis = Vector3::from(t.rim.axis);
        assert!((axis - s.rotation.column(2)).norm() < 1e-12);
        assert!((axis.dot(&-Vector3::z()).acos().to_degrees() - tilt).abs() < 1e-9);
        let centre = Vector3::from(t.rim.center);
        assert!((centre - s.translation).norm() < 1e-12);
        if !closeup {
            assert!((centre - Vector3::new(0.0, 0.0, 0.9)).norm() < 1e-12);
        }
        assert_eq!(t.rim.inner_radius, n.exit_radius);
        assert!((t.rim.outer_radius - r_out(0.0)).abs() < 1e-12);
        assert!(t.counts.values().sum::<usize>() > 0);
    }
}

#[test]
fn depth_noise_follows_z_squared_s_over_f_b() {
    // Background pixels of a wall facing the camera, away from depth edges: std(depth − clean) vs z² s/(f B).
    for distance in [0.5, 1.5] {
        let p = SynthParams {
            sensor: SensorModel { dropout_other: 0.0, ..Default::default() },
            ..params("star13b", distance, 10.0, false, Background::Wall, true)
        };
        let s = synth::render(&p);
        let (w, h) = (s.intrinsics.width, s.intrinsics.height);
        let mut res = Vec::new();
        let mut z_wall = 0.0;
        for v in 2..h - 2 {
            for u in 2..w - 2 {
                let i = v * w + u;
                let flat = (-2i64..=2).all(|dv| {
                    (-2i64..=2).all(|du| {
                        s.labels[(v as i64 + dv) as usize * w + (u as i64 + du) as usize] == label::BACKGROUND
                    })
                });
                if !flat || s.depth[i] == 0 {
                    continue;
                }
                z_wall = s.clean[i][2];
                res.push(s.depth[i] as f64 * 0.001 - s.clean[i][2]);
            }
        }
        assert!(res.len() > 10_000, "{}", res.len());
        let mean = res.iter().sum::<f64>() / res.len() as f64;
        let sd = (res.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / res.len() as f64).sqrt();
        let model = z_wall * z_wall * 0.08 / (s.intrinsics.fx * 0.05);
        // Quantisation to 1 mm adds 1/√12 mm in quadrature.
        let expect = (model * model + 0.001f64.powi(2) / 12.0).sqrt();
        eprintln!("wall at {z_wall:.2} m: measured σ {:.2} mm, model {:.2} mm", sd * 1e3, expect * 1e3);
        assert!((sd / expect - 1.0).abs() < 0.10, "σ {sd} vs {expect}");
    }
}

#[test]
fn artefacts_remove_points_near_the_camera_and_at_edges() {
    let clean = synth::render(&params("star24c", 0.7, 30.0, false, Background::Wall, false));
    let noisy = synth::render(&params("star24c", 0.7, 30.0, false, Background::Wall, true));
    let valid = |d: &Vec<u16>| d.iter().filter(|x| **x != 0).count();
    assert!(valid(&noisy.depth) < valid(&clean.depth));
    // Nothing nearer than the minimum depth f B / 126.
    let z_min = noisy.intrinsics.fx * 0.05 / 126.0;
    let near = synth::render(&params("star13b", 0.12, 10.0, false, Background::None, true));
    assert!(near.depth.iter().all(|d| *d == 0 || *d as f64 * 0.001 >= z_min));
}

#[test]
fn an_oval_dented_nozzle_is_drawn_where_its_flaws_put_it() {
    // Clean ray cast of a STAR-24C with 2 % ovality and a 3 mm dent at +y: the lip face's points lie on the ellipse
    // (x semi-axis longer than y), and the inner wall 20 mm down at +y lies 3 mm inside the round wall.
    let mut p = params("star24c", 0.8, 10.0, false, Background::None, false);
    p.flaws.ovality = 0.02;
    p.flaws.dents.push(synth::Dent {
        azimuth: std::f64::consts::FRAC_PI_2,
        below_exit: 0.02,
        depth: 0.003,
        width: 0.03,
    });
    let s = synth::render(&p);
    let t = &p.target.nozzle;
    let (mut rim_x, mut rim_y) = (Vec::new(), Vec::new());
    let mut dent_gap = Vec::new();
    for (i, c) in s.clean.iter().enumerate() {
        if !c[0].is_finite() {
            continue;
        }
        let q = s.rotation.transpose() * (Vector3::from(*c) - s.translation);
        let (rho, th) = (q.xy().norm(), q.y.atan2(q.x));
        if s.labels[i] == label::RIM && q.z.abs() < 1e-4 {
            if th.cos().abs() > 0.995 {
                rim_x.push(rho);
            } else if th.sin().abs() > 0.995 {
                rim_y.push(rho);
            }
        }
        if s.labels[i] == label::INNER && (th - std::f64::consts::FRAC_PI_2).abs() < 0.01 && (q.z + 0.02).abs() < 0.002
        {
            dent_gap.push(t.inner_radius(-q.z) * (1.0 - 0.02) - rho);
        }
    }
    assert!(rim_x.len() > 3 && rim_y.len() > 3 && !dent_gap.is_empty());
    let max = |v: &[f64]| v.iter().cloned().fold(f64::MIN, f64::max);
    let r_out = t.exit_radius + t.wall_thickness / t.exit_half_angle.cos();
    assert!((max(&rim_x) - r_out * 1.02).abs() < 1e-3, "x {} vs {}", max(&rim_x), r_out * 1.02);
    assert!((max(&rim_y) - r_out * 0.98).abs() < 1e-3, "y {} vs {}", max(&rim_y), r_out * 0.98);
    let gap = dent_gap.iter().sum::<f64>() / dent_gap.len() as f64;
    assert!((gap - 0.003).abs() < 5e-4, "dent {gap}");
}

#[test]
fn specular_drop_outs_take_metal_facing_the_camera_only() {
    // A camera looking straight at the lip face from afar (its rays within 5° of the face's normal): with
    // specular drop-outs the rim pixels go, the background does not.
    let base = params("star13b", 1.3, 0.0, false, Background::Wall, true);
    let mut shiny = base.clone();
    shiny.sensor.specular_dropout = 1.0;
    let (a, b) = (synth::render(&base), synth::render(&shiny));
    let n = |s: &synth::Scene, l: u8| s.truth.counts.get(label::NAMES[l as usize]).copied().unwrap_or(0);
    assert!(
        n(&a, label::RIM) > 20 && n(&b, label::RIM) < n(&a, label::RIM) / 10,
        "{:?} {:?}",
        a.truth.counts,
        b.truth.counts
    );
    assert!(n(&b, label::BACKGROUND) as f64 > 0.95 * n(&a, label::BACKGROUND) as f64);
}
