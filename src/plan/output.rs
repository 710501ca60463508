//! What the planner answers: the plan, its grasps with their scores, counts and times, and the typed reasons it
//! declines (docs/report.md gives the JSON shape these serialise to).

use std::collections::BTreeMap;

use serde::Serialize;

use nalgebra::{Isometry3, Vector3};

use super::TargetChoice;
use crate::error::ScoreError;
use crate::grasp::ContactPoint;
use crate::score::StabilityClass;
use crate::segment::{NoRim, Rim};

/// A target's rim as one frame supports it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TargetMatch {
    /// Target name.
    pub target: String,
    /// Inner radius of the verified rim (m).
    pub radius_m: f64,
    /// The rim's confidence ([`segment::verify`]).
    pub confidence: f64,
}

/// One target tried for a frame: the confidence of its verified rim, or why it has none.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TargetTrial {
    /// Target name.
    pub target: String,
    /// The model's exit radius (m).
    pub exit_radius_m: f64,
    /// Confidence of its verified rim; `None` when no rim was found.
    pub confidence: Option<f64>,
    /// Why no rim was found ([`NoRim::kind`]); `None` when one was.
    pub rejected: Option<&'static str>,
}

/// Which target the plan used and how it was chosen.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TargetSelection {
    /// Given or chosen from the evidence.
    pub choice: TargetChoice,
    /// The target used.
    pub chosen: String,
    /// Every target tried, in order (just the chosen one when it was given and found).
    pub tried: Vec<TargetTrial>,
}

/// A pose for the report: position (m), unit quaternion [x, y, z, w], rotation matrix (rows), frame name.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseReport {
    /// Position (m).
    pub position: [f64; 3],
    /// Orientation as a unit quaternion [x, y, z, w] (w ≥ 0).
    pub orientation_xyzw: [f64; 4],
    /// Rotation matrix, rows.
    pub rotation: [[f64; 3]; 3],
    /// "camera" (optical: x right, y down, z forward) or "base".
    pub frame: &'static str,
}

impl PoseReport {
    /// From an isometry.
    pub fn new(iso: &Isometry3<f64>, frame: &'static str) -> Self {
        let q = iso.rotation.coords;
        let s = if q.w < 0.0 { -1.0 } else { 1.0 };
        let r = iso.rotation.to_rotation_matrix();
        Self {
            position: iso.translation.vector.into(),
            orientation_xyzw: [s * q.x, s * q.y, s * q.z, s * q.w],
            rotation: std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)])),
            frame,
        }
    }

    /// Back to an isometry.
    pub fn isometry(&self) -> Isometry3<f64> {
        let q = self.orientation_xyzw;
        Isometry3::from_parts(
            nalgebra::Translation3::from(Vector3::from(self.position)),
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2])),
        )
    }
}

/// Stability of a grasp (docs/report.md shape).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StabilityReport {
    /// λ_min of M⁻¹K_o (s⁻²).
    pub lambda_min: f64,
    /// All six λ (s⁻²), ascending; `null` for modes a planar pad makes rigid.
    pub eigenvalues: Vec<Option<f64>>,
    /// Stability class.
    pub class: StabilityClass,
    /// √λ_min / 2π (Hz) when stable.
    pub softest_mode_hz: Option<f64>,
    /// The contact model used.
    pub model: &'static str,
    /// The mid-wall hoop radius the score used (m).
    pub hoop_radius_m: f64,
    /// Whether that radius is the wall's (measured or modelled, see the rim) or the cloud's curvature at the seen
    /// contacts, used where it disagrees with the wall's by more than its own error bar.
    pub hoop_radius_source: HoopSource,
}

/// Where the hoop radius of a grasp's score came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HoopSource {
    /// The wall at the rim (`rim.wall`: measured radius, or the model's).
    Wall,
    /// The curvature of the cloud at the seen contact(s).
    ContactCurvature,
}

/// Reachability of a grasp (docs/report.md shape).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReachReport {
    /// Reachable with a feasible approach.
    pub reachable: bool,
    /// Joint angles at the grasp (rad).
    pub joints: Option<[f64; 6]>,
    /// Smallest manipulability along the approach (m³).
    pub manipulability: f64,
    /// Smallest joint-limit margin (rad).
    pub joint_margin: f64,
    /// Pull-to-retreat alignment (degrees).
    pub alignment_deg: f64,
    /// Reachability score in [0, 1].
    pub score: f64,
}

