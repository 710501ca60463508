//! Arguments of `ik`, `score` and `sweep`.

use super::*;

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

#[derive(Args)]
pub(crate) struct SimulateArgs {
    /// A report written by `plan --json` (one frame's).
    pub(crate) report: PathBuf,
    /// The grasp's rank in the report.
    #[arg(long, default_value_t = 1)]
    pub(crate) grasp: usize,
    /// Pull profiles (repeatable): slow, moderate, fast, or an acceleration in m/s² (default: all three).
    #[arg(long)]
    pub(crate) profile: Vec<nozzle_grasp::score::pull::PullProfile>,
    /// Target model, when the report's is not a shipped one (a name or .toml).
    #[arg(long)]
    pub(crate) target: Option<String>,
    /// Gripper model, when the report's is not a shipped one (a name or .toml).
    #[arg(long)]
    pub(crate) gripper: Option<String>,
    /// Time step (s).
    #[arg(long, default_value_t = 0.002)]
    pub(crate) dt: f64,
    /// Write the result as JSON to this file (`-`: stdout).
    #[arg(long)]
    pub(crate) json: Option<PathBuf>,
    /// Write the time signals as CSV.
    #[arg(long)]
    pub(crate) csv: Option<PathBuf>,
    /// Plot the slip signals to a PNG.
    #[arg(long)]
    pub(crate) plot: Option<PathBuf>,
}
