//! The grasp planner end to end, on a cloud already read: rim segmentation → candidates → stability (ISM) →
//! reachability (when a setup with extrinsics is given) → clustering → collision (best first in each cluster) →
//! ranked grasps, with per-stage counts and times. The JSON report has the shape of docs/report.md.
//!
//! Combined score of a grasp ([`ScoreTerms`]): `(λ_min / λ_best) · m / (1 + m) · s_reach`, with λ_best the largest
//! λ_min among the candidates that survive stability and reachability, m the pull margin a_max / a_profile
//! ([`crate::score::pull`]) and s_reach the reachability score in [0, 1]
//! ([`crate::reachability::reachability_score`]); a term not checked counts 1. Stiffness ranks relative to the best
//! grasp this rim offers, the pull and reachability in absolute terms. The pull term is computed for each cluster's
//! shortlist, the best (by stiffness · reach) of each (ψ, insertion depth) pair, which is re-ranked with it before
//! the rest of the cluster; pulled along the axis, one pair's problem is the same at every azimuth and solved once.

use std::time::Instant;

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use serde::Serialize;

use crate::cloud::{PointCloud, filter, is_finite};
use crate::error::ScoreError;
use crate::grasp::collision::{CollisionParams, Obstacles};
use crate::grasp::{Candidate, CandidateParams, ContactPoint, candidates, rim_frame};
use crate::gripper::Gripper;
use crate::models::Target;
use crate::reachability::{Reachability, Setup, grasp_reachability};
use crate::score::{
    ContactPencil, FingerShape, PinchParams, PinchScorer, ScoreOptions, StabilityClass, WallSite,
    pinch::pinch_contacts, pinch_body,
};
use crate::segment::{self, NoRim, Rim, RimPrior};
use crate::select::{self, Feature};
use pull::Pulling;

mod output;
mod pull;
pub use output::*;
pub use pull::{PullDirection, pull_term};

/// Everything the planner needs besides the cloud.
#[derive(Debug, Clone)]
pub struct PlanConfig {
    /// The target model (geometry for segmentation and contacts, mass for stability).
    pub target: Target,
    /// The gripper.
    pub gripper: Gripper,
    /// Grip force per finger (N); the gripper's default when `None`.
    pub force: Option<f64>,
    /// A setup with camera-to-base extrinsics and a robot: reachability and base-frame poses. `None`: neither.
    pub setup: Option<Setup>,
    /// The candidate grid.
    pub candidates: CandidateParams,
    /// Collision settings (its `pregrasp_offset` is the pre-grasp distance).
    pub collision: CollisionParams,
    /// Accepted rim-radius range as a factor of the target's.
    pub radius_tolerance: f64,
    /// Confidence a rim needs ([`segment::verify`]): 0.5, the default, means every verification test passes.
    pub min_confidence: f64,
    /// Points to ignore before the rim search (none by default).
    pub prefilter: Prefilter,
    /// Whether `target` is used as given or chosen from the evidence among it and `known_targets`.
    pub target_choice: TargetChoice,
    /// Other targets the frame may show: candidates for [`TargetChoice::Auto`], and with
    /// [`TargetChoice::Given`] the ones tried when the given target's rim is not found, to name a likely one.
    pub known_targets: Vec<Target>,
    /// Number of grasps reported (best of distinct clusters).
    pub top: usize,
    /// The pull profile each grasp's pull resistance is compared with (`pull.margin`, the score's pull term).
    pub profile: crate::score::pull::PullProfile,
    /// Where the pull goes (`--pull-dir`).
    pub pull_direction: PullDirection,
    /// RANSAC seed.
    pub seed: u64,
}

impl PlanConfig {
    /// A configuration for `target` and `gripper` with default ranges and no setup.
    pub fn new(target: Target, gripper: Gripper) -> Self {
        Self {
            target,
            gripper,
            force: None,
            setup: None,
            candidates: CandidateParams::default(),
            collision: CollisionParams::default(),
            radius_tolerance: 0.2,
            min_confidence: segment::verify::DEFAULT_MIN_CONFIDENCE,
            prefilter: Prefilter::default(),
            target_choice: TargetChoice::Given,
            known_targets: Vec::new(),
            top: 5,
            profile: Default::default(),
            pull_direction: PullDirection::Default,
            seed: 1,
        }
    }

    /// The rim prior of the configured target (its exit radius and wall, with this configuration's tolerance and
    /// confidence), as the rim stage uses it.
    pub fn rim_prior(&self) -> RimPrior {
        rim_prior(self, &self.target)
    }

    /// Takes the setup's ψ range and pre-grasp offset, and keeps the setup for reachability.
    pub fn with_setup(mut self, setup: Setup) -> Self {
        self.candidates.psi_range = setup.psi_range;
        self.collision.pregrasp_offset = setup.pregrasp_offset;
        self.setup = Some(setup);
        self
    }
}

/// Points the planner ignores, set invalid before the rim search so that an organized cloud stays organized: outside
/// a depth range, outside a box (camera frame), statistical outliers (k nearest neighbours, the PCL test).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Prefilter {
    /// Keep z in [min, max] (m).
    pub depth_range_m: Option<[f64; 2]>,
    /// Keep points inside [lo, hi] (m, camera frame).
    pub crop_box_m: Option<[[f64; 3]; 2]>,
    /// Drop points whose mean distance to their k nearest neighbours exceeds the mean by this many σ: (k, ratio).
    pub outliers: Option<(usize, f64)>,
}

impl Prefilter {
    /// No filter set.
    pub fn is_empty(&self) -> bool {
        self.depth_range_m.is_none() && self.crop_box_m.is_none() && self.outliers.is_none()
    }

    /// A copy of `cloud` with the filtered-out points invalid, and how many valid points were invalidated.
    pub fn apply(&self, cloud: &PointCloud) -> (PointCloud, usize) {
        let p = self.applied(cloud);
        (p.cloud.unwrap_or_else(|| cloud.clone()), p.removed)
    }

    /// The filters applied to `cloud` (nothing copied when none is set). The points outside the range or box are
    /// still part of the scene the depth edges are judged in; an outlier is a speckle, a hole in the image, and is
    /// removed from both.
    pub fn applied(&self, cloud: &PointCloud) -> Prefiltered {
        if self.is_empty() {
            return Prefiltered { cloud: None, scene: None, removed: 0 };
        }
        let mut c = cloud.clone();
        let mut scene: Option<PointCloud> = None;
        let before = c.valid_count();
        let invalid = [f32::NAN; 3];
        let f = |v: [f64; 3]| v.map(|x| x as f32);
        let inside = |p: &[f32; 3]| {
            self.depth_range_m.is_none_or(|[lo, hi]| filter::in_depth_range(p, lo as f32, hi as f32))
                && self.crop_box_m.is_none_or(|[lo, hi]| filter::in_box(p, f(lo), f(hi)))
        };
        for p in c.positions.iter_mut().filter(|p| is_finite(p) && !inside(p)) {
            *p = invalid;
        }
        if let Some((k, ratio)) = self.outliers {
            let idx: Vec<usize> = (0..c.positions.len()).filter(|&i| is_finite(&c.positions[i])).collect();
            let pts: Vec<[f32; 3]> = idx.iter().map(|&i| c.positions[i]).collect();
            let keep = filter::statistical_inliers(&pts, k, ratio as f32);
            let scene = scene.get_or_insert_with(|| cloud.clone());
            for (&i, _) in idx.iter().zip(&keep).filter(|(_, k)| !**k) {
                c.positions[i] = invalid;
                scene.positions[i] = invalid;
            }
        }
        let removed = before - c.valid_count();
        Prefiltered { cloud: Some(c), scene, removed }
    }
}

/// What [`Prefilter::applied`] made of a cloud: the filtered cloud and the scene, where they differ from it.
#[derive(Debug, Clone)]
pub struct Prefiltered {
    /// The cloud with the filtered-out points invalid; `None`: the cloud itself.
    pub cloud: Option<PointCloud>,
    /// The cloud less the outliers only; `None`: the cloud itself.
    pub scene: Option<PointCloud>,
    /// Valid points set aside.
    pub removed: usize,
}

impl Prefiltered {
    /// The filtered cloud, `original` where no filter was set.
    pub fn cloud<'a>(&'a self, original: &'a PointCloud) -> &'a PointCloud {
        self.cloud.as_ref().unwrap_or(original)
    }

    /// The scene for judging depth edges, `original` where no outlier was removed.
    pub fn scene<'a>(&'a self, original: &'a PointCloud) -> &'a PointCloud {
        self.scene.as_ref().unwrap_or(original)
    }
}

/// The models and ranges a user chooses by name or file (the CLI's `--setup`, `--target`…, `--gripper`,
/// `--psi-range-deg`, `--force`, `--min-confidence`); [`PlanConfig::resolve`] turns them into a configuration.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ModelChoice {
    /// Setup name or file: robot, extrinsics, and the defaults below. `None`: the testbed's defaults, no
    /// reachability.
    pub setup: Option<String>,
    /// Targets by name or file; `"auto"` among them (or none, without a setup) chooses from the frame among these
    /// and the built-ins; several without `"auto"` choose among those alone; one is used as given.
    pub targets: Vec<String>,
    /// Gripper name or file; default the setup's.
    pub gripper: Option<String>,
    /// ψ range (degrees), within ±90; default the setup's.
    pub psi_range_deg: Option<[f64; 2]>,
    /// Grip force per finger (N); default the gripper's.
    pub force_n: Option<f64>,
    /// Confidence a rim needs, in [0, 1].
    pub min_confidence: Option<f64>,
    /// Points to ignore.
    pub prefilter: Prefilter,
    /// The pull profile.
    pub profile: crate::score::pull::PullProfile,
    /// Where the pull goes.
    pub pull_direction: PullDirection,
}

