//! Arguments of `plan`, `eval` and `features`.

use super::*;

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
