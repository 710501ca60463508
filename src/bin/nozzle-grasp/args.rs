//! Command-line arguments: one struct per command, as clap parses them.

use super::*;

#[derive(Args)]
pub(crate) struct LiveArgs {
    /// Replay this recording (.bag, .db3, .mcap, read without librealsense) through the live loop.
    #[arg(long, conflicts_with_all = ["bag", "serial"])]
    pub(crate) replay: Option<PathBuf>,
    /// The depth topic of --replay; default: its only depth topic.
    #[arg(long, requires = "replay")]
    pub(crate) topic: Option<String>,
    /// Replay from this time (s after the topic's first message).
    #[arg(long, requires = "replay")]
    pub(crate) start: Option<f64>,
    /// Replay up to this time (s after the topic's first message).
    #[arg(long, requires = "replay")]
    pub(crate) end: Option<f64>,
    /// Play back this recording through librealsense (non-real-time: every frame is processed; feature
    /// `realsense`) instead of a live device.
    #[arg(long)]
    pub(crate) bag: Option<PathBuf>,
    /// Serial number of the device to open (live; feature `realsense`).
    #[arg(long)]
    pub(crate) serial: Option<String>,
    /// Depth resolution WxH (live).
    #[arg(long, default_value = "848x480", value_parser = parse_resolution)]
    pub(crate) resolution: (usize, usize),
    /// Frame rate (live).
    #[arg(long, default_value_t = 30)]
    pub(crate) fps: usize,
    /// librealsense's depth post-processing for --bag and a camera (feature `realsense`), comma-separated,
    /// applied in the order decimation, spatial, temporal, hole-filling; off by default.
    #[cfg(feature = "realsense")]
    #[arg(long, value_enum, value_delimiter = ',')]
    pub(crate) filters: Vec<nozzle_grasp::live::DepthFilter>,
    /// Stop after this many processed frames.
    #[arg(long)]
    pub(crate) frames: Option<usize>,
    /// Process every K-th frame.
    #[arg(long, default_value_t = 1)]
    pub(crate) every: usize,
    /// Search every frame's whole image for the rim (by default a frame is searched first around the last
    /// frame's rim, and in full only when it does not verify there).
    #[arg(long)]
    pub(crate) no_track: bool,
    #[command(flatten)]
    pub(crate) models: ModelArgs,
    /// Write one JSON line per processed frame here ("-" for stdout).
    #[arg(long)]
    pub(crate) json_lines: Option<PathBuf>,
}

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
}