/// Why a [`ModelChoice`] does not resolve.
#[derive(Debug, thiserror::Error)]
pub enum ResolveError {
    /// A model file could not be read or is malformed.
    #[error(transparent)]
    Input(#[from] crate::error::InputError),
    /// The ψ range is not MIN ≤ MAX within ±90°.
    #[error("--psi-range-deg: expected MIN MAX within [-90, 90], got [{0}, {1}]")]
    PsiRange(f64, f64),
    /// The confidence is outside [0, 1].
    #[error("--min-confidence must be in [0, 1], got {0}")]
    Confidence(f64),
    /// The force is not a positive number.
    #[error("--force must be positive (N), got {0}")]
    Force(f64),
    /// A prefilter's range is empty or not finite, or its k is 0.
    #[error("prefilter: {0}")]
    Prefilter(&'static str),
}

impl PlanConfig {
    /// The configuration for a [`ModelChoice`]: the one place the defaults come from (the setup's target, gripper,
    /// ψ range and pre-grasp offset; the testbed's without a setup), shared by `plan` and `live`.
    pub fn resolve(m: &ModelChoice) -> Result<Self, ResolveError> {
        use crate::models;
        let given = m.setup.as_deref().map(Setup::load).transpose()?;
        let base = given.clone().unwrap_or_else(Setup::default_setup);
        let builtins = || models::TARGETS.iter().map(|(n, _)| models::target(n)).collect::<Result<Vec<_>, _>>();
        let auto = m.targets.iter().any(|t| t.eq_ignore_ascii_case("auto"));
        let listed: Vec<Target> = m
            .targets
            .iter()
            .filter(|t| !t.eq_ignore_ascii_case("auto"))
            .map(|t| models::target(t))
            .collect::<Result<_, _>>()?;
        let (choice, target, known) = match (auto, listed.len()) {
            // No target: the setup's when one is given, else auto among the built-ins.
            (false, 0) if given.is_some() => (TargetChoice::Given, models::target(&base.target)?, builtins()?),
            (false, 1) => (TargetChoice::Given, listed[0].clone(), builtins()?),
            (false, n) if n > 1 => (TargetChoice::Auto, listed[0].clone(), listed),
            _ => {
                let mut known = listed;
                known.extend(builtins()?);
                (TargetChoice::Auto, models::target(&base.target)?, known)
            }
        };
        let gripper = Gripper::load(m.gripper.as_deref().unwrap_or(&base.gripper))?;
        let mut cfg = PlanConfig::new(target, gripper);
        cfg.target_choice = choice;
        cfg.known_targets = known;
        cfg.candidates.psi_range = base.psi_range;
        cfg.collision.pregrasp_offset = base.pregrasp_offset;
        (cfg.profile, cfg.pull_direction) = (m.profile, m.pull_direction);
        if let Some(s) = given {
            cfg = cfg.with_setup(s);
        }
        if let Some([lo, hi]) = m.psi_range_deg {
            if !(lo <= hi && lo.abs() <= 90.0 && hi.abs() <= 90.0) {
                return Err(ResolveError::PsiRange(lo, hi));
            }
            cfg.candidates.psi_range = [lo.to_radians(), hi.to_radians()];
        }
        if let Some(c) = m.min_confidence {
            if !(0.0..=1.0).contains(&c) {
                return Err(ResolveError::Confidence(c));
            }
            cfg.min_confidence = c;
        }
        if let Some(f) = m.force_n {
            if !(f.is_finite() && f > 0.0) {
                return Err(ResolveError::Force(f));
            }
            cfg.force = Some(f);
        }
        let pf = &m.prefilter;
        if pf.depth_range_m.is_some_and(|[lo, hi]| !(lo.is_finite() && hi.is_finite() && lo < hi)) {
            return Err(ResolveError::Prefilter("--depth-range: expected finite MIN < MAX (m)"));
        }
        if pf
            .crop_box_m
            .is_some_and(|[lo, hi]| !(0..3).all(|k| lo[k].is_finite() && hi[k].is_finite() && lo[k] < hi[k]))
        {
            return Err(ResolveError::Prefilter("--crop: expected finite X0 Y0 Z0 below X1 Y1 Z1 (m)"));
        }
        if pf.outliers.is_some_and(|(k, r)| k == 0 || !(r.is_finite() && r > 0.0)) {
            return Err(ResolveError::Prefilter("--outliers: expected K ≥ 1 and a positive RATIO"));
        }
        cfg.prefilter = *pf;
        Ok(cfg)
    }
}

/// How the plan picks its target model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetChoice {
    /// The configured target; the known targets only serve to name a likely one when its rim is not found.
    #[default]
    Given,
    /// The configured target or one of the known targets, whichever rim verifies with the highest confidence.
    Auto,
}

/// The target whose rim verified with the highest confidence (among equals, the rim nearest its model's radius).
fn most_confident<'t, 'r>(targets: &[&'t Target], found: &'r [Result<Rim, NoRim>]) -> Option<(&'t Target, &'r Rim)> {
    let err = |(t, r): (&Target, &Rim)| (r.radius / t.nozzle.exit_radius - 1.0).abs();
    let better = |a: (&Target, &Rim), b: (&Target, &Rim)| {
        a.1.confidence > b.1.confidence || (a.1.confidence == b.1.confidence && err(a) < err(b))
    };
    targets
        .iter()
        .zip(found)
        .filter_map(|(t, r)| r.as_ref().ok().map(|r| (*t, r)))
        .reduce(|a, b| if better(b, a) { b } else { a })
}

/// The last frame's grasps, for the next frame to check again on its rim instead of searching every candidate
/// (tracking, [`plan_from`]).
#[derive(Debug, Clone, PartialEq)]
pub struct HeldGrasps {
    /// The grasps, best first.
    pub grasps: Vec<HeldGrasp>,
    /// The largest λ_min (s⁻²) among the candidates of the search that found them: their stiffness terms' scale.
    pub lambda_scale: f64,
}

/// One held grasp: where it took the rim.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldGrasp {
    /// Its TCP (m, camera frame): the next frame holds the candidate nearest it in azimuth about that frame's rim.
    pub tcp: [f64; 3],
    /// Its azimuth in its rim's frame (rad): kept while the TCP's azimuth about the next rim stays within one and a
    /// half azimuth steps of it (the rim's noise does not move a grasp to the next azimuth and back).
    pub azimuth: f64,
    /// Gripper yaw ψ (rad).
    pub psi: f64,
    /// Insertion depth (m).
    pub insertion_depth: f64,
}

impl HeldGrasps {
    /// A plan's grasps; `None` without one (or without a positive stiffness term to take the scale from).
    pub fn of(plan: &Plan) -> Option<Self> {
        let first = plan.grasps.first()?;
        let stiffness = first.score_terms.stiffness;
        (stiffness > 0.0).then(|| Self {
            grasps: plan
                .grasps
                .iter()
                .map(|g| HeldGrasp {
                    tcp: g.pose.position,
                    azimuth: g.azimuth,
                    psi: g.psi,
                    insertion_depth: g.insertion_depth,
                })
                .collect(),
            lambda_scale: first.stability.lambda_min / stiffness,
        })
    }
}

/// Where to look for the rim first: the last frame's (tracking, [`plan_from`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RimHint {
    /// The target whose rim it was.
    pub target: String,
    /// The rim's centre (m, camera frame).
    pub center: [f64; 3],
    /// Its inner radius (m).
    pub radius: f64,
    /// Its axis (unit, out of the exit).
    pub axis: [f64; 3],
    /// Its grasps, to check again where the rim is tracked (`None`: search every candidate).
    pub held: Option<HeldGrasps>,
}

impl RimHint {
    /// The hint a plan leaves for the next frame: its rim and its grasps.
    pub fn of(plan: &Plan) -> Self {
        Self { held: HeldGrasps::of(plan), ..Self::of_rim(&plan.target_selection.chosen, &plan.rim) }
    }

    /// The hint of target `target`'s `rim`, without grasps.
    pub fn of_rim(target: &str, rim: &Rim) -> Self {
        Self { target: target.to_string(), center: rim.center, radius: rim.radius, axis: rim.axis, held: None }
    }
}

/// The share of the hinted rim's radius, plus a fixed margin (m), that the tracked search's region reaches around
/// the hinted rim circle: a rim's edge may move this much between frames (less the wall's width) and still be
/// tracked.
const TRACK_REACH: (f64, f64) = (0.15, 0.025);

/// The tracked rim stage: the hinted target's rim searched for in the image region about the hinted rim circle
/// only ([`segment::RimSearch::along`]: the same search and verification, on the edge points of that region).
/// `None` when the hint names no known target, the cloud has no image to cut, or no rim verifies there.
fn track_target(
    cloud: &PointCloud,
    scene: &PointCloud,
    valid: usize,
    cfg: &PlanConfig,
    hint: &RimHint,
) -> Option<(Target, Rim, TargetSelection)> {
    let t = std::iter::once(&cfg.target).chain(&cfg.known_targets).find(|t| t.name == hint.target)?;
    let reach = TRACK_REACH.0 * hint.radius + TRACK_REACH.1;
    let (centre, axis) = (Vector3::from(hint.center), Vector3::from(hint.axis));
    let search = segment::RimSearch::along(cloud, scene, (&centre, &axis, hint.radius), reach, valid)?;
    let found = search.find(&rim_prior(cfg, t), cfg.seed);
    let tried = vec![trial(t, &found)];
    Some((t.clone(), found.ok()?, TargetSelection { choice: cfg.target_choice, chosen: t.name.clone(), tried }))
}

/// The rim prior the configuration gives for target `t`.
fn rim_prior(cfg: &PlanConfig, t: &Target) -> RimPrior {
    RimPrior { radius_tolerance: cfg.radius_tolerance, min_confidence: cfg.min_confidence, ..RimPrior::of(&t.nozzle) }
}

/// What trying target `t` gave, for the report.
fn trial(t: &Target, r: &Result<Rim, NoRim>) -> TargetTrial {
    TargetTrial {
        target: t.name.clone(),
        exit_radius_m: t.nozzle.exit_radius,
        confidence: r.as_ref().ok().map(|r| r.confidence),
        rejected: r.as_ref().err().map(NoRim::kind),
    }
}

