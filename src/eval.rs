//! Accuracy against synthetic ground truth: for each scene with a `*.truth.json`, run the planner and compare the
//! rim, the measured wall and the top grasp with the truth (closing direction against the true wall normal, TCP
//! against the true wall mid-surface); for each negative scene (`*.negative.json`: a circular edge but no open
//! nozzle), count a verified rim or a grasp as a false positive.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::InputError;
use crate::models;
use crate::plan::PlanError;

#[derive(Deserialize)]
struct TruthFile {
    target: String,
    rim: TruthRim,
    nozzle_to_camera: TruthPose,
    params: TruthParams,
}

#[derive(Deserialize)]
struct TruthPose {
    rotation: [[f64; 3]; 3],
    translation: [f64; 3],
}

#[derive(Deserialize)]
struct TruthParams {
    profile: crate::models::NozzleProfile,
}

#[derive(Deserialize)]
struct TruthRim {
    center: [f64; 3],
    axis: [f64; 3],
    inner_radius: f64,
    wall_thickness: f64,
}

#[derive(Deserialize)]
struct NegativeFile {
    target: String,
}

/// One scene's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneResult {
    /// The truth file.
    pub scene: PathBuf,
    /// The cloud read.
    pub cloud: PathBuf,
    /// A negative scene (no open nozzle): `found` or `grasp_found` is then a false positive.
    pub negative: bool,
    /// Rim found.
    pub found: bool,
    /// The rim's verification confidence.
    pub confidence: Option<f64>,
    /// Measured wall thickness minus the true one (mm); `None` when the thickness was taken from the model.
    pub wall_error_mm: Option<f64>,
    /// Why not, when not.
    pub reason: Option<String>,
    /// Rim centre error (mm).
    pub center_error_mm: Option<f64>,
    /// Axis angle error (degrees).
    pub axis_error_deg: Option<f64>,
    /// Radius error (% of the true inner radius).
    pub radius_error_pct: Option<f64>,
    /// Arc coverage of the fit (degrees).
    pub arc_coverage_deg: Option<f64>,
    /// Grasp found (`None` when no rim).
    pub grasp_found: Option<bool>,
    /// Top grasp: angle between its closing direction and the true inward wall normal (degrees).
    pub closing_error_deg: Option<f64>,
    /// Top grasp: distance from the TCP to the true wall mid-surface (mm).
    pub tcp_wall_mm: Option<f64>,
    /// Top grasp: ψ (degrees).
    pub psi_deg: Option<f64>,
    /// Wall-clock time of the planner, reading excluded (ms).
    pub time_ms: f64,
}

/// Medians, 95th percentiles and the found rate over the positive scenes; false positives over the negatives.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Positive scenes evaluated.
    pub scenes: usize,
    /// Negative scenes evaluated.
    pub negatives: usize,
    /// Negative scenes with a verified rim.
    pub false_rims: usize,
    /// Negative scenes with a grasp: the count that must be 0.
    pub false_positives: usize,
    /// Fraction of rims found whose wall thickness was measured (not taken from the model).
    pub wall_measured_rate: f64,
    /// Median and 95th percentile of |measured − true wall thickness| (mm).
    pub wall_error_mm: [f64; 2],
    /// Fraction with a rim found.
    pub found_rate: f64,
    /// Median and 95th percentile of the centre error (mm).
    pub center_error_mm: [f64; 2],
    /// Median and 95th percentile of the axis error (degrees).
    pub axis_error_deg: [f64; 2],
    /// Median and 95th percentile of |radius error| (%).
    pub radius_error_pct: [f64; 2],
    /// Fraction of scenes with a rim that have a grasp.
    pub grasp_rate: f64,
    /// Median and 95th percentile of the closing-direction error (degrees).
    pub closing_error_deg: [f64; 2],
    /// Median and 95th percentile of the TCP-to-wall distance (mm).
    pub tcp_wall_mm: [f64; 2],
}

/// How far a grasp is from the truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GraspError {
    /// Angle between the closing direction (gripper y) and the true inward wall normal at the TCP (degrees).
    pub closing_deg: f64,
    /// Distance from the TCP to the true wall mid-surface (m).
    pub tcp_to_wall: f64,
}

