//! Command-line arguments: one struct per command, as clap parses them; the flags several commands share here.

use super::*;

mod live;
mod plan;
mod score;

pub(crate) use live::*;
pub(crate) use plan::*;
pub(crate) use score::*;

/// The models and ranges a plan uses (shared by `plan` and `live`).
#[derive(Args)]
pub(crate) struct ModelArgs {
    /// Setup (name or .toml): robot and camera-to-base extrinsics enable reachability and base-frame poses.
    /// Without it the testbed's target, gripper, ψ range and pre-grasp offset are used, reachability is not checked.
    #[arg(long)]
    pub(crate) setup: Option<String>,
    /// Target: star13b, star24c, star48b, a target .toml, or auto (the default without --setup): the known target
    /// whose rim the frame supports best. Repeat it to add target files to auto's choice (`--target auto --target
    /// bowl.toml`); several targets without auto choose among those alone. With one given target, a frame whose rim
    /// fits another built-in target names it in the error.
    #[arg(long)]
    pub(crate) target: Vec<String>,
    /// Gripper: robotiq-2f85, robotiq-2f85-sphere8|10|12, onrobot-rg2 or a gripper .toml (default: the setup's).
    #[arg(long)]
    pub(crate) gripper: Option<String>,
    /// Gripper yaw range ψ (degrees), default: the setup's.
    #[arg(long, num_args = 2, value_names = ["MIN", "MAX"], allow_hyphen_values = true)]
    pub(crate) psi_range_deg: Option<Vec<f64>>,
    /// Grip force per finger (N); default: the gripper's.
    #[arg(long)]
    pub(crate) force: Option<f64>,
    /// Confidence a rim needs, in [0, 1] (default 0.5: every verification test passes; see rim.evidence).
    #[arg(long)]
    pub(crate) min_confidence: Option<f64>,
    /// Ignore points outside this depth range (m).
    #[arg(long, num_args = 2, value_names = ["MIN", "MAX"])]
    pub(crate) depth_range: Option<Vec<f64>>,
    /// Ignore points outside this box (m, camera frame).
    #[arg(long, num_args = 6, value_names = ["X0", "Y0", "Z0", "X1", "Y1", "Z1"], allow_hyphen_values = true)]
    pub(crate) crop: Option<Vec<f64>>,
    /// Ignore statistical outliers: mean distance to the K nearest neighbours above the mean by RATIO σ (slow on
    /// full frames: a k-d tree over every point).
    #[arg(long, num_args = 2, value_names = ["K", "RATIO"])]
    pub(crate) outliers: Option<Vec<f64>>,
    /// Pull profile each grasp's pull resistance is compared with (the score's pull term): slow (0.1 m/s²),
    /// moderate (0.5), fast (1.0), or an acceleration in m/s².
    #[arg(long, default_value = "moderate")]
    pub(crate) profile: nozzle_grasp::score::pull::PullProfile,
    /// Pull direction: default (toward the setup's robot base, else out of the exit along the axis), axis, or
    /// X,Y,Z in the camera optical frame.
    #[arg(long, default_value = "default", allow_hyphen_values = true)]
    pub(crate) pull_dir: nozzle_grasp::plan::PullDirection,
}

/// Which frames of a recording (.bag, .db3, .mcap) to plan.
#[derive(Args, Clone, Default)]
pub(crate) struct RecordingArgs {
    /// The depth topic (sensor_msgs/Image or PointCloud2); default: the recording's only depth topic.
    #[arg(long)]
    pub(crate) topic: Option<String>,
    /// Plan at most this many frames of each recording.
    #[arg(long)]
    pub(crate) frames: Option<usize>,
    /// Plan every K-th frame.
    #[arg(long, default_value_t = 1)]
    pub(crate) every: usize,
    /// Skip frames before this time (s after the topic's first message).
    #[arg(long)]
    pub(crate) start: Option<f64>,
    /// Skip frames after this time (s after the topic's first message).
    #[arg(long)]
    pub(crate) end: Option<f64>,
}

impl RecordingArgs {
    pub(crate) fn selection(&self) -> nozzle_grasp::cloud::recording::Selection {
        nozzle_grasp::cloud::recording::Selection {
            topic: self.topic.clone(),
            start_s: self.start,
            end_s: self.end,
            every: self.every,
            max_frames: self.frames,
        }
    }
}

/// `WxH` in pixels (both commands that take a `--resolution`).
pub(crate) fn parse_resolution(s: &str) -> Result<(usize, usize), String> {
    s.split_once('x')
        .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
        .filter(|&(w, h)| w > 0 && h > 0)
        .ok_or_else(|| format!("expected WxH in pixels, e.g. 848x480, got '{s}'"))
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub(crate) enum ProfileArg {
    Bell,
    Cone,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Frame {
    Base,
    Camera,
}

/// The model flags as the library's [`nozzle_grasp::plan::ModelChoice`], resolved into a configuration there.
pub(crate) fn plan_config(m: &ModelArgs) -> Result<nozzle_grasp::plan::PlanConfig, Failure> {
    let choice = nozzle_grasp::plan::ModelChoice {
        setup: m.setup.clone(),
        targets: m.target.clone(),
        gripper: m.gripper.clone(),
        psi_range_deg: m.psi_range_deg.as_ref().map(|r| [r[0], r[1]]),
        force_n: m.force,
        min_confidence: m.min_confidence,
        prefilter: nozzle_grasp::plan::Prefilter {
            depth_range_m: m.depth_range.as_ref().map(|r| [r[0], r[1]]),
            crop_box_m: m.crop.as_ref().map(|c| [[c[0], c[1], c[2]], [c[3], c[4], c[5]]]),
            outliers: m.outliers.as_ref().map(|o| (o[0].max(0.0) as usize, o[1])),
        },
        profile: m.profile,
        pull_direction: m.pull_dir,
    };
    nozzle_grasp::plan::PlanConfig::resolve(&choice).map_err(|e| match e {
        nozzle_grasp::plan::ResolveError::Input(e) => Failure::from(e),
        other => input_failure(other.to_string()),
    })
}