/// The pre-grasp pose.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PregraspReport {
    /// Position (m), camera frame.
    pub position: [f64; 3],
    /// Orientation [x, y, z, w], the grasp's.
    pub orientation_xyzw: [f64; 4],
}

/// One grasp of the answer.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GraspReport {
    /// 1 = best.
    pub rank: usize,
    /// Cluster label.
    pub cluster: usize,
    /// TCP pose, camera frame.
    pub pose: PoseReport,
    /// TCP pose, base frame (when a setup gives extrinsics).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pose_base: Option<PoseReport>,
    /// Pre-grasp, camera frame.
    pub pregrasp: PregraspReport,
    /// Gripper yaw ψ (rad).
    pub psi: f64,
    /// Contact depth below the exit plane (m).
    pub insertion_depth: f64,
    /// Opening before closing (m).
    pub opening_width: f64,
    /// Azimuth on the rim (rad, from the rim frame's x).
    pub azimuth: f64,
    /// On the observed arc of the rim.
    pub observed: bool,
    /// Outer then inner contact.
    pub contacts: Vec<ContactPoint>,
    /// Stability.
    pub stability: StabilityReport,
    /// Reachability (`null` when not checked).
    pub reachability: Option<ReachReport>,
    /// Pull resistance: the largest pull acceleration the contacts hold (`null` when it could not be computed;
    /// a warning says why).
    pub pull: Option<PullReport>,
    /// Combined score: the product of its terms (module docs).
    pub score: f64,
    /// The terms of the score.
    pub score_terms: ScoreTerms,
    /// When this grasp's score equals a higher-ranked one's (within [`super::EQUIVALENT_SCORE`]): that grasp's
    /// rank. The order among equivalent grasps is the tie-break's (|ψ|, seen contacts, azimuth), not a preference.
    pub equivalent_to_rank: Option<usize>,
}

/// The terms of a grasp's combined score, each in [0, 1]; `None` when not checked. The score is their product.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ScoreTerms {
    /// Stiffness: λ_min over the largest λ_min among the candidates left after stability and reachability.
    pub stiffness: f64,
    /// Pull: margin / (1 + margin), margin = a_max over the profile's acceleration ([`super::pull_term`]).
    pub pull: Option<f64>,
    /// Reachability score (with a setup).
    pub reach: Option<f64>,
}

impl ScoreTerms {
    /// The combined score: stiffness · pull · reach, an unchecked term counting 1.
    pub fn combined(&self) -> f64 {
        self.stiffness * self.pull.unwrap_or(1.0) * self.reach.unwrap_or(1.0)
    }
}

/// Per-stage counts.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Counts {
    /// Valid points the prefilter set aside (depth range, box, outliers).
    pub prefiltered: usize,
    /// Candidates generated.
    pub candidates: usize,
    /// Rejected as unstable (λ_min < 0).
    pub unstable: usize,
    /// Rejected as marginal (λ_min within the tolerance of 0: a direction without restoring stiffness).
    pub marginal: usize,
    /// Rejected because the score could not be computed (no contact, a NaN spectrum, …; the reason is in the
    /// error when none is left).
    pub unscorable: usize,
    /// Rejected as unreachable, by kind of reason.
    pub unreachable: BTreeMap<crate::reachability::UnreachableKind, usize>,
    /// Candidates left for clustering.
    pub clustered: usize,
    /// Clusters.
    pub clusters: usize,
    /// Collision checks run (best first in each cluster, until one is free).
    pub collision_checked: usize,
    /// Rejected by collision, by part, phase and obstacle.
    pub collision: BTreeMap<crate::grasp::collision::CollisionKind, usize>,
    /// Pull resistances computed (each cluster's shortlist, and the candidates checked for collision after it).
    pub pull_computed: usize,
    /// Of those, how many could not be computed (pull term 0; the warning gives the first reason).
    pub pull_failed: usize,
    /// Grasps reported.
    pub grasps: usize,
}

