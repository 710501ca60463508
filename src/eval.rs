//! Accuracy against synthetic ground truth: for each scene with a `*.truth.json`, run the planner and compare the
//! rim and the top grasp with the truth (closing direction against the true wall normal, TCP against the true wall
//! mid-surface).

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
}

/// One scene's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneResult {
    /// The truth file.
    pub scene: PathBuf,
    /// The cloud read.
    pub cloud: PathBuf,
    /// Rim found.
    pub found: bool,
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

/// Medians, 95th percentiles and the found rate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Scenes evaluated.
    pub scenes: usize,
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
    let local = nozzle_to_camera.inverse() * tcp;
    let p = local.translation.vector;
    let depth = (-p.z).clamp(0.0, target.nozzle.length);
    let site = target.wall_site(depth, p.y.atan2(p.x));
    let y = local.rotation * Vector3::y();
    let closing_deg = y.dot(&-site.normal).clamp(-1.0, 1.0).acos().to_degrees();
    // Distance to the mid-surface, measured along the wall normal in the meridian plane.
    let rho = p.xy().norm();
    let mid = site.point.xy().norm();
    let tcp_to_wall = ((rho - mid) * site.half_angle.cos()).abs();
    GraspError { closing_deg, tcp_to_wall }
}

/// The cloud file of a scene: `PREFIX.ply`, else `PREFIX-depth.png`, else `PREFIX.pcd`.
pub fn cloud_for(truth: &Path) -> Option<PathBuf> {
    let name = truth.file_name()?.to_str()?;
    let prefix = name.strip_suffix(".truth.json")?;
    ["{}.ply", "{}-depth.png", "{}.pcd"]
        .iter()
        .map(|pat| truth.with_file_name(pat.replace("{}", prefix)))
        .find(|p| p.exists())
}

/// The truth files named by `inputs`: directories are searched (not recursively) for `*.truth.json`.
pub fn collect(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, InputError> {
    let mut out = Vec::new();
    for i in inputs {
        if i.is_dir() {
            let rd = std::fs::read_dir(i).map_err(|source| InputError::Io { path: i.clone(), source })?;
            let mut v: Vec<PathBuf> = rd
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.to_string_lossy().ends_with(".truth.json"))
                .collect();
            v.sort();
            out.extend(v);
        } else if i.to_string_lossy().ends_with(".truth.json") {
            out.push(i.clone());
        } else {
            return Err(InputError::invalid(i, "expected a folder or a *.truth.json file"));
        }
    }
    Ok(out)
}

fn target_key(name: &str) -> String {
    name.split_whitespace().next().unwrap_or(name).to_ascii_lowercase().replace('-', "")
}

/// Evaluates one scene with the planner (`gripper` by name or path). `target` overrides the truth file's target
/// name (for custom targets).
pub fn evaluate_scene(truth_path: &Path, target: Option<&str>, gripper: &str) -> Result<SceneResult, InputError> {
    let text =
        std::fs::read_to_string(truth_path).map_err(|source| InputError::Io { path: truth_path.into(), source })?;
    let truth: TruthFile = serde_json::from_str(&text).map_err(|e| InputError::invalid(truth_path, e.to_string()))?;
    let cloud_path = cloud_for(truth_path)
        .ok_or_else(|| InputError::invalid(truth_path, "no PREFIX.ply, PREFIX-depth.png or PREFIX.pcd beside it"))?;
    let t = models::target(target.unwrap_or(&target_key(&truth.target)))?;
    let t = t.with_profile(truth.params.profile).map_err(|e| InputError::invalid(truth_path, e))?;
    let g = crate::gripper::Gripper::load(gripper)?;
    let cloud = crate::cloud::io::read(&cloud_path, None)?;
    let cfg = crate::plan::PlanConfig::new(t.clone(), g);
    let t0 = std::time::Instant::now();
    let r = crate::plan::plan(&cloud, &cfg);
    let time_ms = t0.elapsed().as_secs_f64() * 1e3;
    let mut result = SceneResult {
        scene: truth_path.into(),
        cloud: cloud_path,
        found: false,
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
        Err(PlanError::NoRim(_)) => None,
    };
    if let Some(rim) = rim {
        let dc = (Vector3::from(rim.center) - Vector3::from(truth.rim.center)).norm();
        let da = Vector3::from(rim.axis).dot(&Vector3::from(truth.rim.axis)).clamp(-1.0, 1.0).acos();
        result.found = true;
        result.center_error_mm = Some(dc * 1e3);
        result.axis_error_deg = Some(da.to_degrees());
        result.radius_error_pct = Some((rim.radius - truth.rim.inner_radius) / truth.rim.inner_radius * 100.0);
        result.arc_coverage_deg = Some(rim.arc_coverage_deg);
        result.grasp_found = Some(r.is_ok());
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

fn median_p95(mut v: Vec<f64>) -> [f64; 2] {
    if v.is_empty() {
        return [f64::NAN; 2];
    }
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[(((v.len() - 1) as f64) * p).round() as usize];
    [q(0.5), q(0.95)]
}

/// Summarises results.
pub fn summarise(results: &[SceneResult]) -> Summary {
    let found = results.iter().filter(|r| r.found).count();
    Summary {
        scenes: results.len(),
        found_rate: if results.is_empty() { 0.0 } else { found as f64 / results.len() as f64 },
        center_error_mm: median_p95(results.iter().filter_map(|r| r.center_error_mm).collect()),
        axis_error_deg: median_p95(results.iter().filter_map(|r| r.axis_error_deg).collect()),
        radius_error_pct: median_p95(results.iter().filter_map(|r| r.radius_error_pct.map(f64::abs)).collect()),
        grasp_rate: if found == 0 {
            0.0
        } else {
            results.iter().filter(|r| r.grasp_found == Some(true)).count() as f64 / found as f64
        },
        closing_error_deg: median_p95(results.iter().filter_map(|r| r.closing_error_deg).collect()),
        tcp_wall_mm: median_p95(results.iter().filter_map(|r| r.tcp_wall_mm).collect()),
    }
}
