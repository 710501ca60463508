//! `synth`: a synthetic D435 frame with ground truth (a nozzle, or a distractor scene).

use super::*;

pub(crate) fn run_synth(a: SynthArgs) -> Result<(), Failure> {
    use nozzle_grasp::models::NozzleProfile;
    use nozzle_grasp::synth::{self, SceneRequest};
    let request = SceneRequest {
        profile: a.profile.map(|p| match p {
            ProfileArg::Bell => NozzleProfile::Bell,
            ProfileArg::Cone => NozzleProfile::Cone,
        }),
        wall_thickness: a.wall_thickness,
        exit_angle_deg: a.exit_angle_deg,
        resolution: a.resolution,
        closeup: a.closeup,
        distance: a.distance,
        tilt_deg: a.tilt_deg,
        background: a.background,
        seed: a.seed,
        clean: a.clean,
        ovality: a.ovality,
        specular_dropout: a.specular_dropout,
        dents: a.dent,
    };
    let params = request.resolve(&models::target(&a.target)?).map_err(|e| input_failure(e.to_string()))?;
    let prefix = a.output.to_string_lossy().to_string();
    let written = synth::write_scene(&params, a.scene, &prefix, a.pcd, a.png)?;
    let (d, tilt) = (params.distance, params.tilt.to_degrees());
    match &written.truth {
        None => println!(
            "{prefix}: {:?} sized for {} at {d:.3} m, tilt {tilt:.1} deg: {} points",
            a.scene.expect("a scene without truth is a distractor"),
            params.target.name,
            written.points
        ),
        Some(truth) => println!(
            "{prefix}: {} at {d:.3} m, tilt {tilt:.1} deg{}: {} points {:?}; wrote {}",
            truth.target,
            if a.closeup { ", close-up" } else { "" },
            written.points,
            truth.counts,
            written.files[0].display()
        ),
    }
    Ok(())
}