/// Compares a TCP pose (camera frame; y = closing) with the true nozzle (`target` placed by `nozzle_to_camera`).
pub fn grasp_error(
    tcp: &nalgebra::Isometry3<f64>,
    target: &crate::models::Target,
    nozzle_to_camera: &nalgebra::Isometry3<f64>,
) -> GraspError {
    grasp_error_flawed(tcp, target, nozzle_to_camera, &crate::synth::Flaws::default())
}

/// [`grasp_error`] against a nozzle rendered with `flaws`: the true mid-wall and normal of the oval section at the
/// TCP's azimuth (dents are left out).
pub fn grasp_error_flawed(
    tcp: &nalgebra::Isometry3<f64>,
    target: &crate::models::Target,
    nozzle_to_camera: &nalgebra::Isometry3<f64>,
    flaws: &crate::synth::Flaws,
) -> GraspError {
    let local = nozzle_to_camera.inverse() * tcp;
    let p = local.translation.vector;
    let depth = (-p.z).clamp(0.0, target.nozzle.length);
    let theta = p.y.atan2(p.x);
    let site = target.wall_site(depth, theta);
    // The oval's outward normal in the section, tilted by the contour angle like the round wall's.
    let mid = flaws.radius_at(site.point.xy().norm(), theta);
    let e_r = flaws.section_normal(mid * theta.cos(), mid * theta.sin());
    let a = site.half_angle;
    let normal = e_r * a.cos() - Vector3::z() * a.sin();
    let y = local.rotation * Vector3::y();
    let closing_deg = y.dot(&-normal).clamp(-1.0, 1.0).acos().to_degrees();
    // Distance to the mid-surface, measured along the wall normal in the meridian plane.
    let rho = p.xy().norm();
    let tcp_to_wall = ((rho - mid) * a.cos()).abs();
    GraspError { closing_deg, tcp_to_wall }
}

/// The cloud file of a scene (`PREFIX.truth.json` or `PREFIX.negative.json`): `PREFIX.ply`, else
/// `PREFIX-depth.png`, else `PREFIX.pcd`.
pub fn cloud_for(truth: &Path) -> Option<PathBuf> {
    let name = truth.file_name()?.to_str()?;
    let prefix = name.strip_suffix(".truth.json").or_else(|| name.strip_suffix(".negative.json"))?;
    ["{}.ply", "{}-depth.png", "{}.pcd"]
        .iter()
        .map(|pat| truth.with_file_name(pat.replace("{}", prefix)))
        .find(|p| p.exists())
}

fn is_scene(p: &Path) -> bool {
    let s = p.to_string_lossy();
    s.ends_with(".truth.json") || s.ends_with(".negative.json")
}

/// The scene files named by `inputs`: directories are searched (not recursively) for `*.truth.json` and
/// `*.negative.json`.
pub fn collect(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, InputError> {
    let mut out = Vec::new();
    for i in inputs {
        if i.is_dir() {
            let rd = std::fs::read_dir(i).map_err(|source| InputError::Io { path: i.clone(), source })?;
            let mut v: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| is_scene(p)).collect();
            v.sort();
            out.extend(v);
        } else if is_scene(i) {
            out.push(i.clone());
        } else {
            return Err(InputError::invalid(i, "expected a folder, a *.truth.json or a *.negative.json file"));
        }
    }
    Ok(out)
}