/// The rim stage with the target choice: the target to plan with, its rim, and how it was chosen.
fn choose_target(
    cloud: &PointCloud,
    scene: &PointCloud,
    valid: usize,
    cfg: &PlanConfig,
) -> Result<(Target, Rim, TargetSelection), PlanError> {
    let prior = |t: &Target| rim_prior(cfg, t);
    let others: Vec<&Target> = cfg.known_targets.iter().filter(|t| t.name != cfg.target.name).collect();
    // One edge extraction for every prior tried, the edges judged in the unfiltered scene.
    let search = segment::RimSearch::counted(cloud, scene, valid);
    let find_all =
        |ts: &[&Target]| -> Vec<Result<Rim, NoRim>> { ts.iter().map(|t| search.find(&prior(t), cfg.seed)).collect() };
    match cfg.target_choice {
        TargetChoice::Given => {
            let first = search.find(&prior(&cfg.target), cfg.seed);
            let tried = vec![trial(&cfg.target, &first)];
            match first {
                Ok(rim) => {
                    let sel = TargetSelection { choice: TargetChoice::Given, chosen: cfg.target.name.clone(), tried };
                    Ok((cfg.target.clone(), rim, sel))
                }
                Err(reason) if others.is_empty() => Err(PlanError::NoRim(reason)),
                Err(reason) => {
                    let found = find_all(&others);
                    let best = most_confident(&others, &found);
                    match best {
                        Some((t, r)) => Err(PlanError::OtherTarget {
                            target: cfg.target.name.clone(),
                            reason: Box::new(reason),
                            likely: TargetMatch {
                                target: t.name.clone(),
                                radius_m: r.radius,
                                confidence: r.confidence,
                            },
                        }),
                        None => Err(PlanError::NoRim(reason)),
                    }
                }
            }
        }
        TargetChoice::Auto => {
            let all: Vec<&Target> = std::iter::once(&cfg.target).chain(others).collect();
            let found = find_all(&all);
            let tried: Vec<TargetTrial> = all.iter().zip(&found).map(|(t, r)| trial(t, r)).collect();
            let best = most_confident(&all, &found);
            match best {
                Some((t, rim)) => {
                    let sel = TargetSelection { choice: TargetChoice::Auto, chosen: t.name.clone(), tried };
                    Ok((t.clone(), rim.clone(), sel))
                }
                None => {
                    let confidence = |r: &NoRim| match r {
                        NoRim::Unverified { confidence, .. } => *confidence,
                        _ => -1.0,
                    };
                    let best = found
                        .into_iter()
                        .filter_map(Result::err)
                        .reduce(|a, b| if confidence(&b) > confidence(&a) { b } else { a })
                        .expect("at least the configured target was tried");
                    Err(PlanError::NoKnownRim { tried, best: Box::new(best) })
                }
            }
        }
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// How well a measured exit contour must know its angle (degrees, 1 σ) to place the wall (far frames do not).
pub const CONTOUR_SIGMA_DEG: f64 = 2.0;

/// The exit contour the wall is placed on, (half-angle (rad), curvature (1/m)): the measured one when it knows its
/// angle to better than [`CONTOUR_SIGMA_DEG`], else the model's exit angle as a cone.
pub fn exit_contour(model: &Target, measured: Option<&crate::segment::measure::ContourFit>) -> (f64, f64) {
    match measured {
        Some(c) if c.half_angle_sigma_deg < CONTOUR_SIGMA_DEG => (c.half_angle_deg.to_radians(), c.curvature),
        _ => (model.nozzle.half_angle(0.0), 0.0),
    }
}

/// The target with its exit geometry as measured at `rim` (radius, wall thickness, contour), each falling back to
/// the model's where the frame does not resolve it; warnings say which came from the model and where the measured
/// geometry departs from it.
pub fn measured_target(model: &Target, rim: &Rim, warnings: &mut Vec<String>) -> Target {
    use segment::Source;
    let n = &model.nozzle;
    let w = &rim.wall;
    if w.thickness_source == Source::Model {
        warnings.push(format!(
            "wall thickness not resolved in this frame: the {} model's {:.1} mm is used",
            model.name,
            n.wall_thickness * 1e3
        ));
    } else if (w.thickness - n.wall_thickness).abs() > (2.0 * w.thickness_sigma).max(0.001) {
        warnings.push(format!(
            "measured wall {:.1} ± {:.1} mm, the {} model says {:.1} mm: the measured wall is used",
            w.thickness * 1e3,
            w.thickness_sigma * 1e3,
            model.name,
            n.wall_thickness * 1e3
        ));
    }
    let (alpha, curvature) = exit_contour(model, w.contour.as_ref());
    match &w.contour {
        Some(c) if c.half_angle_sigma_deg < CONTOUR_SIGMA_DEG => {
            let model_deg = n.half_angle(0.0).to_degrees();
            if (c.half_angle_deg - model_deg).abs() > (3.0 * c.half_angle_sigma_deg).max(2.0) {
                warnings.push(format!(
                    "the inner wall near the rim opens at {:.1}° but the {} model says {model_deg:.1}°: the measured \
                     contour is used",
                    c.half_angle_deg, model.name
                ));
            }
        }
        _ => warnings
            .push(format!("inner wall contour not measured to 2° in this frame: the {} model's is used", model.name)),
    }
    let r_err = (rim.radius - n.exit_radius) / n.exit_radius;
    if r_err.abs() > 0.05 {
        warnings.push(format!(
            "rim radius {:.1} mm differs from the {} model's {:.1} mm by {:.0} %",
            rim.radius * 1e3,
            model.name,
            n.exit_radius * 1e3,
            r_err * 100.0
        ));
    }
    model.with_exit_geometry(rim.radius, rim.wall_thickness, alpha, curvature)
}

/// Plans a grasp on `cloud` (camera optical frame). Deterministic: the same input gives the same output.
///
/// ```
/// use nozzle_grasp::{Gripper, PlanConfig, PlanError, models, plan, read_cloud};
/// let cloud = read_cloud(std::path::Path::new("data/star13b-closeup-depth.png"), None).unwrap();
/// let cfg = PlanConfig::new(models::target("star13b").unwrap(), Gripper::load("robotiq-2f85").unwrap());
/// let p = plan(&cloud, &cfg).unwrap();
/// let top = &p.grasps[0];
/// println!("TCP {:?} (camera), q_xyzw {:?}", top.pose.position, top.pose.orientation_xyzw);
/// assert!(p.rim.confidence >= 0.5 && (p.rim.radius - 0.108).abs() < 0.002);
/// // The wrong target finds no rim rather than a grasp on something else.
/// let wrong = PlanConfig::new(models::target("star48b").unwrap(), Gripper::load("robotiq-2f85").unwrap());
/// assert!(matches!(plan(&cloud, &wrong), Err(PlanError::NoRim(_))));
/// ```
///
/// The stages, each its own function over one [`Scored`] record per surviving candidate: the rim and the target
/// ([`choose_target`], then [`measured_target`]), candidates, stability, reachability, ranking, clusters and
/// collision, the report.
pub fn plan(cloud: &PointCloud, cfg: &PlanConfig) -> Result<Plan, PlanError> {
    plan_from(cloud, cfg, None)
}

/// [`plan`], looking for the rim first around `hint` (the last frame's, in a stream): the hinted target's rim is
/// searched for in the image region about its circle ([`segment::RimSearch::along`]) and, when it verifies there,
/// used without a search of the whole frame (`rim_search: tracked`). When it does not, the whole frame is searched
/// as [`plan`] does (`reacquired`). Everything after the rim is the same.
///
/// The plan runs on a thread of rayon's pool (the caller's, when it is one; else the global pool's, the caller
/// waiting): its parallel steps then split work among the pool's threads without waking the calling thread at
/// each one (a tracked frame has dozens). `timing_ms.total` includes the hand-over.
pub fn plan_from(cloud: &PointCloud, cfg: &PlanConfig, hint: Option<&RimHint>) -> Result<Plan, PlanError> {
    let t_all = Instant::now();
    rayon::scope(|_| plan_in_pool(cloud, cfg, hint, t_all))
}

/// [`plan_from`] on a thread of the pool, its total time counted from `t_all`.
fn plan_in_pool(
    cloud: &PointCloud,
    cfg: &PlanConfig,
    hint: Option<&RimHint>,
    t_all: Instant,
) -> Result<Plan, PlanError> {
    let mut timing = Timing::default();
    let t = Instant::now();
    let prefiltered = cfg.prefilter.applied(cloud);
    let (cloud, scene) = (prefiltered.cloud(cloud), prefiltered.scene(cloud));
    let points_used = cloud.valid_count();
    timing.filter = ms(t);
    let t = Instant::now();
    let tracked = hint.and_then(|h| track_target(cloud, scene, points_used, cfg, h));
    let rim_search = match (hint, &tracked) {
        (None, _) => RimSearchKind::Full,
        (Some(_), Some(_)) => RimSearchKind::Tracked,
        (Some(_), None) => RimSearchKind::Reacquired,
    };
    let (model, rim, selection) = match tracked {
        Some(found) => found,
        None => choose_target(cloud, scene, points_used, cfg)?,
    };
    timing.segment = ms(t);
    let counts = Counts { prefiltered: prefiltered.removed, ..Default::default() };
    let mut run = Run { cfg, rim: &rim, counts, warnings: Vec::new(), timing, pulled: Default::default() };
    run.warnings.extend(selection.warning(rim.confidence));
    // Contacts go on the wall as measured: radius, thickness and contour where the frame resolves them.
    let target = measured_target(&model, &rim, &mut run.warnings);

    // Tracking a rim that verified about the last frame's, the last frame's grasps are checked again on it; should
    // fewer than half of them pass, every candidate is searched as without a hint. Only the candidates that they
    // can take are built for them ([`Run::held_candidates`]), the rest when the search needs them.
    let held = hint.and_then(|h| h.held.as_ref()).filter(|_| rim_search == RimSearchKind::Tracked);
    let picked = held.map(|h| (h, run.held_candidates(&target, h))).filter(|(_, mine)| !mine.is_empty());
    let (grasps, grasp_search) = match picked {
        Some((h, mine)) => {
            let before = (run.counts.clone(), run.warnings.clone());
            // Half of them or more must pass: with fewer, the alternatives are searched for again.
            match run.grasps(cloud, &target, &mine, Some(h.lambda_scale)) {
                Ok(g) if 2 * g.len() >= h.grasps.len() => (g, GraspSearchKind::Held),
                _ => {
                    (run.counts, run.warnings) = before;
                    let all = run.candidates(&target)?;
                    (run.grasps(cloud, &target, &all, None)?, GraspSearchKind::Full)
                }
            }
        }
        None => {
            let all = run.candidates(&target)?;
            (run.grasps(cloud, &target, &all, None)?, GraspSearchKind::Full)
        }
    };
    run.counts.grasps = grasps.len();
    run.timing.total = ms(t_all);
    let Run { counts, warnings, timing, .. } = run;
    Ok(Plan {
        points: cloud.len(),
        points_used,
        target_selection: selection,
        rim,
        rim_search,
        grasp_search,
        grasps,
        counts,
        timing_ms: timing,
        warnings,
    })
}

/// The candidates among `cands` that take `rim` where the held grasps did: for each, the candidate of the same ψ
/// and insertion depth at its azimuth, where its TCP's azimuth about this rim lies within one and a half azimuth
/// steps (`step`, rad) of that, else the one nearest the TCP's within that (else the grasp is not held); in the
/// held order, each once. The same as among any superset of `cands` that adds no candidate [`HeldAim::may_take`].
fn held_candidates(cands: &[Candidate], held: &HeldGrasps, rim: &Rim, step: f64) -> Vec<Candidate> {
    let key = |c: &Candidate| (c.azimuth, c.psi, c.insertion_depth);
    let mut out: Vec<Candidate> = Vec::new();
    for aim in HeldAim::all(held, rim, step) {
        let nearest = cands
            .iter()
            .filter(|c| aim.same_pinch(c.psi, c.insertion_depth))
            .min_by(|a, b| apart(a.azimuth, aim.azimuth).total_cmp(&apart(b.azimuth, aim.azimuth)));
        if let Some(c) = nearest.filter(|c| apart(c.azimuth, aim.seen_at) <= 1.5 * step)
            && !out.iter().any(|o| key(o) == key(c))
        {
            out.push(c.clone());
        }
    }
    out
}

/// The candidates that `held` takes on `rim`: [`held_candidates`] among those that [`HeldAim::may_take`] lets
/// [`candidates::generate_where`] build, the choice it makes among all of them.
fn build_held(cfg: &PlanConfig, rim: &Rim, target: &Target, held: &HeldGrasps) -> Vec<Candidate> {
    let step = cfg.candidates.azimuth_step;
    let aims = HeldAim::all(held, rim, step);
    let some = candidates::generate_where(
        rim,
        target,
        &cfg.gripper,
        &cfg.candidates,
        |a| rim.observed_at(a),
        |a, d, psi| aims.iter().any(|aim| aim.may_take(a, d, psi)),
    );
    held_candidates(&some, held, rim, step)
}

/// The angle (rad, 0 to π) between two azimuths.
fn apart(a: f64, b: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    ((a - b + PI).rem_euclid(TAU) - PI).abs()
}

/// Where [`held_candidates`] looks for one held grasp's candidate.
struct HeldAim {
    psi: f64,
    insertion_depth: f64,
    /// The azimuth (rad) whose nearest candidate is taken.
    azimuth: f64,
    /// The held TCP's azimuth about this rim (rad): the candidate taken lies within 1.5 steps of it.
    seen_at: f64,
    step: f64,
}

impl HeldAim {
    fn all(held: &HeldGrasps, rim: &Rim, step: f64) -> Vec<Self> {
        let to_rim = rim_frame(rim).inverse();
        held.grasps
            .iter()
            .map(|h| {
                let q = to_rim * Point3::from(h.tcp);
                let seen_at = q.y.atan2(q.x);
                let azimuth = if apart(h.azimuth, seen_at) <= 1.5 * step { h.azimuth } else { seen_at };
                Self { psi: h.psi, insertion_depth: h.insertion_depth, azimuth, seen_at, step }
            })
            .collect()
    }

    fn same_pinch(&self, psi: f64, insertion_depth: f64) -> bool {
        (psi - self.psi).abs() < 1e-9 && (insertion_depth - self.insertion_depth).abs() < 1e-9
    }

    /// Whether a candidate at (`azimuth`, `insertion_depth`, `psi`) can decide this aim's choice: one that could be
    /// taken lies within 1.5 steps of `seen_at`, so within w = |azimuth − seen_at| + 1.5 steps of `azimuth`, and the
    /// nearest to `azimuth` (taken or not) is no farther; beyond w (with a margin for rounding) none can.
    fn may_take(&self, azimuth: f64, insertion_depth: f64, psi: f64) -> bool {
        self.same_pinch(psi, insertion_depth)
            && apart(azimuth, self.azimuth) <= apart(self.azimuth, self.seen_at) + 1.5 * self.step + 1e-6
    }
}

/// A candidate that survived stability (and reachability, once checked), with what the stages found.
#[derive(Debug, Clone)]
struct Scored {
    /// Index into the candidates.
    index: usize,
    /// Its stability.
    stability: StabilityReport,
    /// Its reachability, with a setup.
    reach: Option<Reachability>,
    /// Combined score (see the module doc).
    score: f64,
    /// Its terms.
    terms: ScoreTerms,
    /// Its pull resistance, once computed (the shortlist of each cluster, [`Run::select`]).
    pull: Option<PullReport>,
    /// Whether the cloud sees each contact's face (outer, inner).
    observed: [bool; 2],
}

/// The plan in progress: the configuration, the rim, and the counts, warnings and times the stages add to.
struct Run<'a> {
    cfg: &'a PlanConfig,
    rim: &'a Rim,
    counts: Counts,
    warnings: Vec<String>,
    timing: Timing,
    /// An axisymmetric pull's resistance per (ψ, insertion depth) pair ([`pair_key`]), from [`pull_pairs`].
    pulled: std::collections::HashMap<(i64, i64), PullResult>,
}

/// One pull solve's answer.
type PullResult = Result<PullReport, crate::score::pull::PullError>;

/// The stability score of a candidate: the target, gripper and force it is scored with.
struct Scoring<'a> {
    target: &'a Target,
    scorer: PinchScorer,
    force: f64,
    finger: crate::score::Fingertip,
    planar: bool,
}

