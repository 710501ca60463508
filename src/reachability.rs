//! Setups (robot, target, camera-to-base extrinsics, grasp ranges) and the reachability of a grasp: IK of the grasp
//! and of its pre-grasp on the same branch, a feasible straight approach between them, and a ranking score.

use std::path::Path;

use nalgebra::{Isometry3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::InputError;
use crate::kinematics::{IkSolution, PoseSpec, Robot, Unreachable};

pub use crate::models::SETUPS;

/// Where [`testbed_for_view`] puts the target's rim centre in the robot base frame (m): 0.55 m in front of the base
/// and 0.2 m above it, inside the UR5's reach, where the testbed's target arm holds the mock-up (nominal).
pub const TESTBED_RIM_IN_BASE: [f64; 3] = [0.55, 0.0, 0.2];

/// The testbed setup (`models/setups/testbed.toml`) with its camera moved so that a rim seen at `rim_centre`
/// (camera frame, m) sits at [`TESTBED_RIM_IN_BASE`]: the camera keeps the testbed's orientation (optical z along
/// the base's +x), only its position changes; `target` names the target model. Returned as the setup file's TOML,
/// for a sample's `PREFIX-setup.toml`.
pub fn testbed_for_view(rim_centre: [f64; 3], target: &str) -> String {
    let text = SETUPS[0].1;
    let mut v: toml::Table = toml::from_str(text).expect("the shipped testbed setup is valid (checked by tests)");
    let q = v["camera_to_base"]["quaternion_xyzw"].as_array().expect("quaternion_xyzw");
    let q: Vec<f64> = q.iter().map(|x| x.as_float().expect("a number")).collect();
    let rot = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]));
    let t = Vector3::from(TESTBED_RIM_IN_BASE) - rot * Vector3::from(rim_centre);
    let round = |x: f64| (x * 1e6).round() / 1e6;
    v["camera_to_base"]["translation"] = toml::Value::Array(t.iter().map(|&x| toml::Value::Float(round(x))).collect());
    v["name"] = toml::Value::String("STAR LAB testbed, placed for this sample's view".into());
    v["target"] = toml::Value::String(target.into());
    format!(
        "# The testbed setup with the camera placed so that this view's rim centre lies {:?} m from the robot base\n\
         # (written by `nozzle-grasp synth`; the camera keeps the testbed's orientation).\n{}",
        TESTBED_RIM_IN_BASE,
        toml::to_string(&v).expect("a TOML table serialises")
    )
}

/// The pull direction used for the alignment criterion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum Pull {
    /// From the grasp point toward the robot base origin.
    ToBase,
    /// A fixed direction in the base frame (unit).
    Direction(Vector3<f64>),
}

/// A work cell: which robot, target and gripper, where the camera is, and the grasp ranges.
#[derive(Debug, Clone, PartialEq)]
pub struct Setup {
    /// Display name.
    pub name: String,
    /// The robot, with the setup's joint limits and tool (flange → TCP) applied.
    pub robot: Robot,
    /// Target model name or path.
    pub target: String,
    /// Gripper model name.
    pub gripper: String,
    /// Pose of the camera optical frame in the base frame (x_base = T · x_camera).
    pub camera_to_base: Isometry3<f64>,
    /// Gripper yaw range ψ (rad).
    pub psi_range: [f64; 2],
    /// Pre-grasp offset back along the approach (m).
    pub pregrasp_offset: f64,
    /// The pull direction.
    pub pull: Pull,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GraspFile {
    #[serde(default = "default_psi")]
    psi_range_deg: [f64; 2],
    #[serde(default = "default_offset")]
    pregrasp_offset: f64,
    #[serde(default)]
    pull: Option<PullFile>,
}

fn default_psi() -> [f64; 2] {
    crate::models::defaults::PSI_RANGE_DEG
}
fn default_offset() -> f64 {
    crate::models::defaults::PREGRASP_OFFSET_M
}

#[derive(Deserialize)]
#[serde(untagged)]
enum PullFile {
    Named(String),
    Vector([f64; 3]),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SetupFile {
    name: String,
    robot: String,
    target: String,
    gripper: String,
    joint_limits_deg: Option<[[f64; 2]; 6]>,
    tool: Option<PoseSpec>,
    camera_to_base: PoseSpec,
    grasp: Option<GraspFile>,
}

impl Setup {
    /// Loads a shipped setup (`testbed`) or a setup TOML file.
    pub fn load(name_or_path: &str) -> Result<Self, InputError> {
        crate::models::load_model(
            "setup",
            "setups",
            SETUPS,
            name_or_path,
            |n| n.trim().to_ascii_lowercase(),
            Self::from_toml,
        )
    }