/// Evaluates one scene with the planner (`gripper` by name or path). `target` overrides the truth file's target
/// name (for custom targets).
pub fn evaluate_scene(truth_path: &Path, target: Option<&str>, gripper: &str) -> Result<SceneResult, InputError> {
    let text =
        std::fs::read_to_string(truth_path).map_err(|source| InputError::Io { path: truth_path.into(), source })?;
    let bad = |e: serde_json::Error| InputError::invalid(truth_path, e.to_string());
    let negative = truth_path.to_string_lossy().ends_with(".negative.json");
    let (truth, target_name) = if negative {
        let n: NegativeFile = serde_json::from_str(&text).map_err(bad)?;
        (None, n.target)
    } else {
        let t: TruthFile = serde_json::from_str(&text).map_err(bad)?;
        let name = t.target.clone();
        (Some(t), name)
    };
    let cloud_path = cloud_for(truth_path)
        .ok_or_else(|| InputError::invalid(truth_path, "no PREFIX.ply, PREFIX-depth.png or PREFIX.pcd beside it"))?;
    let key = target.map_or_else(|| models::target_key(&target_name), str::to_string);
    let mut t = models::target(&key)?;
    if let Some(truth) = &truth {
        t = t.with_profile(truth.params.profile).map_err(|e| InputError::invalid(truth_path, e))?;
    }
    let cloud = crate::cloud::io::read(&cloud_path, None)?;
    // The defaults `plan` and `live` use (the testbed's ψ range and pre-grasp offset), with the truth's profile.
    let choice =
        crate::plan::ModelChoice { targets: vec![key], gripper: Some(gripper.to_string()), ..Default::default() };
    let mut cfg = crate::plan::PlanConfig::resolve(&choice).map_err(|e| match e {
        crate::plan::ResolveError::Input(e) => e,
        other => InputError::invalid(truth_path, other.to_string()),
    })?;
    cfg.target = t.clone();
    let t0 = std::time::Instant::now();
    let r = crate::plan::plan(&cloud, &cfg);
    let time_ms = t0.elapsed().as_secs_f64() * 1e3;
    let mut result = SceneResult {
        scene: truth_path.into(),
        cloud: cloud_path,
        negative,
        found: false,
        confidence: None,
        wall_error_mm: None,
        reason: None,
        center_error_mm: None,
        axis_error_deg: None,
        radius_error_pct: None,
        arc_coverage_deg: None,
        grasp_found: None,
        closing_error_deg: None,
        tcp_wall_mm: None,
        psi_deg: None,
        time_ms,
    };
    let rim = match &r {
        Ok(p) => Some(&p.rim),
        Err(PlanError::NoGrasp { rim, .. }) => Some(rim.as_ref()),
        Err(_) => None,
    };
    if let Some(rim) = rim {
        result.found = true;
        result.confidence = Some(rim.confidence);
        result.arc_coverage_deg = Some(rim.arc_coverage_deg);
        result.grasp_found = Some(r.is_ok());
    }
    let Some(truth) = truth else {
        if let Err(e) = r {
            result.reason = Some(e.to_string());
        }
        return Ok(result);
    };
    if let Some(rim) = rim {
        if rim.wall.thickness_source == crate::segment::measure::Source::Measured {
            result.wall_error_mm = Some((rim.wall.thickness - truth.rim.wall_thickness) * 1e3);
        }
        let dc = (Vector3::from(rim.center) - Vector3::from(truth.rim.center)).norm();
        let da = Vector3::from(rim.axis).dot(&Vector3::from(truth.rim.axis)).clamp(-1.0, 1.0).acos();
        result.center_error_mm = Some(dc * 1e3);
        result.axis_error_deg = Some(da.to_degrees());
        result.radius_error_pct = Some((rim.radius - truth.rim.inner_radius) / truth.rim.inner_radius * 100.0);
    }
    match r {
        Ok(p) => {
            let g = &p.grasps[0];
            let rot = nalgebra::Matrix3::from_fn(|i, j| truth.nozzle_to_camera.rotation[i][j]);
            let pose = nalgebra::Isometry3::from_parts(
                nalgebra::Translation3::from(Vector3::from(truth.nozzle_to_camera.translation)),
                nalgebra::UnitQuaternion::from_matrix(&rot),
            );
            let e = grasp_error(&g.pose.isometry(), &t, &pose);
            result.closing_error_deg = Some(e.closing_deg);
            result.tcp_wall_mm = Some(e.tcp_to_wall * 1e3);
            result.psi_deg = Some(g.psi.to_degrees());
        }
        Err(e) => result.reason = Some(e.to_string()),
    }
    Ok(result)
}

fn median_p95(v: Vec<f64>) -> [f64; 2] {
    let q = crate::stats::quantiles(v, &[0.5, 0.95]);
    [q[0], q[1]]
}

