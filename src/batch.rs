//! Many inputs: expand files, folders and glob patterns into the clouds to plan, and plan one input from its path
//! to its reports (JSON, picture, PLY), so a caller can run them in parallel and keep going past failures.

use std::path::{Path, PathBuf};

use crate::cloud::recording::{Format, FrameInfo, Recording, Selection};
use crate::error::InputError;
use crate::gripper::Gripper;
use crate::picture::{self, OverlayOptions};
use crate::plan::{Plan, PlanConfig, PlanError, plan};
use crate::report;
use erased::Ser;

/// Whether a file name is a cloud `plan` reads: `.ply`, `.pcd`, a depth `.png`, or a recording (`.bag`, `.db3`,
/// `.mcap`).
pub fn is_cloud_file(p: &Path) -> bool {
    let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("").to_ascii_lowercase();
    name.ends_with(".ply") || name.ends_with(".pcd") || name.ends_with("-depth.png") || Format::of(p).is_some()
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
                return Err(InputError::invalid(
                    p,
                    "no .ply, .pcd, -depth.png, .bag, .db3 or .mcap files in this folder",
                ));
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

/// One of N equal, contiguous shares of a batch's inputs (`K/N`, K from 1): shares 1..N, run apart and their
/// outputs concatenated in order, are the whole batch run at once.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This share, 1..=count.
    pub index: usize,
    /// How many shares.
    pub count: usize,
}

impl Default for Shard {
    fn default() -> Self {
        Self { index: 1, count: 1 }
    }
}

impl std::str::FromStr for Shard {
    type Err = crate::error::ValueError;
    /// `K/N` with 1 ≤ K ≤ N.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let parsed = s.split_once('/').and_then(|(k, n)| Some((k.trim().parse().ok()?, n.trim().parse().ok()?)));
        match parsed {
            Some((index, count)) if index >= 1 && index <= count => Ok(Self { index, count }),
            _ => Err(crate::error::ValueError(format!("expected K/N with 1 ≤ K ≤ N, got '{s}'"))),
        }
    }
}

/// The inputs of `shard`: the `index`-th of `count` contiguous, near-equal blocks of `inputs` (in order).
pub fn shard<T>(inputs: Vec<T>, shard: Shard) -> Vec<T> {
    let n = inputs.len();
    let (lo, hi) = ((shard.index - 1) * n / shard.count, shard.index * n / shard.count);
    inputs.into_iter().skip(lo).take(hi - lo).collect()
}

/// Where one input's outputs go (each optional).
#[derive(Debug, Clone, Default)]
pub struct Outputs {
    /// The overlay picture.
    pub image: Option<PathBuf>,
    /// The cloud with the gripper as a PLY.
    pub export_ply: Option<PathBuf>,
}

/// The outcome for one input (a file, or one frame of a recording).
#[derive(Debug)]
pub struct Outcome {
    /// The input file.
    pub input: PathBuf,
    /// The frame of the recording `input`, when it is one.
    pub frame: Option<FrameInfo>,
    /// Warnings about the input itself (its units), also in its report.
    pub warnings: Vec<String>,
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

/// What kind of failure, in the order a batch reports the worst: bad input, then no rim, then no grasp.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum FailureKind {
    /// The input could not be read, or an output not written.
    Input,
    /// No rim (of the given target, or of any known one).
    NoRim,
    /// A rim but no valid grasp.
    NoGrasp,
}

impl Failure {
    /// Its kind.
    pub fn kind(&self) -> FailureKind {
        match self {
            Failure::Input(_) => FailureKind::Input,
            Failure::Plan(PlanError::NoGrasp { .. }) => FailureKind::NoGrasp,
            Failure::Plan(_) => FailureKind::NoRim,
        }
    }