impl<'a> Scoring<'a> {
    fn new(run: &mut Run, target: &'a Target) -> Result<Self, PlanError> {
        let g = &run.cfg.gripper;
        let force = run.cfg.force.unwrap_or(g.force);
        if force < g.force_range[0] || force > g.force_range[1] {
            run.warnings.push(format!(
                "grip force {force} N is outside the {}'s range [{}, {}] N",
                g.name, g.force_range[0], g.force_range[1]
            ));
        }
        let planar = g.pad.shape == FingerShape::Planar;
        if planar {
            run.warnings.push(
                "flat pads on a curved wall: the paper's point-contact model calls this grasp only marginally stable; \
                 scored here by the line-contact limit (rolling about the contact line removed as a constraint), with \
                 the pad stiffness from the gripper file; on the concave inner wall a real flat pad bears on its edges"
                    .into(),
            );
        }
        let scorer = PinchScorer::new(&target.mass).map_err(|e| run.no_grasp(NoGraspReason::TargetMass(e)))?;
        Ok(Self { target, scorer, force, finger: g.fingertip(), planar })
    }

    /// Every candidate scored on the wall's hoop radius, in order. A pad pinch's contacts (in its own frame)
    /// depend on ψ and the hoop radius alone, the site only placing the target: the contacts' half of each
    /// spectrum ([`ContactPencil`]) is computed once per (ψ, hoop radius), a few dozen for a frame's ~1,500
    /// candidates, and only the body's half per candidate.
    fn score_all(&self, cands: &[Candidate]) -> Vec<Result<StabilityReport, ScoreError>> {
        let key = |c: &Candidate| (c.psi.to_bits(), c.site.hoop_radius.to_bits());
        let mut pencils = std::collections::HashMap::new();
        if self.planar {
            for c in cands {
                pencils.entry(key(c)).or_insert((c.psi, c.site.hoop_radius));
            }
        }
        let pencils: std::collections::HashMap<_, _> =
            pencils.into_par_iter().map(|(k, (psi, hoop))| (k, self.pad_pencil(&self.params(psi, hoop)))).collect();
        cands
            .par_iter()
            .map(|c| {
                let source = HoopSource::Wall;
                match pencils.get(&key(c)) {
                    Some(Ok(pencil)) => self.score_pads(pencil, &c.site, c.site.hoop_radius, source),
                    Some(Err(e)) => Err(e.clone()),
                    None => self.score(c, c.site.hoop_radius, source),
                }
            })
            .collect()
    }

    /// The pinch's parameters at yaw `psi` (rad) on a wall of mid-surface hoop radius `hoop_radius` (m).
    fn params(&self, psi: f64, hoop_radius: f64) -> PinchParams {
        PinchParams {
            hoop_radius,
            wall_thickness: self.target.nozzle.wall_thickness,
            force: self.force,
            psi,
            finger: self.finger.clone(),
            wall_material: self.target.nozzle.material,
        }
    }

    /// The contacts' half of a pad pinch's spectrum ([`pinch_grasp`]'s contacts, which do not depend on the site).
    fn pad_pencil(&self, p: &PinchParams) -> Result<ContactPencil, ScoreError> {
        ContactPencil::new(&pinch_contacts(&Vector3::zeros(), &Vector3::x(), &Vector3::z(), p)?)
    }

    /// A pad pinch at `site` scored from its contacts' `pencil`: the line-contact limit's λ alone (the full
    /// analysis's softest mode and per-contact report are not reported here).
    fn score_pads(
        &self,
        pencil: &ContactPencil,
        site: &WallSite,
        hoop_radius: f64,
        source: HoopSource,
    ) -> Result<StabilityReport, ScoreError> {
        let body = pinch_body(&self.target.mass, site);
        let s = pencil.spectrum(&body, &Vector3::zeros(), &ScoreOptions::default())?;
        let l = s.eigenvalues.iter().map(|l| l.is_finite().then_some(*l)).collect();
        let hz = (s.class == StabilityClass::Stable).then(|| s.lambda_min.sqrt() / std::f64::consts::TAU);
        Ok(StabilityReport {
            lambda_min: s.lambda_min,
            eigenvalues: l,
            class: s.class,
            softest_mode_hz: hz,
            model: "planar line-contact limit",
            hoop_radius_m: hoop_radius,
            hoop_radius_source: source,
        })
    }

    /// The candidate scored with the wall's mid-surface hoop radius `hoop_radius` (m).
    fn score(&self, c: &Candidate, hoop_radius: f64, source: HoopSource) -> Result<StabilityReport, ScoreError> {
        let p = self.params(c.psi, hoop_radius);
        if self.planar {
            return self.score_pads(&self.pad_pencil(&p)?, &c.site, hoop_radius, source);
        }
        let site = WallSite { hoop_radius, ..c.site };
        let l = self.scorer.at(&site)?.eigenvalues(&p)?;
        let class = crate::score::ism::classify(&l, ScoreOptions::default().marginal_tolerance)?;
        Ok(StabilityReport {
            lambda_min: l[0],
            eigenvalues: l.iter().map(|x| Some(*x)).collect(),
            class,
            softest_mode_hz: (l[0] > 0.0).then(|| l[0].sqrt() / std::f64::consts::TAU),
            model: "Hertz point contact (spherical tip)",
            hoop_radius_m: hoop_radius,
            hoop_radius_source: source,
        })
    }
}