    /// The default setup: the paper's testbed.
    pub fn default_setup() -> Self {
        Self::load("testbed").expect("the shipped testbed setup is valid (checked by tests)")
    }

    /// The pull direction (unit, base frame) for a grasp at `tcp_in_base`: toward the base origin, or the setup's
    /// fixed direction; straight back along the approach when the TCP is at the base origin.
    pub fn pull_direction(&self, tcp_in_base: &Isometry3<f64>) -> Vector3<f64> {
        match self.pull {
            Pull::ToBase => (-tcp_in_base.translation.vector)
                .try_normalize(1e-12)
                .unwrap_or_else(|| -(tcp_in_base.rotation * Vector3::z())),
            Pull::Direction(d) => d,
        }
    }

    /// Parses a setup TOML (`path` names it in errors).
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, InputError> {
        let f: SetupFile = toml::from_str(text).map_err(|e| InputError::invalid(path, e.to_string()))?;
        let bad = |m: String| InputError::invalid(path, m);
        let mut robot = Robot::load(&f.robot).map_err(|e| bad(format!("robot: {e}")))?;
        if let Some(limits) = f.joint_limits_deg {
            robot.joint_limits = crate::kinematics::joint_limits_from_deg(&limits).map_err(|e| bad(e.0))?;
        }
        if let Some(t) = f.tool {
            robot.tool = t.to_isometry().map_err(|e| bad(format!("tool: {e}")))?;
        }
        let camera_to_base = f.camera_to_base.to_isometry().map_err(|e| bad(format!("camera_to_base: {e}")))?;
        let g = f.grasp.unwrap_or(GraspFile {
            psi_range_deg: default_psi(),
            pregrasp_offset: default_offset(),
            pull: None,
        });
        if !(g.psi_range_deg[0] <= g.psi_range_deg[1] && g.psi_range_deg.iter().all(|a| a.abs() <= 90.0)) {
            return Err(bad("grasp.psi_range_deg must be [min, max] within [-90, 90]".into()));
        }
        if !(g.pregrasp_offset.is_finite() && g.pregrasp_offset >= 0.0) {
            return Err(bad("grasp.pregrasp_offset must be >= 0 (m)".into()));
        }
        let pull = match g.pull {
            None => Pull::ToBase,
            Some(PullFile::Named(n)) if n == "to-base" => Pull::ToBase,
            Some(PullFile::Named(n)) => {
                return Err(bad(format!("grasp.pull: expected \"to-base\" or [x, y, z], got \"{n}\"")));
            }
            Some(PullFile::Vector(v)) => {
                let v = Vector3::from(v);
                if v.norm().is_nan() || v.norm() <= 1e-9 {
                    return Err(bad("grasp.pull must be a non-zero vector".into()));
                }
                Pull::Direction(v.normalize())
            }
        };
        Ok(Self {
            name: f.name,
            robot,
            target: f.target,
            gripper: f.gripper,
            camera_to_base,
            psi_range: g.psi_range_deg.map(f64::to_radians),
            pregrasp_offset: g.pregrasp_offset,
            pull,
        })
    }
}

/// Why a grasp is unreachable: the last obstacle met on the best branch tried. Serialised as its message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UnreachableReason {
    /// No IK solution of the grasp pose itself.
    #[error("grasp pose: {0}")]
    GraspPose(Unreachable),
    /// The grasp pose is reached only near a singularity.
    #[error("the grasp pose is singular (manipulability {manipulability:.1e})")]
    GraspSingular {
        /// Its manipulability.
        manipulability: f64,
    },
    /// A point of the approach has no IK solution.
    #[error("approach at {back_m:.3} m from the grasp: {ik}")]
    Approach {
        /// Distance back from the grasp along the approach (m).
        back_m: f64,
        /// Why.
        ik: Unreachable,
    },
    /// The approach leaves the joint limits.
    #[error("approach at {back_m:.3} m from the grasp leaves the joint limits")]
    ApproachJointLimits {
        /// Distance back from the grasp (m).
        back_m: f64,
    },
    /// The approach flips the arm's configuration (a joint jumps).
    #[error("approach at {back_m:.3} m flips the arm's configuration (joint step {jump_rad:.2} rad)")]
    ApproachFlips {
        /// Distance back from the grasp (m).
        back_m: f64,
        /// The largest joint step (rad).
        jump_rad: f64,
    },
    /// The approach passes a singularity.
    #[error("approach at {back_m:.3} m passes a singularity (manipulability {manipulability:.1e})")]
    ApproachSingular {
        /// Distance back from the grasp (m).
        back_m: f64,
        /// Its manipulability.
        manipulability: f64,
    },
}

/// The kinds of [`UnreachableReason`], for counting rejections.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum UnreachableKind {
    /// Grasp pose out of reach or outside the joint limits.
    GraspPose,
    /// A singularity at the grasp or on the approach.
    Singularity,
    /// The approach flips the configuration.
    Flips,
    /// The approach out of reach or outside the joint limits.
    Approach,
}