    /// A short label for counting failures in a batch summary ("no rim (free space)", "no valid grasp", …).
    pub fn label(&self) -> String {
        match self {
            Failure::Input(_) => "bad input".into(),
            Failure::Plan(PlanError::NoGrasp { reason, .. }) => format!("no valid grasp ({})", reason.stage()),
            Failure::Plan(PlanError::OtherTarget { likely, .. }) => {
                format!("no rim (another target's: {}?)", likely.target)
            }
            Failure::Plan(e) => format!("no rim ({})", e.no_rim().map_or("unknown", crate::segment::NoRim::kind)),
        }
    }
}

/// A batch's result: inputs with a grasp, failures by label, and the worst kind of failure.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BatchSummary {
    /// Inputs planned.
    pub inputs: usize,
    /// Inputs with a grasp.
    pub with_grasp: usize,
    /// Failures by [`Failure::label`].
    pub reasons: std::collections::BTreeMap<String, usize>,
    /// The worst failure ([`FailureKind`] order), if any.
    pub worst: Option<FailureKind>,
}

impl BatchSummary {
    /// Counts the outcomes.
    pub fn of(outcomes: &[Outcome]) -> Self {
        let mut s = Self { inputs: outcomes.len(), ..Default::default() };
        for o in outcomes {
            match &o.result {
                Ok(_) => s.with_grasp += 1,
                Err(f) => {
                    *s.reasons.entry(f.label()).or_default() += 1;
                    s.worst = Some(s.worst.map_or(f.kind(), |w| w.min(f.kind())));
                }
            }
        }
        s
    }
}

impl std::fmt::Display for BatchSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} inputs: {} with a grasp", self.inputs, self.with_grasp)?;
        for (k, v) in &self.reasons {
            write!(f, ", {v} {k}")?;
        }
        Ok(())
    }
}

/// An input's file name without its cloud extension, for naming its outputs in a folder.
pub fn stem(p: &Path) -> String {
    let n = p.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    let n = n.trim_end_matches(".ply").trim_end_matches(".pcd").trim_end_matches(".png");
    n.trim_end_matches(".bag").trim_end_matches(".db3").trim_end_matches(".mcap").to_string()
}

impl Outcome {
    /// The error line for a failed outcome (`None` for a plan): a read failure names its file already, a plan
    /// failure is prefixed with the input's name.
    pub fn error_message(&self) -> Option<String> {
        match &self.result {
            Ok(_) => None,
            Err(f @ Failure::Input(_)) => Some(f.to_string()),
            Err(f) => Some(format!("{}: {f}", self.name())),
        }
    }

    /// The input as a person reads it: the file, and for a recording's frame its index and time.
    pub fn name(&self) -> String {
        match &self.frame {
            None => self.input.display().to_string(),
            Some(f) => format!("{} frame {} ({:.3} s)", self.input.display(), f.index, f.offset_s),
        }
    }

    /// The stem of this outcome's output files: the input's, with `-fNNNNN` for a recording's frame.
    pub fn stem(&self) -> String {
        match &self.frame {
            None => stem(&self.input),
            Some(f) => format!("{}-f{:05}", stem(&self.input), f.index),
        }
    }
}

impl Outputs {
    /// The outputs of `input`: the given paths, or with several inputs (`many`) a `STEM.png` / `STEM.ply` in the
    /// given folders.
    pub fn for_input(image: Option<&Path>, export_ply: Option<&Path>, input: &Path, many: bool) -> Self {
        Self::for_stem(image, export_ply, &stem(input), many)
    }

    /// [`Self::for_input`] by the stem of the files (`STEM.png`, `STEM.ply`).
    pub fn for_stem(image: Option<&Path>, export_ply: Option<&Path>, stem: &str, many: bool) -> Self {
        let place = |p: &Path, ext: &str| if many { p.join(format!("{stem}.{ext}")) } else { p.to_path_buf() };
        Self { image: image.map(|p| place(p, "png")), export_ply: export_ply.map(|p| place(p, "ply")) }
    }
}