impl Run<'_> {
    /// Everything after the candidates: stability, reach, clusters, obstacles, pull, selection and the report.
    /// `held_scale` (s⁻²): `cands` are the last frame's grasps ([`HeldGrasps`]), each its own cluster, their
    /// stiffness terms on the λ_min scale of the search that found them, and the cloud read only about them.
    fn grasps(
        &mut self,
        cloud: &PointCloud,
        target: &Target,
        cands: &[Candidate],
        held_scale: Option<f64>,
    ) -> Result<Vec<GraspReport>, PlanError> {
        let (cfg, rim) = (self.cfg, self.rim);
        self.counts.candidates = cands.len();
        let t = Instant::now();
        let scoring = Scoring::new(self, target)?;
        let pulling = Pulling::new(cfg, rim, target, scoring.force).map_err(|e| self.warnings.push(e)).ok();
        let stable = self.stability(&scoring, cands)?;
        let mut alive = self.reachability(cands, stable)?;
        self.timing.score = ms(t);
        let t = Instant::now();
        // Independent pieces of work on the cloud and the candidates, side by side: what the cloud sees of the
        // wall (for the ranking and the curvature cross-check), the clusters, the obstacles, and an axisymmetric
        // pull's resistance for each (ψ, insertion depth) pair (`Run::pull`).
        let features = self.features(cands, &alive);
        let k = select::cluster_count(rim.arc_coverage_deg, alive.len());
        let (g, collision) = (&cfg.gripper, cfg.collision);
        // Held grasps: the support about their contacts only.
        let focus: Option<Vec<[f64; 3]>> =
            held_scale.map(|_| cands.iter().flat_map(|c| c.contacts.iter().map(|k| k.position)).collect());
        let (seen, (labels, (obstacles, pulled))) = rayon::join(
            || Seen::new(cloud, rim, target, focus.as_deref()),
            || {
                rayon::join(
                    || match held_scale {
                        Some(_) => (0..features.len()).collect(),
                        None => select::cluster(&features, k),
                    },
                    || {
                        rayon::join(
                            || Obstacles::new(cloud, rim, target, g, cands, collision),
                            || pulling.as_ref().map(|p| pull_pairs(p, cands, &alive)).unwrap_or_default(),
                        )
                    },
                )
            },
        );
        self.counts.pull_computed += pulled.1;
        self.pulled = pulled.0;
        let prepared_ms = ms(t);
        let t = Instant::now();
        self.rank(cands, &mut alive, &seen, held_scale.unwrap_or(0.0));
        let rank_ms = ms(t);
        let t = Instant::now();
        let chosen = self.select(target, cands, &mut alive, &labels, &obstacles, pulling.as_ref())?;
        self.timing.select = prepared_ms + ms(t);
        let t = Instant::now();
        let grasps = self.report(cands, &alive, &chosen, &seen, &scoring, pulling.as_ref());
        self.timing.geometry = ms(t) + rank_ms;
        Ok(grasps)
    }

    fn no_grasp(&self, reason: NoGraspReason) -> PlanError {
        PlanError::NoGrasp { reason, rim: Box::new(self.rim.clone()), counts: Box::new(self.counts.clone()) }
    }

    /// Candidates on the observed arc (and the rest with `include_inferred`).
    fn candidates(&mut self, target: &Target) -> Result<Vec<Candidate>, PlanError> {
        let t = Instant::now();
        let (g, rim) = (&self.cfg.gripper, self.rim);
        let cands = candidates::generate(rim, target, g, &self.cfg.candidates, |a| rim.observed_at(a));
        self.timing.candidates += ms(t);
        self.counts.candidates = cands.len();
        if cands.is_empty() {
            return Err(self.no_grasp(NoGraspReason::NoCandidates {
                stroke_m: g.stroke,
                pad_length_m: g.pad.length,
                finger_length_m: g.finger.length,
                wall_thickness_m: target.nozzle.wall_thickness,
            }));
        }
        Ok(cands)
    }

    /// The candidates that the held grasps can take ([`held_candidates`] among [`HeldAim::may_take`]'s: the same
    /// choice as among all of [`Self::candidates`]).
    fn held_candidates(&mut self, target: &Target, held: &HeldGrasps) -> Vec<Candidate> {
        let t = Instant::now();
        let mine = build_held(self.cfg, self.rim, target, held);
        self.timing.candidates += ms(t);
        mine
    }

    /// Stability of every candidate (the closed form for spherical tips, ~1 µs each; the full model for flat
    /// pads): only stable ones go on; a marginal one (λ_min within the tolerance of 0) has a direction with no
    /// restoring stiffness.
    fn stability(&mut self, scoring: &Scoring, cands: &[Candidate]) -> Result<Vec<Scored>, PlanError> {
        let all = scoring.score_all(cands);
        let c = &mut self.counts;
        c.unscorable = all.iter().filter(|s| s.is_err()).count();
        c.marginal = all.iter().filter(|s| s.as_ref().is_ok_and(|s| s.class == StabilityClass::Marginal)).count();
        c.unstable = all.iter().filter(|s| s.as_ref().is_ok_and(|s| s.class == StabilityClass::Unstable)).count();
        let first_error = all.iter().find_map(|s| s.as_ref().err()).cloned();
        let stable: Vec<Scored> = all
            .into_iter()
            .enumerate()
            .filter_map(|(index, s)| s.ok().filter(|s| s.class == StabilityClass::Stable).map(|s| (index, s)))
            .map(|(index, stability)| Scored {
                index,
                stability,
                reach: None,
                score: 0.0,
                terms: ScoreTerms::default(),
                pull: None,
                observed: [false; 2],
            })
            .collect();
        if stable.is_empty() {
            let c = &self.counts;
            let reason = match first_error {
                Some(first) if c.unscorable == cands.len() => {
                    NoGraspReason::Unscorable { candidates: cands.len(), first }
                }
                _ => NoGraspReason::NoneStable {
                    candidates: cands.len(),
                    unstable: c.unstable,
                    marginal: c.marginal,
                    unscorable: c.unscorable,
                },
            };
            return Err(self.no_grasp(reason));
        }
        Ok(stable)
    }

    /// Reachability, when a setup places the camera relative to a robot: the unreachable are counted by kind.
    fn reachability(&mut self, cands: &[Candidate], mut stable: Vec<Scored>) -> Result<Vec<Scored>, PlanError> {
        let Some(setup) = &self.cfg.setup else {
            self.warnings.push(
                "reachability not checked: no setup given (pass --setup with calibrated camera-to-base extrinsics)"
                    .into(),
            );
            return Ok(stable);
        };
        stable.par_iter_mut().for_each(|s| {
            s.reach = Some(grasp_reachability(setup, &(setup.camera_to_base * cands[s.index].tcp)));
        });
        let n = stable.len();
        let mut alive = Vec::with_capacity(n);
        for s in stable {
            match &s.reach {
                Some(r) if !r.reachable => {
                    if let Some(why) = &r.reason {
                        *self.counts.unreachable.entry(why.kind()).or_default() += 1;
                    }
                }
                _ => alive.push(s),
            }
        }
        if alive.is_empty() {
            let by_kind = self.counts.unreachable.clone();
            return Err(self.no_grasp(NoGraspReason::Unreachable { stable: n, by_kind }));
        }
        Ok(alive)
    }

    /// The stiffness and reachability terms, their product as the preliminary score (the pull term comes in
    /// [`Self::select`]), and which contacts the cloud sees. The stiffness term is λ_min over the largest λ_min
    /// among `alive` and `scale` (s⁻²).
    fn rank(&mut self, cands: &[Candidate], alive: &mut [Scored], seen: &Seen, scale: f64) {
        let best = alive.iter().map(|s| s.stability.lambda_min).fold(scale.max(0.0), f64::max);
        alive.par_iter_mut().for_each(|s| {
            let l = s.stability.lambda_min.max(0.0);
            s.terms.stiffness = if best > 0.0 { l / best } else { 0.0 };
            s.terms.reach = s.reach.as_ref().map(|r| r.score);
            s.score = s.terms.combined();
            s.observed = cands[s.index].contacts.each_ref().map(|c| seen.sees(c));
        });
        self.counts.clustered = alive.len();
    }

    /// The pull term of `members` (indices into `alive`) that have none yet, in parallel; a candidate whose pull
    /// cannot be computed gets a pull term of 0 (the count says how many).
    fn pull(&mut self, pulling: Option<&Pulling>, cands: &[Candidate], alive: &mut [Scored], members: &[usize]) {
        let Some(p) = pulling else { return };
        let todo: Vec<usize> = members.iter().copied().filter(|&j| alive[j].terms.pull.is_none()).collect();
        // Pulled along the axis, the rim's symmetry makes one (ψ, depth) pair's problem the same at every azimuth
        // (rotated): every pair among the candidates was solved once beside the clustering (`pull_pairs`).
        let shared = |j: usize| {
            p.axisymmetric().then(|| pair_key(&cands[alive[j].index])).and_then(|k| self.pulled.get(&k)).cloned()
        };
        let solve: Vec<usize> = todo.iter().copied().filter(|&j| shared(j).is_none()).collect();
        let solved: std::collections::HashMap<usize, PullResult> = solve
            .par_iter()
            .map(|&j| {
                let c = &cands[alive[j].index];
                (j, p.report(&c.tcp, &c.contacts, c.insertion_depth))
            })
            .collect();
        self.counts.pull_computed += solved.len();
        let results: Vec<_> = todo.iter().map(|&j| (j, shared(j).unwrap_or_else(|| solved[&j].clone()))).collect();
        for (j, r) in results {
            match r {
                Ok(rep) => {
                    alive[j].terms.pull = Some(pull_term(rep.margin));
                    alive[j].score = alive[j].terms.combined();
                    alive[j].pull = Some(rep);
                }
                // A pull that cannot be computed is not known to hold: its term is 0, so the candidate ranks below
                // every one whose pull is known (and is not tried again).
                Err(e) => {
                    alive[j].terms.pull = Some(0.0);
                    alive[j].score = alive[j].terms.combined();
                    self.counts.pull_failed += 1;
                    if self.counts.pull_failed == 1 {
                        self.warnings.push(format!(
                            "no pull resistance for some candidates ({e}): ranked as if they held nothing"
                        ));
                    }
                }
            }
        }
    }

    /// What clustering sees of each candidate in `alive` (in its order): where it grasps the rim and its approach
    /// in the rim's frame.
    fn features(&self, cands: &[Candidate], alive: &[Scored]) -> Vec<Feature> {
        let to_rim = rim_frame(self.rim).rotation.inverse();
        alive
            .iter()
            .map(|s| Feature {
                azimuth: cands[s.index].azimuth,
                approach: to_rim * (cands[s.index].tcp.rotation * Vector3::z()),
            })
            .collect()
    }

    /// Each cluster (`labels`: one per member of `alive`) best first until a collision-free grasp against
    /// `obstacles`: (index into `alive`, cluster), best first, at most `top`. Scores equal to 1e-6 (a spherical
    /// tip's K_o does not depend on ψ, claim 4) prefer the smaller |ψ| (the paper's nominal ψ = 0), then contacts
    /// the camera sees (the data backs the model there), then the candidate order.
    fn select(
        &mut self,
        target: &Target,
        cands: &[Candidate],
        alive: &mut [Scored],
        labels: &[usize],
        obstacles: &Obstacles,
        pulling: Option<&Pulling>,
    ) -> Result<Vec<(usize, usize)>, PlanError> {
        let (g, wall) = (&self.cfg.gripper, target.nozzle.wall_thickness);
        self.counts.clusters = labels.iter().copied().max().map_or(0, |m| m + 1);
        let order = self.cluster_order(pulling, cands, alive, labels);
        // Each cluster's members in order until one is free. The clusters take their turns side by side: in each
        // round every cluster still looking checks its next member, the checks in parallel (the same checks, and
        // so the same counts, as one cluster after another).
        let mut next = vec![0usize; order.len()];
        let mut free: Vec<Option<usize>> = vec![None; order.len()];
        let mut looking: Vec<usize> = (0..order.len()).filter(|&k| !order[k].is_empty()).collect();
        while !looking.is_empty() {
            let round: Vec<usize> = looking.iter().map(|&k| order[k][next[k]]).collect();
            self.pull(pulling, cands, alive, &round);
            let hits: Vec<_> = round.par_iter().map(|&j| obstacles.check(&cands[alive[j].index], g, wall)).collect();
            let mut still = Vec::new();
            for ((&k, &j), hit) in looking.iter().zip(&round).zip(hits) {
                self.counts.collision_checked += 1;
                match hit {
                    None => free[k] = Some(j),
                    Some(hit) => {
                        *self.counts.collision.entry(hit.kind()).or_default() += 1;
                        next[k] += 1;
                        if next[k] < order[k].len() {
                            still.push(k);
                        }
                    }
                }
            }
            looking = still;
        }
        let mut chosen: Vec<(usize, usize)> =
            order.iter().zip(&free).filter_map(|(members, f)| f.map(|j| (j, labels[members[0]]))).collect();
        if chosen.is_empty() {
            let (checked, by_kind) = (self.counts.collision_checked, self.counts.collision.clone());
            return Err(self.no_grasp(NoGraspReason::AllCollide { checked, by_kind }));
        }
        chosen.sort_by_key(|&(j, _)| rank_key(cands, alive, j));
        chosen.truncate(self.cfg.top.max(1));
        Ok(chosen)
    }

    /// Each cluster's members (indices into `alive`) in the order their collisions are checked: first its
    /// shortlist, the best by stiffness · reach of each (ψ, insertion depth) pair, with the pull term and ranked by
    /// the combined score; then the rest in the preliminary order.
    fn cluster_order(
        &mut self,
        pulling: Option<&Pulling>,
        cands: &[Candidate],
        alive: &mut [Scored],
        labels: &[usize],
    ) -> Vec<Vec<usize>> {
        let mut order: Vec<Vec<usize>> = (0..self.counts.clusters)
            .map(|cl| {
                let mut members: Vec<usize> = (0..alive.len()).filter(|&j| labels[j] == cl).collect();
                members.sort_by_key(|&j| rank_key(cands, alive, j));
                members
            })
            .collect();
        let shortlists: Vec<Vec<usize>> = order.iter().map(|m| shortlist(cands, alive, m)).collect();
        self.pull(pulling, cands, alive, &shortlists.concat());
        for (members, short) in order.iter_mut().zip(&shortlists) {
            let mut head = short.clone();
            head.sort_by_key(|&j| rank_key(cands, alive, j));
            let rest = members.iter().copied().filter(|j| !short.contains(j));
            *members = head.into_iter().chain(rest).collect();
        }
        order
    }

    /// The reported grasps, with the cloud's curvature at their seen contacts; where it disagrees with the wall's
    /// by more than its error bar, the wall there is not what the rim says (a dent, a local flat), and that grasp
    /// is scored on the measured hoop radius.
    fn report(
        &mut self,
        cands: &[Candidate],
        alive: &[Scored],
        chosen: &[(usize, usize)],
        seen: &Seen,
        scoring: &Scoring,
        pulling: Option<&Pulling>,
    ) -> Vec<GraspReport> {
        let cfg = self.cfg;
        let mut grasps: Vec<GraspReport> = chosen
            .iter()
            .enumerate()
            .map(|(rank, &(j, cluster))| grasp_report(&cands[alive[j].index], &alive[j], rank + 1, cluster, cfg))
            .collect();
        seen.measure(&mut grasps, 0.3 * scoring.target.nozzle.exit_radius);
        let mut rescored = false;
        for (g, &(j, _)) in grasps.iter_mut().zip(chosen) {
            rescored |= self.rescore_measured(g, &cands[alive[j].index], scoring, pulling);
        }
        if let Some(p) = grasps.first().and_then(|g| g.pull.as_ref()).filter(|p| p.margin < 1.0) {
            self.warnings.push(format!(
                "the best grasp would slip under the {} pull: it holds up to {:.2} m/s² (margin {:.2}); pull slower",
                cfg.profile, p.resistance.a_max_m_s2, p.margin
            ));
        }
        if rescored {
            grasps.sort_by(|a, b| b.score.total_cmp(&a.score));
            for (k, g) in grasps.iter_mut().enumerate() {
                g.rank = k + 1;
            }
        }
        self.warnings.extend(mark_equivalent(&mut grasps));
        grasps
    }

    /// Re-scores grasp `g` (candidate `c`) on the hoop radius its seen contacts' curvature measures, where that
    /// disagrees with the wall's by more than its error bar and the grasp stays stable; true when it did.
    fn rescore_measured(
        &mut self,
        g: &mut GraspReport,
        c: &Candidate,
        scoring: &Scoring,
        pulling: Option<&Pulling>,
    ) -> bool {
        let Some(r) = measured_hoop_radius(&g.contacts, scoring.target.nozzle.wall_thickness) else { return false };
        let Ok(s) = scoring.score(c, r, HoopSource::ContactCurvature) else { return false };
        if s.class != StabilityClass::Stable {
            return false;
        }
        if g.stability.lambda_min > 0.0 {
            g.score_terms.stiffness *= s.lambda_min / g.stability.lambda_min;
        }
        self.warnings.push(format!(
            "grasp at azimuth {:.0}°: the cloud's curvature at the contact gives a hoop radius of {:.1} mm where the \
             wall's is {:.1} mm; scored on the measured one (λ_min {:.3e} → {:.3e} s⁻²)",
            g.azimuth.to_degrees(),
            r * 1e3,
            g.stability.hoop_radius_m * 1e3,
            g.stability.lambda_min,
            s.lambda_min
        ));
        g.stability = s;
        for k in &mut g.contacts {
            k.source.curvature = crate::segment::Source::Measured;
        }
        // The measured curvature changes a Hertz patch's size, so the pull goes again on these contacts.
        if let Some(p) = pulling.and_then(|p| p.report(&g.pose.isometry(), &g.contacts, g.insertion_depth).ok()) {
            g.score_terms.pull = Some(pull_term(p.margin));
            g.pull = Some(p);
        }
        g.score = g.score_terms.combined();
        true
    }
}

