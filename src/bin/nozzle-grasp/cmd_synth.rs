//! `synth`: a synthetic D435 frame with ground truth (a nozzle, or a distractor scene).

use super::*;

pub(crate) fn run_synth(a: SynthArgs) -> Result<(), Failure> {
    use nozzle_grasp::cloud;
    use nozzle_grasp::models::NozzleProfile;
    use nozzle_grasp::synth::{self, SensorModel, SynthParams};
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
    let (distance, tilt, tilt_azimuth) = synth::seeded_view(&target, a.closeup, a.seed, a.distance, a.tilt_deg);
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
        tilt_azimuth,
        closeup: a.closeup,
        background: a.background,
        resolution,
        seed: a.seed,
        sensor: SensorModel {
            artefacts: !a.clean,
            specular_dropout: a.specular_dropout.unwrap_or(0.0),
            ..Default::default()
        },
        flaws: synth::Flaws {
            ovality: a.ovality.unwrap_or(0.0),
            dents: a
                .dent
                .iter()
                .map(|d| d.parse())
                .collect::<Result<_, _>>()
                .map_err(|e| input_failure(format!("{e}")))?,
        },
    };
    let prefix = a.output.to_string_lossy().to_string();
    if let Some(kind) = a.scene {
        let scene = synth::render_distractor(kind, &params);
        let mut cloud = scene.cloud();
        cloud::filter::remove_invalid(&mut cloud);
        cloud::io::write_ply(Path::new(&format!("{prefix}.ply")), &cloud, &[])?;
        scene.write_depth(&prefix)?;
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
        scene.write_depth(&prefix)?;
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