/// Writes the outcomes' JSON reports: one `STEM.json` each into `dir`, else JSON lines into `path` ("-": returned
/// for stdout instead of written).
pub fn write_reports(outcomes: &[Outcome], path: &Path, dir: Option<&Path>) -> Result<Option<String>, InputError> {
    let cannot = |p: &Path, e: std::io::Error| InputError::invalid(p, format!("cannot write the report: {e}"));
    if let Some(d) = dir {
        for o in outcomes {
            if let Some(text) = &o.json {
                let p = d.join(format!("{}.json", o.stem()));
                std::fs::write(&p, format!("{text}\n")).map_err(|e| cannot(&p, e))?;
            }
        }
        return Ok(None);
    }
    let text: String = outcomes.iter().filter_map(|o| o.json.as_ref()).map(|t| format!("{t}\n")).collect();
    if path == Path::new("-") {
        return Ok(Some(text));
    }
    std::fs::write(path, text).map_err(|e| cannot(path, e))?;
    Ok(None)
}

/// How to read a point file: the intrinsics of a depth PNG (default `PREFIX-intrinsics.json` beside it) and the
/// length unit of a PLY's or PCD's coordinates.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReadOptions<'a> {
    /// Intrinsics JSON for a depth PNG.
    pub intrinsics: Option<&'a Path>,
    /// Units of a PLY's or PCD's coordinates (a depth PNG's come from its intrinsics' depth scale).
    pub units: crate::cloud::Units,
}

/// Plans every input in parallel (each file as one outcome, each recording as one per frame, in order), calling
/// `done` after each input; `outputs(stem)` says where each outcome's picture and PLY go.
pub fn run_all(
    inputs: &[PathBuf],
    read: &ReadOptions,
    sel: &Selection,
    cfg: &PlanConfig,
    outputs: &(dyn Fn(&str) -> Outputs + Sync),
    pretty: bool,
    done: &(dyn Fn() + Sync),
) -> Vec<Outcome> {
    use rayon::prelude::*;
    inputs
        .par_iter()
        .flat_map_iter(|p| {
            let o = match Format::of(p) {
                Some(_) => run_recording(p, sel, cfg, outputs, pretty),
                None => vec![run_one(p, read, cfg, &outputs(&stem(p)), pretty)],
            };
            done();
            o
        })
        .collect()
}

/// Creates the output folders a batch writes into (`--image DIR`, …), each named by its flag in the error.
pub fn create_folders(folders: &[(Option<&Path>, &str)]) -> Result<(), InputError> {
    for (d, flag) in folders {
        if let Some(d) = d {
            std::fs::create_dir_all(d)
                .map_err(|e| InputError::invalid(d, format!("{flag}: cannot create the folder: {e}")))?;
        }
    }
    Ok(())
}

/// Reads, plans and writes the outputs of one input. `pretty` selects indented JSON. Coordinates that look like
/// the wrong unit ([`crate::cloud::units_warning`]) give a warning in the outcome and its report.
pub fn run_one(input: &Path, read: &ReadOptions, cfg: &PlanConfig, out: &Outputs, pretty: bool) -> Outcome {
    let t0 = std::time::Instant::now();
    match crate::cloud::io::read(input, read.intrinsics) {
        Ok(mut cloud) => {
            let point_file = !input.to_string_lossy().to_ascii_lowercase().ends_with(".png");
            let units = if point_file { read.units } else { crate::cloud::Units::M };
            let warnings: Vec<String> =
                crate::cloud::units_warning(&cloud, units).iter().map(|w| w.to_string()).collect();
            cloud.to_metres(units);
            run_cloud(input, None, &cloud, ms(t0), cfg, out, pretty, warnings)
        }
        Err(e) => read_failure(input, None, e, pretty),
    }
}