impl std::fmt::Display for UnreachableKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::GraspPose => "grasp pose out of reach or joint limits",
            Self::Singularity => "singularity at the grasp or on the approach",
            Self::Flips => "approach flips the arm configuration",
            Self::Approach => "approach out of reach or joint limits",
        })
    }
}

impl Serialize for UnreachableKind {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl UnreachableReason {
    /// Its kind.
    pub fn kind(&self) -> UnreachableKind {
        match self {
            Self::GraspPose(_) => UnreachableKind::GraspPose,
            Self::GraspSingular { .. } | Self::ApproachSingular { .. } => UnreachableKind::Singularity,
            Self::ApproachFlips { .. } => UnreachableKind::Flips,
            Self::Approach { .. } | Self::ApproachJointLimits { .. } => UnreachableKind::Approach,
        }
    }
}

impl Serialize for UnreachableReason {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// Reachability of one grasp.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Reachability {
    /// Grasp and pre-grasp reachable on one branch with a feasible straight approach.
    pub reachable: bool,
    /// Why not, when not.
    pub reason: Option<UnreachableReason>,
    /// Joint angles at the grasp (rad).
    pub joints: Option<[f64; 6]>,
    /// Joint angles at the pre-grasp (rad).
    pub pregrasp_joints: Option<[f64; 6]>,
    /// Smallest manipulability along the approach (grasp and pre-grasp included).
    pub manipulability: f64,
    /// Smallest joint-limit margin along the approach (rad).
    pub joint_margin: f64,
    /// Angle between the pull direction and the retreat direction (−approach) (degrees); 0 = a straight pull.
    pub alignment_deg: f64,
    /// Ranking score in [0, 1]; see [`reachability_score`].
    pub score: f64,
}

/// Manipulability at which the score's manipulability factor saturates (m³): about a third of the UR5's best.
pub const MANIPULABILITY_REF: f64 = 0.02;
/// Joint margin at which the score's margin factor saturates (rad).
pub const MARGIN_REF: f64 = 0.5;
/// Manipulability below which the approach counts as passing through a singularity (m³).
pub const MANIPULABILITY_MIN: f64 = 1e-4;
/// Intermediate points checked along the straight approach.
pub const APPROACH_STEPS: usize = 10;
/// Largest joint step allowed between consecutive approach points (rad): larger means a branch flip.
pub const MAX_JOINT_STEP: f64 = 0.5;

/// The ranking score in [0, 1]: the geometric mean of min(1, w/w_ref), min(1, margin/margin_ref) and
/// (1 + cos α)/2 with α the alignment angle, or 0 when unreachable. Each factor is 1 at its best.
pub fn reachability_score(manipulability: f64, joint_margin: f64, alignment_rad: f64) -> f64 {
    let m = (manipulability / MANIPULABILITY_REF).clamp(0.0, 1.0);
    let l = (joint_margin / MARGIN_REF).clamp(0.0, 1.0);
    let a = (1.0 + alignment_rad.cos()) / 2.0;
    (m * l * a).cbrt()
}

fn unreachable(reason: UnreachableReason, alignment_deg: f64) -> Reachability {
    Reachability {
        reachable: false,
        reason: Some(reason),
        joints: None,
        pregrasp_joints: None,
        manipulability: 0.0,
        joint_margin: 0.0,
        alignment_deg,
        score: 0.0,
    }
}

/// Reachability of a TCP grasp pose given in the base frame (z of the pose = approach direction).
///
/// For each IK solution of the grasp: the pre-grasp (`offset` back along the approach) and
/// [`APPROACH_STEPS`] points between must have solutions that continue it (the nearest in joint space, joint steps
/// below [`MAX_JOINT_STEP`], i.e. the same configuration branch), within the limits and with manipulability above
/// [`MANIPULABILITY_MIN`]. The feasible solution with the best score is chosen.
pub fn grasp_reachability(setup: &Setup, tcp_in_base: &Isometry3<f64>) -> Reachability {
    let robot = &setup.robot;
    let approach = tcp_in_base.rotation * Vector3::z();
    let pull = setup.pull_direction(tcp_in_base);
    let alignment = pull.dot(&(-approach)).clamp(-1.0, 1.0).acos();
    let alignment_deg = alignment.to_degrees();
    let flange = |tcp: &Isometry3<f64>| (tcp * robot.tool.inverse()).to_homogeneous();
    let sols: Vec<IkSolution> = match robot.ik(&flange(tcp_in_base), &[0.0; 6]) {
        Ok(s) => s,
        Err(e) => return unreachable(UnreachableReason::GraspPose(e), alignment_deg),
    };
    let mut best: Option<Reachability> = None;
    // The IK returned solutions, so the first branch tried sets a reason before any is left unreachable.
    let mut last_reason = UnreachableReason::GraspPose(Unreachable::JointLimits);
    'branch: for s in &sols {
        let mut prev = s.joints;
        let mut w_min = s.manipulability;
        let mut margin = robot.joint_limit_margin(&s.joints);
        for k in 1..=APPROACH_STEPS {
            let back = setup.pregrasp_offset * k as f64 / APPROACH_STEPS as f64;
            let mut pose = *tcp_in_base;
            pose.translation.vector -= approach * back;
            // Continuity: the solution nearest the previous joints (the branch labels of the closed form are not
            // continuous across every pose, the joint path is).
            let dist = |c: &IkSolution| c.joints.iter().zip(&prev).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            let step = match robot.ik(&flange(&pose), &prev) {
                Ok(v) => v.into_iter().min_by(|a, b| dist(a).total_cmp(&dist(b))),
                Err(Unreachable::JointLimits) => None,
                Err(e) => {
                    last_reason = UnreachableReason::Approach { back_m: back, ik: e };
                    continue 'branch;
                }
            };
            let Some(c) = step else {
                last_reason = UnreachableReason::ApproachJointLimits { back_m: back };
                continue 'branch;
            };
            let jump = c.joints.iter().zip(&prev).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            if jump > MAX_JOINT_STEP {
                last_reason = UnreachableReason::ApproachFlips { back_m: back, jump_rad: jump };
                continue 'branch;
            }
            if c.manipulability < MANIPULABILITY_MIN {
                last_reason = UnreachableReason::ApproachSingular { back_m: back, manipulability: c.manipulability };
                continue 'branch;
            }
            w_min = w_min.min(c.manipulability);
            margin = margin.min(robot.joint_limit_margin(&c.joints));
            prev = c.joints;
        }
        if s.manipulability < MANIPULABILITY_MIN {
            last_reason = UnreachableReason::GraspSingular { manipulability: s.manipulability };
            continue;
        }
        let score = reachability_score(w_min, margin, alignment);
        if best.as_ref().is_none_or(|b| score > b.score) {
            best = Some(Reachability {
                reachable: true,
                reason: None,
                joints: Some(s.joints),
                pregrasp_joints: Some(prev),
                manipulability: w_min,
                joint_margin: margin,
                alignment_deg,
                score,
            });
        }
    }
    best.unwrap_or_else(|| unreachable(last_reason, alignment_deg))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, UnitQuaternion};

    #[test]
    fn testbed_setup_loads_with_camera_looking_along_base_x() {
        let s = Setup::default_setup();
        assert_eq!(s.robot.name, "UR5");
        let z_cam = s.camera_to_base.rotation * Vector3::z();
        let y_cam = s.camera_to_base.rotation * Vector3::y();
        assert!((z_cam - Vector3::x()).norm() < 1e-9, "{z_cam}");
        assert!((y_cam + Vector3::z()).norm() < 1e-9, "optical y is down: {y_cam}");
        assert!((s.robot.tool.translation.vector.z - 0.15).abs() < 1e-12);
        assert_eq!(s.psi_range, [-30f64.to_radians(), 30f64.to_radians()]);
    }

    #[test]
    fn a_grasp_in_front_of_the_robot_is_reachable_and_one_behind_the_wall_is_not() {
        let s = Setup::default_setup();
        // TCP 0.7 m in front of the base, 0.3 m up, approaching along +x (away from the base).
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
            0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0,
        )));
        let pose = Isometry3::from_parts(nalgebra::Translation3::new(0.7, 0.1, 0.3), rot);
        let r = grasp_reachability(&s, &pose);
        assert!(r.reachable, "{:?}", r.reason);
        assert!(r.score > 0.0 && r.score <= 1.0);
        assert!(r.alignment_deg < 25.0, "{}", r.alignment_deg);
        let j = r.joints.unwrap();
        let fk = s.robot.fk_isometry(&j) * s.robot.tool;
        assert!((fk.translation.vector - pose.translation.vector).norm() < 1e-9);
        let far = Isometry3::from_parts(nalgebra::Translation3::new(2.5, 0.0, 0.3), rot);
        let r = grasp_reachability(&s, &far);
        assert!(!r.reachable && r.reason.is_some() && r.score == 0.0);
    }

    #[test]
    fn malformed_setups_name_the_field() {
        let p = Path::new("cell.toml");
        let base = include_str!("../models/setups/testbed.toml");
        let e = Setup::from_toml(&base.replace("robot = \"ur5\"", "robot = \"ur3\""), p).unwrap_err().to_string();
        assert!(e.contains("cell.toml") && e.contains("robot") && e.contains("ur3"), "{e}");
        let e = Setup::from_toml(&base.replace("pregrasp_offset = 0.3", "pregrasp_offset = -1"), p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("pregrasp_offset"), "{e}");
        let e = Setup::from_toml(&base.replace("[camera_to_base]", "[camera_to_bass]"), p).unwrap_err().to_string();
        assert!(e.contains("camera_to_bas"), "{e}");
    }

    #[test]
    fn score_rewards_alignment_and_is_bounded() {
        assert!((reachability_score(1.0, 1.0, 0.0) - 1.0).abs() < 1e-12);
        assert!(reachability_score(1.0, 1.0, 0.5) < 1.0);
        assert_eq!(reachability_score(1.0, 1.0, std::f64::consts::PI), 0.0);
        assert_eq!(reachability_score(0.0, 1.0, 0.0), 0.0);
    }
}
