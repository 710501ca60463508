//! `ik`: every closed-form inverse-kinematics solution of a pose.

use super::*;

pub(crate) fn run_ik(a: IkArgs) -> Result<(), Failure> {
    let setup = a.setup.as_deref().map(Setup::load).transpose()?;
    let mut robot = match (&a.robot, &setup) {
        (Some(r), _) => Robot::load(r)?,
        (None, Some(s)) => s.robot.clone(),
        (None, None) => Robot::load("ur5")?,
    };
    if let (Some(_), Some(s)) = (&a.robot, &setup) {
        robot.tool = s.robot.tool;
        robot.joint_limits = s.robot.joint_limits;
    }
    let spec = PoseSpec {
        translation: [a.position[0], a.position[1], a.position[2]],
        quaternion_xyzw: [a.quaternion[0], a.quaternion[1], a.quaternion[2], a.quaternion[3]],
    };
    let pose = spec.to_isometry().map_err(|e| input_failure(format!("--quaternion/--position: {e}")))?;
    let in_base = match (a.frame, &setup) {
        (Frame::Base, _) => pose,
        (Frame::Camera, Some(s)) => s.camera_to_base * pose,
        (Frame::Camera, None) => {
            return Err(input_failure("--frame camera needs --setup for the camera-to-base extrinsics".into()));
        }
    };
    // Without a setup the pose is the flange's; with one it is the TCP's.
    let flange = if setup.is_some() { in_base * robot.tool.inverse() } else { in_base };
    match robot.ik(&flange.to_homogeneous(), &[0.0; 6]) {
        Ok(sols) => {
            if a.json {
                let v = serde_json::json!({
                    "robot": robot.name,
                    "frame": if setup.is_some() { "tcp in base" } else { "flange (tool0) in base" },
                    "solutions": sols,
                });
                println!("{}", serde_json::to_string_pretty(&v).expect("serialisable"));
            } else {
                println!(
                    "{}: {} solution(s) for the {} pose",
                    robot.name,
                    sols.len(),
                    if setup.is_some() { "TCP" } else { "flange (tool0)" }
                );
                for s in &sols {
                    let j: Vec<String> = s.joints.iter().map(|x| format!("{x:9.5}")).collect();
                    let sing = s.singularity.map(|x| format!("  singular: {x:?}")).unwrap_or_default();
                    println!(
                        "  branch {}: joints (rad) [{}]  residual {:.1e}  manipulability {:.4}{sing}",
                        s.branch,
                        j.join(","),
                        s.residual,
                        s.manipulability
                    );
                }
            }
            Ok(())
        }
        Err(e) => Err(Failure { message: format!("{}: pose unreachable: {e}", robot.name), code: EXIT_UNREACHABLE }),
    }
}
