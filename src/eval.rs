//! Accuracy against synthetic ground truth: for each scene with a `*.truth.json`, run the rim stage and compare.
//! The grasp columns (closing direction, TCP to wall) wait for the planner (issue 6) and are reported as absent.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::InputError;
use crate::models;
use crate::segment::{self, RimPrior};

#[derive(Deserialize)]
struct TruthFile {
    target: String,
    rim: TruthRim,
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
    /// Grasp found (always `None` until the planner exists).
    pub grasp_found: Option<bool>,
    /// Wall-clock time of the rim stage (ms).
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

/// Evaluates one scene. `target` overrides the truth file's target name (for custom targets).
pub fn evaluate_scene(truth_path: &Path, target: Option<&str>) -> Result<SceneResult, InputError> {
    let text =
        std::fs::read_to_string(truth_path).map_err(|source| InputError::Io { path: truth_path.into(), source })?;
    let truth: TruthFile = serde_json::from_str(&text).map_err(|e| InputError::invalid(truth_path, e.to_string()))?;
    let cloud_path = cloud_for(truth_path)
        .ok_or_else(|| InputError::invalid(truth_path, "no PREFIX.ply, PREFIX-depth.png or PREFIX.pcd beside it"))?;
    let t = models::target(target.unwrap_or(&target_key(&truth.target)))?;
    let cloud = crate::cloud::io::read(&cloud_path, None)?;
    let prior =
        RimPrior { inner_radius: t.nozzle.exit_radius, wall_thickness: t.nozzle.wall_thickness, radius_tolerance: 0.2 };
    let t0 = std::time::Instant::now();
    let r = segment::find_rim(&cloud, &prior, 1);
    let time_ms = t0.elapsed().as_secs_f64() * 1e3;
    let mut result = SceneResult {
        scene: truth_path.into(),
        cloud: cloud_path,
        found: r.is_ok(),
        reason: None,
        center_error_mm: None,
        axis_error_deg: None,
        radius_error_pct: None,
        arc_coverage_deg: None,
        grasp_found: None,
        time_ms,
    };
    match r {
        Ok(rim) => {
            let dc = (Vector3::from(rim.center) - Vector3::from(truth.rim.center)).norm();
            let da = Vector3::from(rim.axis).dot(&Vector3::from(truth.rim.axis)).clamp(-1.0, 1.0).acos();
            result.center_error_mm = Some(dc * 1e3);
            result.axis_error_deg = Some(da.to_degrees());
            result.radius_error_pct = Some((rim.radius - truth.rim.inner_radius) / truth.rim.inner_radius * 100.0);
            result.arc_coverage_deg = Some(rim.arc_coverage_deg);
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
    }
}
