//! Arguments of `live` and `synth`.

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