/// Stage times (ms).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Timing {
    /// Reading the input (set by the caller).
    pub read: f64,
    /// The prefilter ([`Prefilter`]) and counting the valid points.
    pub filter: f64,
    /// Local geometry: which contacts the cloud sees, and the curvature cross-check at the reported ones.
    pub geometry: f64,
    /// Rim segmentation.
    pub segment: f64,
    /// Candidate generation.
    pub candidates: f64,
    /// Stability and reachability.
    pub score: f64,
    /// Clustering, collision and ranking; with them, as it runs beside them, building what the cloud sees of
    /// the wall near the rim (the support of `geometry`'s tests).
    pub select: f64,
    /// All of the above.
    pub total: f64,
}

/// The plan's answer.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Plan {
    /// Points in the input.
    pub points: usize,
    /// Valid points used.
    pub points_used: usize,
    /// The target used, and how it was chosen.
    pub target_selection: TargetSelection,
    /// The fitted rim.
    pub rim: Rim,
    /// How the rim was searched for: the whole frame, or around the last frame's rim ([`plan_from`]).
    pub rim_search: RimSearchKind,
    /// How the grasps were found: among every candidate, or the last frame's grasps checked again
    /// ([`crate::plan::HeldGrasps`]).
    pub grasp_search: GraspSearchKind,
    /// Grasps, best first, one per cluster.
    pub grasps: Vec<GraspReport>,
    /// Per-stage counts.
    pub counts: Counts,
    /// Stage times (ms).
    pub timing_ms: Timing,
    /// Things the user should know (planar pads, measured vs model geometry, unchecked reachability).
    pub warnings: Vec<String>,
}

/// Why the planner gives no grasp.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// Rim segmentation found no rim.
    #[error("no rim: {0}")]
    NoRim(NoRim),
    /// No rim of the given target, but another known target's rim verifies in the frame.
    #[error(
        "no rim of {target}: {reason}; but a rim of {:.0} mm verifies as {} (confidence {:.2}): the wrong --target?",
        likely.radius_m * 1e3, likely.target, likely.confidence
    )]
    OtherTarget {
        /// The given target.
        target: String,
        /// Why its rim was not found.
        reason: Box<NoRim>,
        /// The known target whose rim the frame supports best.
        likely: TargetMatch,
    },
    /// With [`TargetChoice::Auto`]: no known target's rim verifies.
    #[error("no rim of any known target: {}", describe_trials(tried))]
    NoKnownRim {
        /// Every target tried, with why it failed.
        tried: Vec<TargetTrial>,
        /// The failure of the hypothesis closest to passing (the highest confidence), or the first target's.
        best: Box<NoRim>,
    },
    /// A rim, but no valid grasp on it.
    #[error("no valid grasp: {reason}")]
    NoGrasp {
        /// Which stage removed the last candidates, with counts.
        reason: NoGraspReason,
        /// The rim found.
        rim: Box<Rim>,
        /// Per-stage counts.
        counts: Box<Counts>,
    },
}

/// Which stage removed the last candidate on a rim, with what it counted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoGraspReason {
    /// The target's mass model is not usable for scoring.
    #[error("target mass model: {0}")]
    TargetMass(ScoreError),
    /// The gripper does not fit the wall: no candidate was generated.
    #[error(
        "no candidates: the gripper's stroke {:.0} mm or pad ({:.1} mm long, finger {:.0} mm) does not fit a {:.1} mm wall",
        stroke_m * 1e3, pad_length_m * 1e3, finger_length_m * 1e3, wall_thickness_m * 1e3
    )]
    NoCandidates {
        /// Gripper stroke (m).
        stroke_m: f64,
        /// Pad length (m).
        pad_length_m: f64,
        /// Finger length (m).
        finger_length_m: f64,
        /// Wall thickness (m).
        wall_thickness_m: f64,
    },
    /// Not one candidate could be scored (the first error is given).
    #[error("none of the {candidates} candidates could be scored: {first}")]
    Unscorable {
        /// Candidates generated.
        candidates: usize,
        /// The first candidate's scoring error.
        first: ScoreError,
    },
    /// Candidates were scored, none stable.
    #[error(
        "no stable candidate among {candidates}: {unstable} unstable (λ_min < 0), {marginal} marginal (λ_min ≈ 0), {unscorable} not scorable"
    )]
    NoneStable {
        /// Candidates generated.
        candidates: usize,
        /// Unstable (λ_min < 0).
        unstable: usize,
        /// Marginal (λ_min ≈ 0).
        marginal: usize,
        /// Not scorable.
        unscorable: usize,
    },
    /// Every stable candidate is out of the robot's reach.
    #[error("all {stable} stable candidates are unreachable ({})", count_list(by_kind))]
    Unreachable {
        /// Stable candidates checked.
        stable: usize,
        /// Unreachable ones by kind of reason.
        by_kind: BTreeMap<crate::reachability::UnreachableKind, usize>,
    },
    /// Every cluster's candidates collide.
    #[error("every cluster's candidates collide ({checked} checked: {})", count_list(by_kind))]
    AllCollide {
        /// Collision checks run.
        checked: usize,
        /// Collisions by part, phase and obstacle.
        by_kind: BTreeMap<crate::grasp::collision::CollisionKind, usize>,
    },
}