/// One candidate as reported: poses (camera, and base with a setup), pre-grasp, contacts with what the cloud
/// sees, stability, reachability and score.
fn grasp_report(c: &Candidate, s: &Scored, rank: usize, cluster: usize, cfg: &PlanConfig) -> GraspReport {
    let mut contacts = c.contacts.to_vec();
    for (k, o) in contacts.iter_mut().zip(s.observed) {
        k.observed = o;
    }
    let pre = c.tcp * nalgebra::Translation3::new(0.0, 0.0, -cfg.collision.pregrasp_offset);
    let pose = PoseReport::new(&c.tcp, "camera");
    GraspReport {
        rank,
        cluster,
        pregrasp: PregraspReport { position: pre.translation.vector.into(), orientation_xyzw: pose.orientation_xyzw },
        pose,
        pose_base: cfg.setup.as_ref().map(|st| PoseReport::new(&(st.camera_to_base * c.tcp), "base")),
        psi: c.psi,
        insertion_depth: c.insertion_depth,
        opening_width: c.opening_width,
        azimuth: c.azimuth,
        observed: c.observed,
        contacts,
        stability: s.stability.clone(),
        reachability: s.reach.as_ref().map(|r| ReachReport {
            reachable: r.reachable,
            joints: r.joints,
            manipulability: r.manipulability,
            joint_margin: r.joint_margin,
            alignment_deg: r.alignment_deg,
            score: r.score,
        }),
        score: s.score,
        score_terms: s.terms,
        equivalent_to_rank: None,
        pull: s.pull.clone(),
    }
}

/// Relative score difference under which two grasps are equivalent (the tie-breaks, not the score, order them).
pub const EQUIVALENT_SCORE: f64 = 1e-3;

/// Marks each grasp whose score equals the one ranked above it (within [`EQUIVALENT_SCORE`]) as equivalent to the
/// first of its group, and says so.
fn mark_equivalent(grasps: &mut [GraspReport]) -> Option<String> {
    let mut groups = Vec::new();
    for k in 1..grasps.len() {
        let (a, b) = (grasps[k - 1].score, grasps[k].score);
        if (a - b).abs() <= EQUIVALENT_SCORE * a.abs().max(b.abs()) {
            let head = grasps[k - 1].equivalent_to_rank.unwrap_or(grasps[k - 1].rank);
            grasps[k].equivalent_to_rank = Some(head);
            match groups.last_mut() {
                Some((h, last)) if *h == head => *last = grasps[k].rank,
                _ => groups.push((head, grasps[k].rank)),
            }
        }
    }
    (!groups.is_empty()).then(|| {
        let g: Vec<String> = groups.iter().map(|(a, b)| format!("{a}–{b}")).collect();
        format!(
            "grasps {} are equivalent: their scores agree within {:.1} % (the rim's symmetry about its axis, where the \
             pull and reach do not tell them apart); among them the order is |ψ|, seen contacts, then azimuth, not a \
             preference",
            g.join(", "),
            EQUIVALENT_SCORE * 100.0
        )
    })
}

