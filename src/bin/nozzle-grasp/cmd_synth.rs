//! `synth`: a synthetic D435 frame with ground truth (a nozzle, or a distractor scene).

use super::*;

/// PREFIX-depth.png and PREFIX-intrinsics.json of a rendered scene.
pub(crate) fn write_depth(prefix: &str, scene: &nozzle_grasp::synth::Scene) -> Result<(), Failure> {
    let i = &scene.intrinsics;
    nozzle_grasp::cloud::io::write_depth_png(
        Path::new(&format!("{prefix}-depth.png")),
        &scene.depth,
        i.width,
        i.height,
    )?;
    let path = format!("{prefix}-intrinsics.json");
    let intr = serde_json::to_string_pretty(i).expect("serialisable");
    std::fs::write(&path, intr).map_err(|e| input_failure(format!("{path}: cannot write: {e}")))?;
    Ok(())
}

pub(crate) fn parse_dents(v: &[String]) -> Result<Vec<nozzle_grasp::synth::Dent>, Failure> {
    v.iter()
        .map(|d| {
            let x: Vec<f64> = d.split(':').filter_map(|x| x.trim().parse().ok()).collect();
            match x[..] {
                [az, below, depth, width] if below >= 0.0 && depth.abs() < 0.05 && width > 0.0 => {
                    Ok(nozzle_grasp::synth::Dent { azimuth: az.to_radians(), below_exit: below, depth, width })
                }
                _ => Err(input_failure(format!(
                    "--dent {d}: expected AZIMUTH_DEG:BELOW_EXIT_M:DEPTH_M:WIDTH_M (below ≥ 0, |depth| < 0.05 m, width > 0)"
                ))),
            }
        })
        .collect()
}

pub(crate) fn run_synth(a: SynthArgs) -> Result<(), Failure> {
    use nozzle_grasp::cloud;
    use nozzle_grasp::models::NozzleProfile;
    use nozzle_grasp::synth::{self, SensorModel, SynthParams};
    use rand::{Rng, SeedableRng};
    let mut target = models::target(&a.target)?;
    if let Some(p) = a.profile {
        let profile = match p {
            ProfileArg::Bell => NozzleProfile::Bell,
            ProfileArg::Cone => NozzleProfile::Cone,
        };
        target = target.with_profile(profile).map_err(|e| input_failure(format!("--profile: {e}")))?;
    }
    if a.wall_thickness.is_some_and(|w| !(w > 0.0 && w < 0.1)) {
        return Err(input_failure("--wall-thickness must be in (0, 0.1) m".into()));
    }
    target = target
        .with_contour(a.wall_thickness, a.exit_angle_deg.map(f64::to_radians))
        .map_err(|e| input_failure(format!("--wall-thickness/--exit-angle-deg: {e}")))?;
    let resolution = match a.resolution.as_str() {
        "848x480" => (848, 480),
        "1280x720" => (1280, 720),
        other => return Err(input_failure(format!("--resolution: expected 848x480 or 1280x720, got '{other}'"))),
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(a.seed ^ 0x5eed);
    let re = target.nozzle.exit_radius;
    let distance = a
        .distance
        .unwrap_or_else(|| if a.closeup { rng.random_range(0.3..0.5) } else { re * rng.random_range(2.5..5.0) });
    let tilt = a.tilt_deg.unwrap_or_else(|| rng.random_range(5.0..55.0));
    if a.ovality.is_some_and(|e| !(-0.1..0.1).contains(&e))
        || a.specular_dropout.is_some_and(|r| !(0.0..=1.0).contains(&r))
    {
        return Err(input_failure("--ovality must be within ±0.1 and --specular-dropout within [0, 1]".into()));
    }
    if !(distance > 0.0 && distance.is_finite() && (0.0..=85.0).contains(&tilt)) {
        return Err(input_failure("--distance must be positive and --tilt-deg within [0, 85]".into()));
    }
    let params = SynthParams {
        target,
        distance,
        tilt: tilt.to_radians(),
        tilt_azimuth: rng.random_range(0.0..std::f64::consts::TAU),
        closeup: a.closeup,
        background: a.background,
        resolution,
        seed: a.seed,
        sensor: SensorModel {
            artefacts: !a.clean,
            specular_dropout: a.specular_dropout.unwrap_or(0.0),
            ..Default::default()
        },
        flaws: synth::Flaws { ovality: a.ovality.unwrap_or(0.0), dents: parse_dents(&a.dent)? },
    };
    let prefix = a.output.to_string_lossy().to_string();
    if let Some(kind) = a.scene {
        let scene = synth::render_distractor(kind, &params);
        let mut cloud = scene.cloud();
        cloud::filter::remove_invalid(&mut cloud);
        cloud::io::write_ply(Path::new(&format!("{prefix}.ply")), &cloud, &[])?;
        write_depth(&prefix, &scene)?;
        let truth = serde_json::json!({ "negative": kind, "rim": null, "target": params.target.name,
            "note": "a circular edge but no open nozzle: a planner must find no rim", "distance": distance,
            "tilt_deg": tilt, "seed": a.seed, "intrinsics": scene.intrinsics });
        std::fs::write(format!("{prefix}.negative.json"), serde_json::to_string_pretty(&truth).expect("json"))
            .map_err(|e| input_failure(format!("{prefix}.negative.json: cannot write: {e}")))?;
        println!(
            "{prefix}: {kind:?} sized for {} at {distance:.3} m, tilt {tilt:.1} deg: {} points",
            params.target.name,
            cloud.len()
        );
        return Ok(());
    }
    let scene = synth::render(&params);
    let mut cloud = scene.cloud();
    let organized = cloud.clone();
    cloud::filter::remove_invalid(&mut cloud);
    let ply = PathBuf::from(format!("{prefix}.ply"));
    cloud::io::write_ply(&ply, &cloud, &[])?;
    if a.pcd {
        cloud::io::write_pcd(Path::new(&format!("{prefix}.pcd")), &organized)?;
    }
    if a.png {
        write_depth(&prefix, &scene)?;
    }
    let truth_path = format!("{prefix}.truth.json");
    std::fs::write(&truth_path, serde_json::to_string_pretty(&scene.truth).expect("serialisable"))
        .map_err(|e| input_failure(format!("{truth_path}: cannot write: {e}")))?;
    println!(
        "{}: {} at {:.3} m, tilt {:.1} deg{}: {} points {:?}; wrote {}",
        prefix,
        scene.truth.target,
        distance,
        tilt,
        if a.closeup { ", close-up" } else { "" },
        cloud.len(),
        scene.truth.counts,
        ply.display()
    );
    Ok(())
}
