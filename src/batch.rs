//! Many inputs: expand files, folders and glob patterns into the clouds to plan, and plan one input from its path
//! to its reports (JSON, picture, PLY), so a caller can run them in parallel and keep going past failures.

use std::path::{Path, PathBuf};

use crate::error::InputError;
use crate::gripper::Gripper;
use crate::picture::{self, OverlayOptions};
use crate::plan::{Plan, PlanConfig, PlanError, plan};
use crate::report;
use erased::Ser;

/// Whether a file name is a cloud `plan` reads: `.ply`, `.pcd`, or a depth `.png`.
pub fn is_cloud_file(p: &Path) -> bool {
    let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("").to_ascii_lowercase();
    name.ends_with(".ply") || name.ends_with(".pcd") || name.ends_with("-depth.png")
}

/// The inputs named by `args`: files as given; folders searched (not recursively) for `*.ply`, `*.pcd` and
/// `*-depth.png`; patterns with `*`, `?` or `[` expanded (for shells that do not). Sorted within each argument.
pub fn expand_inputs(args: &[String]) -> Result<Vec<PathBuf>, InputError> {
    let mut out = Vec::new();
    for a in args {
        let p = Path::new(a);
        if p.is_dir() {
            let rd = std::fs::read_dir(p).map_err(|source| InputError::Io { path: p.into(), source })?;
            let mut v: Vec<PathBuf> =
                rd.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| is_cloud_file(p)).collect();
            v.sort();
            if v.is_empty() {
                return Err(InputError::invalid(p, "no .ply, .pcd or -depth.png files in this folder"));
            }
            out.extend(v);
        } else if !p.exists() && a.contains(['*', '?', '[']) {
            let paths = glob::glob(a).map_err(|e| InputError::invalid(p, format!("bad pattern: {e}")))?;
            let mut v: Vec<PathBuf> = paths.filter_map(Result::ok).filter(|p| p.is_file()).collect();
            v.sort();
            if v.is_empty() {
                return Err(InputError::invalid(p, "the pattern matches no file"));
            }
            out.extend(v);
        } else {
            out.push(p.to_path_buf());
        }
    }
    Ok(out)
}

/// Where one input's outputs go (each optional).
#[derive(Debug, Clone, Default)]
pub struct Outputs {
    /// The overlay picture.
    pub image: Option<PathBuf>,
    /// The cloud with the gripper as a PLY.
    pub export_ply: Option<PathBuf>,
}

/// The outcome for one input.
#[derive(Debug)]
pub struct Outcome {
    /// The input.
    pub input: PathBuf,
    /// The plan, or why there is none (bad input, no rim, no grasp).
    pub result: Result<Plan, Failure>,
    /// The JSON report (the failure form, with `error.stage` "read", "segment" or "grasp", when there is no plan).
    pub json: Option<String>,
}

/// Why an input has no plan.
#[derive(Debug, thiserror::Error)]
pub enum Failure {
    /// The input (or an output file) could not be read or written.
    #[error(transparent)]
    Input(#[from] InputError),
    /// The planner found no rim or no grasp.
    #[error("{0}")]
    Plan(PlanError),
}

/// Reads, plans and writes the outputs of one input. `pretty` selects indented JSON.
pub fn run_one(input: &Path, intrinsics: Option<&Path>, cfg: &PlanConfig, out: &Outputs, pretty: bool) -> Outcome {
    let t0 = std::time::Instant::now();
    let cloud = match crate::cloud::io::read(input, intrinsics) {
        Ok(c) => c,
        Err(e) => {
            let v = serde_json::json!({
                "input": input.display().to_string(),
                "grasps": [],
                "error": { "stage": "read", "reason": e.to_string() },
            });
            let json = if pretty { v.pretty() } else { v.compact() };
            return Outcome { input: input.into(), result: Err(e.into()), json: Some(json) };
        }
    };
    let read_ms = t0.elapsed().as_secs_f64() * 1e3;
    let name = input.display().to_string();
    let to_json = |v: &dyn erased::Ser| if pretty { v.pretty() } else { v.compact() };
    match plan(&cloud, cfg) {
        Ok(mut p) => {
            p.timing_ms.read = read_ms;
            p.timing_ms.total += read_ms;
            let r = report::Report {
                input: name,
                target: p.target_selection.chosen.clone(),
                gripper: cfg.gripper.name.clone(),
                plan: &p,
            };
            let json = to_json(&r);
            let written = write_outputs(&cloud, &p, &cfg.gripper, out);
            let result = written.map(|_| p).map_err(Failure::Input);
            Outcome { input: input.into(), result, json: Some(json) }
        }
        Err(e) => {
            let v = report::failure_json(&name, &cfg.target.name, &cfg.gripper.name, &e);
            Outcome { input: input.into(), result: Err(Failure::Plan(e)), json: Some(to_json(&v)) }
        }
    }
}

fn write_outputs(cloud: &crate::cloud::PointCloud, p: &Plan, g: &Gripper, out: &Outputs) -> Result<(), InputError> {
    if let Some(path) = &out.image {
        let img = picture::overlay(cloud, p, g, &OverlayOptions { depth_range: None });
        img.save(path).map_err(|e| InputError::invalid(path, format!("cannot write the picture: {e}")))?;
    }
    if let Some(path) = &out.export_ply {
        let scene = picture::scene_cloud(cloud, p, g, 0.002);
        crate::cloud::io::write_ply(path, &scene, &[])?;
    }
    Ok(())
}

/// JSON in two forms for anything serialisable.
mod erased {
    /// A serialisable value.
    pub trait Ser {
        fn pretty(&self) -> String;
        fn compact(&self) -> String;
    }
    impl<T: serde::Serialize> Ser for T {
        fn pretty(&self) -> String {
            serde_json::to_string_pretty(self).expect("reports serialise")
        }
        fn compact(&self) -> String {
            serde_json::to_string(self).expect("reports serialise")
        }
    }
}