/// The ranking order of candidate `j` of `alive`: the score (to 1e-6) best first; among equal scores (a spherical
/// tip's K_o does not depend on ψ, claim 4) the smaller |ψ| (the paper's nominal ψ = 0), then contacts the camera
/// sees (the data backs the model there), then the candidate order.
fn rank_key(cands: &[Candidate], alive: &[Scored], j: usize) -> (std::cmp::Reverse<i64>, i64, usize, usize) {
    let s = &alive[j];
    let psi_mdeg = (cands[s.index].psi.abs().to_degrees() * 1e3).round() as i64;
    let unseen = s.observed.iter().filter(|o| !**o).count();
    (std::cmp::Reverse((s.score * 1e6).round() as i64), psi_mdeg, unseen, j)
}

/// The first member (in `members`' order) of each distinct (ψ, insertion depth) pair.
fn shortlist(cands: &[Candidate], alive: &[Scored], members: &[usize]) -> Vec<usize> {
    let mut seen = std::collections::HashSet::new();
    members.iter().copied().filter(|&j| seen.insert(pair_key(&cands[alive[j].index]))).collect()
}

/// An axisymmetric pull's resistance for every (ψ, insertion depth) pair among the candidates in `alive`, each
/// solved (in parallel) for the pair's first candidate, and how many were solved; nothing when the pull is not
/// axisymmetric.
fn pull_pairs(
    p: &Pulling,
    cands: &[Candidate],
    alive: &[Scored],
) -> (std::collections::HashMap<(i64, i64), PullResult>, usize) {
    if !p.axisymmetric() {
        return Default::default();
    }
    let mut first = std::collections::HashMap::new();
    for s in alive {
        first.entry(pair_key(&cands[s.index])).or_insert(s.index);
    }
    // Reflected in the plane of the axis and the grasp point (the meridian plane, which holds both contacts and
    // their normals), a pinch at −ψ is the one at ψ: the same problem mirrored (the pull along the axis, the
    // target's mass on it, as the rotation above already takes it), with the same answer (the solver's two agree
    // to ~1e-11 on the sample; a test holds them to 1e-8). So (−ψ, d) takes (ψ, d)'s when both occur.
    let mirrored = |k: &(i64, i64)| k.0 < 0 && first.contains_key(&(-k.0, k.1));
    let mut solved: std::collections::HashMap<(i64, i64), PullResult> = first
        .par_iter()
        .filter(|(k, _)| !mirrored(k))
        .map(|(k, &i)| {
            let c = &cands[i];
            (*k, p.report(&c.tcp, &c.contacts, c.insertion_depth))
        })
        .collect();
    let count = solved.len();
    for k in first.keys().filter(|k| mirrored(k)) {
        let r = solved[&(-k.0, k.1)].clone();
        solved.insert(*k, r);
    }
    (solved, count)
}

/// A candidate's (ψ, insertion depth) pair, as integers (µrad, 0.1 µm).
fn pair_key(c: &Candidate) -> (i64, i64) {
    ((c.psi * 1e6).round() as i64, (c.insertion_depth * 1e7).round() as i64)
}

/// How far (m) about a focus point [`rim_support`] keeps the support: the largest patch [`Seen::measure`] reads
/// (6 cm) and a voxel's diagonal, so every voxel within the patch is whole.
const FOCUS_REACH: f64 = 0.06 + 0.005;

/// Cloud points near the fitted wall (within 6 cm of the rim circle), voxel-thinned to 2 mm: the support for the
/// curvature cross-check. With `focus`, only those within [`FOCUS_REACH`] of one of its points.
fn rim_support(cloud: &PointCloud, rim: &Rim, target: &Target, focus: Option<&[[f64; 3]]>) -> Vec<[f32; 3]> {
    let to_target = rim_frame(rim).inverse();
    let r = target.nozzle.exit_radius;
    // Only the pixels that can see the region (a sphere about the rim's centre that holds it, or the spheres about
    // the focus points).
    let reach = ((r + 0.06f64).powi(2) + 0.08f64.powi(2)).sqrt() + 0.01;
    let spheres: Vec<[f32; 3]> = focus.unwrap_or_default().iter().map(|p| p.map(|x| x as f32)).collect();
    let rows = match focus {
        Some(f) => {
            cloud.spans_in_view(&f.iter().map(|p| crate::cloud::sphere_view_box(*p, FOCUS_REACH)).collect::<Vec<_>>())
        }
        None => cloud.rows_in_view(crate::cloud::sphere_view_box(rim.center, reach)),
    };
    let focus2 = (FOCUS_REACH * FOCUS_REACH) as f32;
    let in_focus = |p: &[f32; 3]| focus.is_none() || spheres.iter().any(|c| crate::cloud::dist2(p, c) < focus2);
    let (centre, reach2) = (rim.center.map(|x| x as f32), (reach * reach) as f32);
    let (rho2_lo, rho2_hi) = (if r > 0.06 { (r - 0.06).powi(2) } else { -1.0 }, (r + 0.06).powi(2));
    // The sphere's depths (in the scan's loop), then the sphere itself (f32, camera frame), then the annular region
    // in the rim's frame.
    let z_range = [centre[2] - reach as f32, centre[2] + reach as f32];
    let mut c = PointCloud::from_positions(crate::cloud::filter_map_rows(&rows, z_range, |p| {
        if crate::cloud::dist2(p, &centre) > reach2 || !is_finite(p) || !in_focus(p) {
            return None;
        }
        // |ρ − r| < 6 cm as ρ² between the squared bounds: no square root per point.
        let q = to_target * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let rho2 = q.x * q.x + q.y * q.y;
        (q.z < 0.01 && q.z > -0.08 && rho2 < rho2_hi && rho2 > rho2_lo).then_some(*p)
    }));
    filter::voxel_grid(&mut c, 0.002);
    c.positions
}

/// The mid-wall hoop radius (m) that the seen contacts' measured curvature gives, where it disagrees with the
/// model's hoop curvature by more than its error bar, 3 σ (at 1 σ a third of all contacts would disagree by
/// chance), and has the model's sign: the outer face's larger
/// principal curvature is 1/(r + t/2), the inner face's more negative one −1/(r − t/2). The mean over such
/// contacts; `None` where none disagrees.
fn measured_hoop_radius(contacts: &[ContactPoint], wall: f64) -> Option<f64> {
    let r: Vec<f64> = contacts
        .iter()
        .filter_map(|c| {
            let (m, s) = (c.measured_curvatures?, c.measured_curvature_sigma?);
            let (k, offset) = match c.side {
                crate::grasp::Side::Outer => (m[0], -0.5 * wall),
                crate::grasp::Side::Inner => (m[1], 0.5 * wall),
            };
            let model = c.curvatures[0];
            ((k - model).abs() > 3.0 * s && k * model > 0.0).then(|| 1.0 / k.abs() + offset)
        })
        .filter(|r| r.is_finite() && *r > 0.0)
        .collect();
    (!r.is_empty()).then(|| r.iter().sum::<f64>() / r.len() as f64)
}

/// What the cloud sees of the wall near the rim: the support points, and for a full search a kd-tree over them.
struct Seen {
    support: Vec<[f32; 3]>,
    /// `None` about held grasps: their few dozen queries scan the ~10k support points in fewer instructions than
    /// the tree's build (~600 a point) takes.
    tree: Option<kiddo::ImmutableKdTree<f32, 3>>,
    eye: Vector3<f64>,
    sensor: crate::cloud::sensor::Sensor,
}

/// Two, for a k-d search that stops there.
const TWO: std::num::NonZero<usize> = std::num::NonZero::new(2).unwrap();

impl Seen {
    /// The support of the whole rim, or with `focus` of the region about those points (contacts) that
    /// [`Self::sees`] and [`Self::measure`] read there.
    fn new(cloud: &PointCloud, rim: &Rim, target: &Target, focus: Option<&[[f64; 3]]>) -> Self {
        let support = rim_support(cloud, rim, target, focus);
        let tree = (focus.is_none() && !support.is_empty()).then(|| kiddo::ImmutableKdTree::new_from_slice(&support));
        let sensor = crate::cloud::sensor::Sensor::of(cloud);
        Self { support, tree, eye: Vector3::from(cloud.viewpoint.map(f64::from)), sensor }
    }

    /// A contact's face is seen: two support points within the noise band of it (the search stops at two), and the
    /// face turned toward the camera (the other face is only a wall's thickness behind).
    fn sees(&self, c: &ContactPoint) -> bool {
        let p = Vector3::from(c.position);
        let band2 = ((0.004 + 3.0 * self.sensor.sigma(p.z)) as f32).powi(2);
        let q = [p.x as f32, p.y as f32, p.z as f32];
        Vector3::from(c.normal).dot(&(self.eye - p)) > 0.0
            && match &self.tree {
                Some(tree) => tree.nearest_n_within::<kiddo::SquaredEuclidean>(&q, band2, TWO, false).len() >= 2,
                None => self.support.iter().filter(|s| crate::geometry::dist2_kd(s, &q) <= band2).nth(1).is_some(),
            }
    }