#[derive(Args)]
pub(crate) struct PlanArgs {
    /// Input clouds: .ply, .pcd, or 16-bit depth .png (with --intrinsics or PREFIX-intrinsics.json beside it);
    /// folders (their .ply, .pcd and -depth.png files) and glob patterns too. Several inputs run in parallel.
    #[arg(required = true)]
    pub(crate) inputs: Vec<String>,
    #[command(flatten)]
    pub(crate) models: ModelArgs,
    /// Also try the part of the rim the camera does not see (flagged observed: false).
    #[arg(long)]
    pub(crate) inferred: bool,
    /// Intrinsics JSON for a depth PNG.
    #[arg(long)]
    pub(crate) intrinsics: Option<PathBuf>,
    /// Write the JSON report to this file, or "-" for stdout (then the summary goes to stderr). With several
    /// inputs: "-" or a file gets JSON lines (one report per input, in input order), a folder one FILE.json each.
    #[arg(long)]
    pub(crate) json: Option<PathBuf>,
    /// Draw the camera view with the rim and the grasps to this PNG (a folder with several inputs).
    #[arg(long)]
    pub(crate) image: Option<PathBuf>,
    /// Write the cloud with the gripper at the top grasp and pre-grasp as a coloured-point PLY (a folder with
    /// several inputs).
    #[arg(long)]
    pub(crate) export_ply: Option<PathBuf>,
    /// Number of grasps to report (best of distinct clusters).
    #[arg(long, default_value_t = 5)]
    pub(crate) top: usize,
    /// Pull profile each grasp's pull resistance is compared with: slow (0.1 m/s²), moderate (0.5), fast (1.0),
    /// or an acceleration in m/s².
    #[arg(long, default_value = "moderate")]
    pub(crate) profile: nozzle_grasp::score::pull::PullProfile,
    /// Units of a .ply's or .pcd's coordinates (a depth PNG's come from its intrinsics).
    #[arg(long, value_enum, default_value = "m")]
    pub(crate) units: nozzle_grasp::cloud::Units,
    #[command(flatten)]
    pub(crate) recording: RecordingArgs,
    /// Plan only the K-th of N equal shares of the inputs (K from 1), in order: the shares' JSON lines,
    /// concatenated in K order, are one run's. For batch systems (a Slurm array, a Kubernetes indexed Job).
    #[arg(long, value_name = "K/N")]
    pub(crate) shard: Option<nozzle_grasp::batch::Shard>,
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

#[derive(Args)]
pub(crate) struct EvalArgs {
    /// Folders holding scenes, or *.truth.json (a nozzle) and *.negative.json (no nozzle) files.
    #[arg(required = true)]
    pub(crate) inputs: Vec<PathBuf>,
    /// Target for every scene (default: the one each truth file names).
    #[arg(long)]
    pub(crate) target: Option<String>,
    /// Gripper (name or .toml).
    #[arg(long, default_value = "robotiq-2f85")]
    pub(crate) gripper: String,
    /// Print JSON (results and summary) instead of the table.
    #[arg(long, conflicts_with = "json_lines")]
    pub(crate) json: bool,
    /// Print one JSON line per scene (no summary): the lines of `--shard`s concatenate into one run's.
    #[arg(long)]
    pub(crate) json_lines: bool,
    /// Evaluate only the K-th of N equal shares of the scenes, in order (see `plan --shard`).
    #[arg(long, value_name = "K/N")]
    pub(crate) shard: Option<nozzle_grasp::batch::Shard>,
    /// No progress bar.
    #[arg(short, long)]
    pub(crate) quiet: bool,
}

#[derive(Args)]
pub(crate) struct SynthArgs {
    /// Target: star13b, star24c, star48b or a target .toml file.
    #[arg(long, default_value = "star24c")]
    pub(crate) target: String,
    /// Nozzle contour; default: the target model's.
    #[arg(long, value_enum)]
    pub(crate) profile: Option<ProfileArg>,
    /// Wall thickness of the rendered nozzle (m); default: the model's (the truth file records what was drawn).
    #[arg(long)]
    pub(crate) wall_thickness: Option<f64>,
    /// Contour angle at the exit of the rendered nozzle (degrees): a cone's half-angle or a bell's exit angle.
    #[arg(long)]
    pub(crate) exit_angle_deg: Option<f64>,
    /// Ovality of the rendered nozzle: semi-axes r(1 ± E) (e.g. 0.01).
    #[arg(long)]
    pub(crate) ovality: Option<f64>,
    /// A dent in the rendered wall, AZIMUTH_DEG:BELOW_EXIT_M:DEPTH_M:WIDTH_M (repeatable).
    #[arg(long)]
    pub(crate) dent: Vec<nozzle_grasp::synth::Dent>,
    /// Specular drop-out rate on metal near normal incidence, in [0, 1] (default 0).
    #[arg(long)]
    pub(crate) specular_dropout: Option<f64>,
    /// A scene with a circular edge but no open nozzle, sized by the target's exit radius (truth: no rim).
    #[arg(long, value_enum)]
    pub(crate) scene: Option<nozzle_grasp::synth::Distractor>,
    /// Camera distance to the rim centre (or to the rim point with --closeup) (m); default: seeded, 2.5–5 exit
    /// radii (0.3–0.5 m close-up).
    #[arg(long)]
    pub(crate) distance: Option<f64>,
    /// Nozzle axis tilt from the optical axis (degrees); default: seeded, 5–55.
    #[arg(long)]
    pub(crate) tilt_deg: Option<f64>,
    /// A wrist-camera close-up of one rim point (only an arc visible).
    #[arg(long)]
    pub(crate) closeup: bool,
    /// Background.
    #[arg(long, value_enum, default_value = "none")]
    pub(crate) background: nozzle_grasp::synth::Background,
    /// Resolution: 848x480 or 1280x720.
    #[arg(long, default_value = "848x480", value_parser = parse_resolution)]
    pub(crate) resolution: (usize, usize),
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub(crate) seed: u64,
    /// Render the clean ray cast (quantised) without noise or artefacts.
    #[arg(long)]
    pub(crate) clean: bool,
    /// Also write the organized PREFIX.pcd.
    #[arg(long)]
    pub(crate) pcd: bool,
    /// Also write PREFIX-depth.png and PREFIX-intrinsics.json.
    #[arg(long)]
    pub(crate) png: bool,
    /// Output prefix: PREFIX.ply and PREFIX.truth.json are always written.
    #[arg(short = 'o', long = "output")]
    pub(crate) output: PathBuf,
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

#[derive(Args)]
pub(crate) struct FeaturesArgs {
    /// Input cloud: .ply, .pcd, or a 16-bit depth .png (with --intrinsics or PREFIX-intrinsics.json beside it).
    pub(crate) input: PathBuf,
    /// Patch radius (m) for normals and curvatures.
    #[arg(long, conflicts_with = "knn")]
    pub(crate) radius: Option<f32>,
    /// Use the K nearest neighbours instead of a radius.
    #[arg(long)]
    pub(crate) knn: Option<usize>,
    /// Voxel-grid the input first (m).
    #[arg(long)]
    pub(crate) voxel: Option<f32>,
    /// Intrinsics JSON for a depth PNG.
    #[arg(long)]
    pub(crate) intrinsics: Option<PathBuf>,
    /// Units of a .ply's or .pcd's coordinates; the output is in metres.
    #[arg(long, value_enum, default_value = "m")]
    pub(crate) units: nozzle_grasp::cloud::Units,
    /// Output binary PLY with x y z nx ny nz k1 k2 d1x d1y d1z quality.
    #[arg(short = 'o', long = "output")]
    pub(crate) output: PathBuf,
    /// Print counts and curvature histograms.
    #[arg(long)]
    pub(crate) stats: bool,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Frame {
    Base,
    Camera,
}

#[derive(Args)]
pub(crate) struct IkArgs {
    /// Robot: ur5, ur10 or a robot .toml file (with --setup: the setup's robot unless given).
    #[arg(long)]
    pub(crate) robot: Option<String>,
    /// Position (m).
    #[arg(long, num_args = 3, value_names = ["X", "Y", "Z"], allow_hyphen_values = true, required = true)]
    pub(crate) position: Vec<f64>,
    /// Orientation quaternion, order x y z w.
    #[arg(long, num_args = 4, value_names = ["X", "Y", "Z", "W"], allow_hyphen_values = true, required = true)]
    pub(crate) quaternion: Vec<f64>,
    /// Frame of the pose: base, or camera (optical frame; needs --setup for the extrinsics).
    #[arg(long, value_enum, default_value = "base")]
    pub(crate) frame: Frame,
    /// A setup (name or .toml): then the pose is the TCP's and the setup's tool, limits and extrinsics apply.
    #[arg(long)]
    pub(crate) setup: Option<String>,
    /// Print JSON.
    #[arg(long)]
    pub(crate) json: bool,
}

#[derive(Args, Clone)]
pub(crate) struct PinchArgs {
    /// Target: star13b, star24c, star48b, or a target .toml file.
    #[arg(long, default_value = "star24c")]
    pub(crate) target: String,
    /// Grip force of each finger F_n (N).
    #[arg(long, default_value_t = 180.0)]
    pub(crate) force: f64,
    /// Fingertip sphere radius r_f (m), or "planar" for flat pads (then give --stiffness).
    #[arg(long, default_value = "0.01")]
    pub(crate) finger_radius: FingerShape,
    /// Hoop radius of curvature r of the nozzle wall at the contact (m) (paper Table 1: 0.04).
    #[arg(long, default_value_t = 0.04)]
    pub(crate) nozzle_radius: f64,
    /// Wall thickness t (m); default: the target model's.
    #[arg(long)]
    pub(crate) wall: Option<f64>,
    /// Gripper yaw ψ about the wall normal (degrees).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub(crate) psi_deg: f64,
    /// Contact depth below the nozzle exit plane (m): places the contact relative to the target's COM.
    #[arg(long, default_value_t = 0.01)]
    pub(crate) depth: f64,
    /// Fingertip material (a name from models/materials).
    #[arg(long, default_value = "aluminium")]
    pub(crate) finger_material: String,
    /// Wall material; default: the target model's.
    #[arg(long)]
    pub(crate) wall_material: Option<String>,
    /// Contact stiffness override for both contacts: k_n (N/m) k_t (N/m) k_θ (N·m/rad).
    #[arg(long, num_args = 3, value_names = ["KN", "KT", "KTHETA"])]
    pub(crate) stiffness: Option<Vec<f64>>,
}

#[derive(Args)]
pub(crate) struct ScoreArgs {
    /// An N-contact grasp as JSON (schema in README.md); replaces the pinch flags.
    #[arg(long)]
    pub(crate) contacts: Option<PathBuf>,
    #[command(flatten)]
    pub(crate) pinch: PinchArgs,
    /// Print the full result as JSON.
    #[arg(long)]
    pub(crate) json: bool,
}

#[derive(Args)]
pub(crate) struct SweepArgs {
    /// The parameter to sweep; all five when omitted.
    #[arg(long, value_enum)]
    pub(crate) parameter: Option<Parameter>,
    /// Values to use instead of the defaults (in the parameter's unit: N, m, deg, kg), comma-separated.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub(crate) values: Option<Vec<f64>>,
    /// Also write the rows as CSV to this file.
    #[arg(long)]
    pub(crate) csv: Option<PathBuf>,
    /// Print the rows as JSON instead of a table.
    #[arg(long)]
    pub(crate) json: bool,
    /// Also plot λ_min against each swept parameter to this PNG (one panel per parameter, the nominal ringed).
    #[arg(long)]
    pub(crate) plot: Option<PathBuf>,
    #[command(flatten)]
    pub(crate) pinch: PinchArgs,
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
    };
    nozzle_grasp::plan::PlanConfig::resolve(&choice).map_err(|e| match e {
        nozzle_grasp::plan::ResolveError::Input(e) => Failure::from(e),
        other => input_failure(other.to_string()),
    })
}