impl NoGraspReason {
    /// The stage that removed the last candidate: `candidates`, `stability`, `reachability` or `collision`.
    pub fn stage(&self) -> &'static str {
        match self {
            NoGraspReason::NoCandidates { .. } => "candidates",
            NoGraspReason::TargetMass(_) | NoGraspReason::Unscorable { .. } | NoGraspReason::NoneStable { .. } => {
                "stability"
            }
            NoGraspReason::Unreachable { .. } => "reachability",
            NoGraspReason::AllCollide { .. } => "collision",
        }
    }
}

fn count_list<K: std::fmt::Display>(m: &BTreeMap<K, usize>) -> String {
    m.iter().map(|(k, v)| format!("{v} {k}")).collect::<Vec<_>>().join(", ")
}

impl TargetSelection {
    /// With [`TargetChoice::Auto`], the warning that says which target the frame chose.
    pub(super) fn warning(&self, confidence: f64) -> Option<String> {
        (self.choice == TargetChoice::Auto).then(|| {
            let tried: Vec<&str> = self.tried.iter().map(|t| t.target.as_str()).collect();
            format!(
                "target chosen from the frame: {} (rim confidence {confidence:.2}; tried {})",
                self.chosen,
                tried.join(", ")
            )
        })
    }
}

fn describe_trials(tried: &[TargetTrial]) -> String {
    let parts: Vec<String> = tried
        .iter()
        .map(|t| format!("{} ({:.0} mm): {}", t.target, t.exit_radius_m * 1e3, t.rejected.unwrap_or("found")))
        .collect();
    parts.join("; ")
}

impl PlanError {
    /// The rim-stage failure behind this error, if the plan stopped there.
    pub fn no_rim(&self) -> Option<&NoRim> {
        match self {
            PlanError::NoRim(r) => Some(r),
            PlanError::OtherTarget { reason: r, .. } | PlanError::NoKnownRim { best: r, .. } => Some(r),
            PlanError::NoGrasp { .. } => None,
        }
    }
}

/// How a plan's rim was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RimSearchKind {
    /// The whole frame (no hint).
    Full,
    /// Only the image region around the hinted rim, which verified there.
    Tracked,
    /// The hinted rim did not verify in its region: the whole frame was searched.
    Reacquired,
}

/// How a plan's grasps were found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GraspSearchKind {
    /// Every candidate on the rim generated, scored, clustered and checked.
    Full,
    /// The last frame's grasps only ([`crate::plan::HeldGrasps`]), placed on this frame's rim and checked again:
    /// stability, reach, collision and pull, on this frame's cloud. No other candidate was considered.
    Held,
}

/// A grasp's resistance to the pull ([`crate::score::pull`]): the largest acceleration of a rigid pull along
/// `direction` that its two contacts hold without slipping.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PullReport {
    /// Pull direction (unit, camera frame).
    pub direction: [f64; 3],
    /// Where it came from: `to_base` (toward the setup's robot base), `setup` (the setup's fixed direction) or
    /// `exit_axis` (straight back out of the exit along the motor axis, without a setup).
    pub direction_source: &'static str,
    /// Friction coefficient μ of the finger–wall pair (`models/materials/friction.toml`).
    pub mu: f64,
    /// Grip force per finger it was computed with (N).
    pub grip_force_n: f64,
    /// The contact model: `hertz_patch` (spherical tips) or `line` (flat pads on the curved wall).
    pub contact_model: &'static str,
    /// The result.
    #[serde(flatten)]
    pub resistance: crate::score::pull::PullResistance,
    /// The profile's peak acceleration (m/s²).
    pub profile_m_s2: f64,
    /// a_max over the profile's acceleration: below 1 the grasp slips under that profile (by this model).
    pub margin: f64,
}