    /// Measures the curvature at the seen contacts of the reported grasps, in one batch.
    fn measure(&self, grasps: &mut [GraspReport], patch_radius: f64) {
        let view = self.eye.map(|x| x as f32).into();
        let queries: Vec<[f32; 3]> = grasps
            .iter()
            .flat_map(|g| g.contacts.iter())
            .filter(|c| c.observed)
            .map(|c| c.position.map(|x| x as f32))
            .collect();
        if queries.is_empty() || self.support.is_empty() {
            return;
        }
        let radius = patch_radius.clamp(0.015, 0.06) as f32;
        // The support's tree from the ranking serves the fits too (about held grasps, a scan of the support).
        let search = self.tree.as_ref().map_or(crate::geometry::Search::Scan, crate::geometry::Search::Tree);
        let geo = crate::geometry::estimate_at(&self.support, search, &queries, radius, view, 20);
        for (k, c) in grasps.iter_mut().flat_map(|g| g.contacts.iter_mut()).filter(|c| c.observed).enumerate() {
            if geo.k1[k].is_finite() {
                c.measured_curvatures = Some([geo.k1[k] as f64, geo.k2[k] as f64]);
                c.measured_curvature_sigma = Some(geo.curvature_sigma[k] as f64);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::Side;

    #[test]
    fn an_axial_pull_at_minus_psi_holds_what_it_holds_at_psi() {
        // On the sample frame's rim, each (ψ, depth) pinch solved directly at ψ and at −ψ, at three azimuths, for
        // flat pads and spheres: the same resistance, normal forces and friction use (the mirror `pull_pairs`
        // relies on).
        let cloud = crate::cloud::io::read(std::path::Path::new("data/star24c-lab-depth.png"), None).unwrap();
        for gripper in ["robotiq-2f85", "robotiq-2f85-sphere10"] {
            let cfg = PlanConfig::new(crate::models::target("star24c").unwrap(), Gripper::load(gripper).unwrap());
            let plan = plan(&cloud, &cfg).unwrap();
            let target = cfg.target.clone();
            let p = Pulling::new(&cfg, &plan.rim, &target, cfg.gripper.force).unwrap();
            assert!(p.axisymmetric());
            let cands = candidates::generate(&plan.rim, &target, &cfg.gripper, &cfg.candidates, |_| true);
            let mut pairs = 0;
            for c in
                cands.iter().filter(|c| c.psi > 0.0 && [0, 24, 51].contains(&((c.azimuth / 0.0872665).round() as i64)))
            {
                let m = cands
                    .iter()
                    .find(|m| m.azimuth == c.azimuth && m.insertion_depth == c.insertion_depth && m.psi == -c.psi)
                    .unwrap();
                let (a, b) = (
                    p.report(&c.tcp, &c.contacts, c.insertion_depth).unwrap(),
                    p.report(&m.tcp, &m.contacts, m.insertion_depth).unwrap(),
                );
                let (ra, rb) = (&a.resistance, &b.resistance);
                assert!((ra.a_max_m_s2 / rb.a_max_m_s2 - 1.0).abs() < 1e-8, "{gripper} ψ {}: {ra:?} vs {rb:?}", c.psi);
                for (x, y) in ra.normal_forces_n.iter().zip(&rb.normal_forces_n) {
                    assert!((x - y).abs() < 1e-6, "{gripper}: {x} vs {y} N");
                }
                for (x, y) in ra.friction_use.iter().zip(&rb.friction_use) {
                    assert!((x - y).abs() < 1e-6, "{gripper}: friction use {x} vs {y}");
                }
                assert_eq!(a.direction, b.direction);
                pairs += 1;
            }
            assert!(pairs >= 9, "{gripper}: {pairs} pairs");
        }
    }

    #[test]
    fn the_held_grasps_take_the_same_candidates_from_those_built_for_them_as_from_all() {
        // The lab sample's grasps held on its rim (with gaps in its arc), their TCPs turned about the axis by 0 to 3
        // azimuth steps and their azimuths moved by up to half a step (so that either the kept azimuth or the TCP's
        // decides): the candidates built for them (`build_held`) give the choice that every candidate gives.
        let cloud = crate::cloud::io::read(std::path::Path::new("data/star24c-lab-depth.png"), None).unwrap();
        let cfg = PlanConfig::new(crate::models::target("star24c").unwrap(), Gripper::load("robotiq-2f85").unwrap());
        let plan = plan(&cloud, &cfg).unwrap();
        // Its arc with gaps of one and of three 10° bins, so that the nearest candidate can lie a bin away.
        let mut rim = plan.rim.clone();
        for b in [4, 12, 13, 14, 20, 27] {
            rim.arc_bins[b] = false;
        }
        let (rim, target, step) = (&rim, &cfg.target, cfg.candidates.azimuth_step);
        let all = candidates::generate(rim, target, &cfg.gripper, &cfg.candidates, |a| rim.observed_at(a));
        let held = HeldGrasps::of(&plan).unwrap();
        let (centre, axis) = (Point3::from(rim.center), nalgebra::Unit::new_normalize(Vector3::from(rim.axis)));
        let mut taken = 0;
        for turn in [0.0, 0.4, 0.75, 1.2, 1.5, 1.8, 2.4, 3.1] {
            for shift in [0.0, 0.3, -0.5] {
                let r = nalgebra::Rotation3::from_axis_angle(&axis, turn * step);
                let moved = HeldGrasps {
                    grasps: held
                        .grasps
                        .iter()
                        .map(|h| HeldGrasp {
                            tcp: (centre + r * (Point3::from(h.tcp) - centre)).coords.into(),
                            azimuth: h.azimuth + shift * step,
                            ..*h
                        })
                        .collect(),
                    ..held.clone()
                };
                let aims = HeldAim::all(&moved, rim, step);
                let built = all.iter().filter(|c| aims.iter().any(|a| a.may_take(c.azimuth, c.insertion_depth, c.psi)));
                assert!(built.count() * 10 < all.len(), "built for the held grasps");
                let (from_all, from_some) =
                    (held_candidates(&all, &moved, rim, step), build_held(&cfg, rim, target, &moved));
                let key = |c: &Candidate| (c.azimuth, c.psi, c.insertion_depth, c.tcp);
                assert_eq!(
                    from_all.iter().map(key).collect::<Vec<_>>(),
                    from_some.iter().map(key).collect::<Vec<_>>(),
                    "turned {turn} steps, shifted {shift}"
                );
                taken += from_all.len();
            }
        }
        // Most turns keep grasps (within 1.5 steps), the largest lose them.
        assert!(taken > 2 * held.grasps.len(), "{taken}");
        // One grasp turned all the way round in fractions of a step, past the ends of the observed arc, where the
        // candidate nearest its azimuth can lie more than half a step away.
        let h0 = held.grasps[0];
        let (mut kept, mut lost) = (0, 0);
        for k in 0..(8.0 * std::f64::consts::TAU / step) as usize {
            let turn = k as f64 * step / 8.0;
            let r = nalgebra::Rotation3::from_axis_angle(&axis, turn);
            for shift in [0.0, 0.7, -1.4] {
                let one = HeldGrasps {
                    grasps: vec![HeldGrasp {
                        tcp: (centre + r * (Point3::from(h0.tcp) - centre)).coords.into(),
                        azimuth: h0.azimuth + turn + shift * step,
                        ..h0
                    }],
                    ..held.clone()
                };
                let (a, b) = (held_candidates(&all, &one, rim, step), build_held(&cfg, rim, target, &one));
                assert_eq!(a.len(), b.len(), "turned {turn} rad, shifted {shift}");
                assert!(a.iter().zip(&b).all(|(a, b)| a.azimuth == b.azimuth && a.tcp == b.tcp));
                if a.is_empty() { lost += 1 } else { kept += 1 }
            }
        }
        assert!(kept > 0 && lost > 0, "{kept} kept, {lost} lost");
    }

    #[test]
    fn the_support_about_held_grasps_sees_and_measures_what_the_whole_rims_does() {
        // The lab sample's reported grasps: the support about their contacts alone (scanned, no k-d tree) and the
        // whole rim's (with its tree) agree on which contacts are seen and on the curvature measured there.
        let cloud = crate::cloud::io::read(std::path::Path::new("data/star24c-lab-depth.png"), None).unwrap();
        let cfg = PlanConfig::new(crate::models::target("star24c").unwrap(), Gripper::load("robotiq-2f85").unwrap());
        let plan = plan(&cloud, &cfg).unwrap();
        let contacts: Vec<ContactPoint> = plan.grasps.iter().flat_map(|g| g.contacts.iter().cloned()).collect();
        let focus: Vec<[f64; 3]> = contacts.iter().map(|c| c.position).collect();
        let whole = Seen::new(&cloud, &plan.rim, &cfg.target, None);
        let held = Seen::new(&cloud, &plan.rim, &cfg.target, Some(&focus));
        assert!(whole.tree.is_some() && held.tree.is_none() && held.support.len() < whole.support.len());
        let seen: Vec<bool> = contacts.iter().map(|c| whole.sees(c)).collect();
        assert_eq!(seen, contacts.iter().map(|c| held.sees(c)).collect::<Vec<_>>());
        assert!(seen.iter().any(|s| *s) && seen.iter().any(|s| !s), "{seen:?}");
        let (mut a, mut b) = (plan.grasps.clone(), plan.grasps.clone());
        whole.measure(&mut a, 0.3 * cfg.target.nozzle.exit_radius);
        held.measure(&mut b, 0.3 * cfg.target.nozzle.exit_radius);
        let measured = |g: &[GraspReport]| -> Vec<_> {
            g.iter().flat_map(|g| g.contacts.iter().map(|c| c.measured_curvatures)).collect()
        };
        assert_eq!(measured(&a), measured(&b));
        assert!(measured(&a).iter().any(Option::is_some));
    }

    use crate::grasp::candidates::ContactSource;
    use crate::segment::Source;

    fn contact(side: Side, model: f64, measured: Option<([f64; 2], f64)>) -> ContactPoint {
        ContactPoint {
            side,
            position: [0.0; 3],
            normal: [0.0, 0.0, 1.0],
            curvatures: [model, 0.0],
            observed: measured.is_some(),
            measured_curvatures: measured.map(|m| m.0),
            measured_curvature_sigma: measured.map(|m| m.1),
            source: ContactSource { position: Source::Measured, normal: Source::Measured, curvature: Source::Measured },
        }
    }

    #[test]
    fn the_measured_hoop_radius_is_used_only_where_it_disagrees_beyond_three_sigma() {
        let t = 0.004;
        // Model: mid-wall 100 mm, so the outer face 1/0.102, the inner −1/0.098. Measured outer face: 1/0.092.
        let model_out = 1.0 / 0.102;
        let dented = contact(Side::Outer, model_out, Some(([1.0 / 0.092, 0.1], 0.2)));
        let r = measured_hoop_radius(&[dented], t).unwrap();
        assert!((r - 0.090).abs() < 1e-9, "{r}");
        // The same disagreement within 3 σ: the wall's radius stands.
        let noisy = contact(Side::Outer, model_out, Some(([1.0 / 0.092, 0.1], 0.5)));
        assert_eq!(measured_hoop_radius(&[noisy], t), None);
        // Unseen, or of the wrong sign: nothing.
        assert_eq!(measured_hoop_radius(&[contact(Side::Outer, model_out, None)], t), None);
        let flipped = contact(Side::Outer, model_out, Some(([-5.0, -9.0], 0.1)));
        assert_eq!(measured_hoop_radius(&[flipped], t), None);
        // The inner face reads its more negative curvature: −1/0.094 gives a mid-wall of 96 mm.
        let inner = contact(Side::Inner, -1.0 / 0.098, Some(([0.2, -1.0 / 0.094], 0.1)));
        assert!((measured_hoop_radius(&[inner], t).unwrap() - 0.096).abs() < 1e-9);
    }
}