/// Summarises results: accuracy over the positive scenes, false positives over the negative ones.
pub fn summarise(results: &[SceneResult]) -> Summary {
    let (neg, pos): (Vec<&SceneResult>, Vec<&SceneResult>) = results.iter().partition(|r| r.negative);
    let found: Vec<&SceneResult> = pos.iter().copied().filter(|r| r.found).collect();
    let rate = |n: usize, of: usize| if of == 0 { 0.0 } else { n as f64 / of as f64 };
    Summary {
        scenes: pos.len(),
        negatives: neg.len(),
        false_rims: neg.iter().filter(|r| r.found).count(),
        false_positives: neg.iter().filter(|r| r.grasp_found == Some(true)).count(),
        found_rate: rate(found.len(), pos.len()),
        wall_measured_rate: rate(found.iter().filter(|r| r.wall_error_mm.is_some()).count(), found.len()),
        wall_error_mm: median_p95(pos.iter().filter_map(|r| r.wall_error_mm.map(f64::abs)).collect()),
        center_error_mm: median_p95(pos.iter().filter_map(|r| r.center_error_mm).collect()),
        axis_error_deg: median_p95(pos.iter().filter_map(|r| r.axis_error_deg).collect()),
        radius_error_pct: median_p95(pos.iter().filter_map(|r| r.radius_error_pct.map(f64::abs)).collect()),
        grasp_rate: rate(found.iter().filter(|r| r.grasp_found == Some(true)).count(), found.len()),
        closing_error_deg: median_p95(pos.iter().filter_map(|r| r.closing_error_deg).collect()),
        tcp_wall_mm: median_p95(pos.iter().filter_map(|r| r.tcp_wall_mm).collect()),
    }
}

/// The per-scene table `eval` prints: rim found (FALSE on a negative scene), confidence, centre, axis and radius
/// errors, arc, wall error, grasp, closing-direction error, TCP to the wall, ψ, time, and the reason when none.
pub fn table(results: &[SceneResult]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<28} {:>5} {:>5} {:>9} {:>8} {:>8} {:>7} {:>8} {:>5} {:>9} {:>8} {:>5} {:>6}",
        "scene",
        "rim",
        "conf",
        "centre mm",
        "axis deg",
        "radius %",
        "arc deg",
        "wall err",
        "grasp",
        "close deg",
        "wall mm",
        "psi",
        "ms"
    );
    let f = |x: Option<f64>, p: usize| x.map(|v| format!("{v:.p$}")).unwrap_or_else(|| "-".into());
    for r in results {
        let name = r
            .scene
            .file_name()
            .map(|n| n.to_string_lossy().replace(".truth.json", "").replace(".negative.json", " (neg)"))
            .unwrap_or_default();
        let _ = writeln!(
            s,
            "{:<28} {:>5} {:>5} {:>9} {:>8} {:>8} {:>7} {:>8} {:>5} {:>9} {:>8} {:>5} {:>6.0}{}",
            name,
            match (r.found, r.negative) {
                (true, true) => "FALSE",
                (true, false) => "found",
                (false, _) => "no",
            },
            f(r.confidence, 2),
            f(r.center_error_mm, 2),
            f(r.axis_error_deg, 2),
            f(r.radius_error_pct, 2),
            f(r.arc_coverage_deg, 0),
            f(r.wall_error_mm, 2),
            match r.grasp_found {
                Some(true) => "yes",
                _ => "no",
            },
            f(r.closing_error_deg, 2),
            f(r.tcp_wall_mm, 2),
            f(r.psi_deg, 0),
            r.time_ms,
            r.reason.as_deref().map(|m| format!("  {m}")).unwrap_or_default()
        );
    }
    s
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} scenes, rim found in {:.0} %; centre error median {:.2} mm (p95 {:.2}); axis {:.2}° ({:.2}); |radius| {:.2} % ({:.2})",
            self.scenes,
            self.found_rate * 100.0,
            self.center_error_mm[0],
            self.center_error_mm[1],
            self.axis_error_deg[0],
            self.axis_error_deg[1],
            self.radius_error_pct[0],
            self.radius_error_pct[1]
        )?;
        writeln!(
            f,
            "grasp on {:.0} % of the rims found; closing direction error median {:.2}° (p95 {:.2}); TCP to wall {:.2} mm ({:.2})",
            self.grasp_rate * 100.0,
            self.closing_error_deg[0],
            self.closing_error_deg[1],
            self.tcp_wall_mm[0],
            self.tcp_wall_mm[1]
        )?;
        writeln!(
            f,
            "wall measured on {:.0} % of the rims found, |error| median {:.2} mm (p95 {:.2}); {} negative scenes: {} with a rim, {} with a grasp (false positives)",
            self.wall_measured_rate * 100.0,
            self.wall_error_mm[0],
            self.wall_error_mm[1],
            self.negatives,
            self.false_rims,
            self.false_positives
        )?;
        Ok(())
    }
}