/// Plans each frame of the recording `input` that `sel` selects, in order, writing each frame's outputs where
/// `outputs(stem)` says. A recording that cannot be opened, or has no such frames, gives one read failure; a
/// frame that does not decode ends the recording's outcomes with its read failure.
pub fn run_recording(
    input: &Path,
    sel: &Selection,
    cfg: &PlanConfig,
    outputs: &dyn Fn(&str) -> Outputs,
    pretty: bool,
) -> Vec<Outcome> {
    let mut out = Vec::new();
    let t0 = std::time::Instant::now();
    let result = Recording::open(input).and_then(|rec| {
        let mut t_read = t0;
        rec.for_each_frame(sel, &mut |frame| {
            let info = frame.info(input);
            let stem = format!("{}-f{:05}", stem(input), info.index);
            out.push(run_cloud(input, Some(info), &frame.cloud, ms(t_read), cfg, &outputs(&stem), pretty, Vec::new()));
            t_read = std::time::Instant::now();
            true
        })
    });
    if let Err(e) = result {
        out.push(read_failure(input, None, e, pretty));
    }
    out
}

fn ms(t: std::time::Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

fn read_failure(input: &Path, frame: Option<FrameInfo>, e: InputError, pretty: bool) -> Outcome {
    let v = serde_json::json!({
        "input": input.display().to_string(),
        "frame": frame,
        "grasps": [],
        "error": { "stage": "read", "reason": e.to_string() },
    });
    let json = if pretty { v.pretty() } else { v.compact() };
    Outcome { input: input.into(), frame, warnings: Vec::new(), result: Err(e.into()), json: Some(json) }
}

/// Plans one cloud read in `read_ms` from `input` (its `frame` for a recording) and writes its outputs;
/// `warnings` about the input itself go into the plan's warnings, or the failure report's.
#[allow(clippy::too_many_arguments)]
fn run_cloud(
    input: &Path,
    frame: Option<FrameInfo>,
    cloud: &crate::cloud::PointCloud,
    read_ms: f64,
    cfg: &PlanConfig,
    out: &Outputs,
    pretty: bool,
    warnings: Vec<String>,
) -> Outcome {
    let name = input.display().to_string();
    let to_json = |v: &dyn erased::Ser| if pretty { v.pretty() } else { v.compact() };
    match plan(cloud, cfg) {
        Ok(mut p) => {
            p.timing_ms.read = read_ms;
            p.timing_ms.total += read_ms;
            p.warnings.extend(warnings.iter().cloned());
            let r = report::Report {
                input: name,
                frame: frame.as_ref(),
                target: p.target_selection.chosen.clone(),
                gripper: cfg.gripper.name.clone(),
                plan: &p,
            };
            let json = to_json(&r);
            let written = write_outputs(cloud, &p, &cfg.gripper, out);
            let result = written.map(|_| p).map_err(Failure::Input);
            Outcome { input: input.into(), frame, warnings, result, json: Some(json) }
        }
        Err(e) => {
            // The picture a user needs most: what the planner saw, and what it rejected.
            let pictured = match &out.image {
                Some(path) => {
                    let seen = crate::segment::search_view(cloud, &cfg.rim_prior(), cfg.seed);
                    let img = picture::failure_overlay(cloud, &e, &seen, &OverlayOptions { depth_range: None });
                    img.save(path).map_err(|err| InputError::invalid(path, format!("cannot write the picture: {err}")))
                }
                None => Ok(()),
            };
            if let Err(err) = pictured {
                let v = serde_json::json!({ "input": name, "grasps": [],
                    "error": { "stage": "write", "reason": err.to_string() } });
                let json = Some(to_json(&v));
                return Outcome { input: input.into(), frame, warnings, result: Err(err.into()), json };
            }
            let mut v = report::failure_json(&name, &cfg.target.name, &cfg.gripper.name, &e);
            if let Some(f) = &frame {
                v["frame"] = serde_json::to_value(f).expect("serialisable");
            }
            if !warnings.is_empty() {
                v["warnings"] = serde_json::json!(warnings);
            }
            Outcome { input: input.into(), frame, warnings, result: Err(Failure::Plan(e)), json: Some(to_json(&v)) }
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
