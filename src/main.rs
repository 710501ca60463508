//! The `nozzle-grasp` command: parses arguments, calls the library, prints.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use nozzle_grasp::contacts_file::{ContactsFile, describe_score_error};
use nozzle_grasp::error::InputError;
use nozzle_grasp::kinematics::{PoseSpec, Robot};
use nozzle_grasp::models;
use nozzle_grasp::reachability::Setup;
use nozzle_grasp::score::{self, FingerShape, Fingertip, PinchParams, ScoreOptions, Stability, StiffnessOverride};
use nozzle_grasp::sweep::{self, Parameter, PinchSetup, SweepRow};

/// Exit code for bad input (unreadable or malformed file, invalid contact, unknown model).
const EXIT_INPUT: u8 = 2;
/// Exit code for an unreachable pose.
const EXIT_UNREACHABLE: u8 = 3;
/// Exit code of `plan` when no rim is found.
const EXIT_NO_RIM: u8 = 4;
/// Exit code of `plan` when a rim is found but no valid grasp.
const EXIT_NO_GRASP: u8 = 5;

#[derive(Parser)]
#[command(
    name = "nozzle-grasp",
    version,
    about = "Grasp a spent rocket stage by its nozzle rim: ISM grasp stability, sweeps"
)]
struct Cli {
    /// More detail on stderr (per-stage counts of every input in batch mode).
    #[arg(short, long, global = true, conflicts_with = "quiet")]
    verbose: bool,
    /// Only errors on stderr, no summaries or progress bar; machine output (JSON) is unaffected.
    #[arg(short, long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Plan a grasp: find the rim in a cloud, score candidate pinches, print the best and write the JSON report.
    Plan(PlanArgs),
    /// Score a grasp's stability: the nozzle pinch from flags, or any N-contact grasp from a JSON file.
    Score(ScoreArgs),
    /// One-at-a-time sensitivity analysis of the nozzle pinch around the nominal (paper §2.4, Table 2).
    Sweep(SweepArgs),
    /// Inverse kinematics of a UR arm: every closed-form solution of a pose.
    Ik(IkArgs),
    /// Normals and signed principal curvatures (1/m) of a point cloud, written as a PLY for CloudCompare.
    Features(FeaturesArgs),
    /// A synthetic D435 depth frame of a nozzle, with ground truth.
    Synth(SynthArgs),
    /// Live grasp planning from a RealSense D435 or a recorded .bag: one JSON line per processed frame.
    #[cfg(feature = "realsense")]
    Live(LiveArgs),
    /// Accuracy of the planner (rim and top grasp) against synthetic ground truth (folders or *.truth.json files).
    Eval(EvalArgs),
}

#[cfg(feature = "realsense")]
#[derive(Args)]
struct LiveArgs {
    /// Play back this recording (non-real-time: every frame is processed) instead of a live device.
    #[arg(long)]
    bag: Option<PathBuf>,
    /// Serial number of the device to open (live).
    #[arg(long)]
    serial: Option<String>,
    /// Depth resolution WxH (live).
    #[arg(long, default_value = "848x480")]
    resolution: String,
    /// Frame rate (live).
    #[arg(long, default_value_t = 30)]
    fps: usize,
    /// Stop after this many processed frames.
    #[arg(long)]
    frames: Option<usize>,
    /// Process every K-th frame.
    #[arg(long, default_value_t = 1)]
    every: usize,
    #[command(flatten)]
    models: ModelArgs,
    /// Write one JSON line per processed frame here ("-" for stdout).
    #[arg(long)]
    json_lines: Option<PathBuf>,
}

/// The models and ranges a plan uses (shared by `plan` and `live`).
#[derive(Args)]
struct ModelArgs {
    /// Setup (name or .toml): robot and camera-to-base extrinsics enable reachability and base-frame poses.
    /// Without it the testbed's target, gripper, ψ range and pre-grasp offset are used, reachability is not checked.
    #[arg(long)]
    setup: Option<String>,
    /// Target: star13b, star24c, star48b, a target .toml, or auto (the default without --setup): the known target
    /// whose rim the frame supports best. Repeat it to add target files to auto's choice (`--target auto --target
    /// bowl.toml`); several targets without auto choose among those alone. With one given target, a frame whose rim
    /// fits another built-in target names it in the error.
    #[arg(long)]
    target: Vec<String>,
    /// Gripper: robotiq-2f85, robotiq-2f85-sphere8|10|12, onrobot-rg2 or a gripper .toml (default: the setup's).
    #[arg(long)]
    gripper: Option<String>,
    /// Gripper yaw range ψ (degrees), default: the setup's.
    #[arg(long, num_args = 2, value_names = ["MIN", "MAX"], allow_hyphen_values = true)]
    psi_range_deg: Option<Vec<f64>>,
    /// Grip force per finger (N); default: the gripper's.
    #[arg(long)]
    force: Option<f64>,
    /// Confidence a rim needs, in [0, 1] (default 0.5: every verification test passes; see rim.evidence).
    #[arg(long)]
    min_confidence: Option<f64>,
}

#[derive(Args)]
struct PlanArgs {
    /// Input clouds: .ply, .pcd, or 16-bit depth .png (with --intrinsics or PREFIX-intrinsics.json beside it);
    /// folders (their .ply, .pcd and -depth.png files) and glob patterns too. Several inputs run in parallel.
    #[arg(required = true)]
    inputs: Vec<String>,
    #[command(flatten)]
    models: ModelArgs,
    /// Also try the part of the rim the camera does not see (flagged observed: false).
    #[arg(long)]
    inferred: bool,
    /// Intrinsics JSON for a depth PNG.
    #[arg(long)]
    intrinsics: Option<PathBuf>,
    /// Write the JSON report to this file, or "-" for stdout (then the summary goes to stderr). With several
    /// inputs: "-" or a file gets JSON lines (one report per input, in input order), a folder one FILE.json each.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Draw the camera view with the rim and the grasps to this PNG (a folder with several inputs).
    #[arg(long)]
    image: Option<PathBuf>,
    /// Write the cloud with the gripper at the top grasp and pre-grasp as a coloured-point PLY (a folder with
    /// several inputs).
    #[arg(long)]
    export_ply: Option<PathBuf>,
    /// Number of grasps to report (best of distinct clusters).
    #[arg(long, default_value_t = 5)]
    top: usize,
}

#[derive(Args)]
struct EvalArgs {
    /// Folders holding scenes, or *.truth.json (a nozzle) and *.negative.json (no nozzle) files.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Target for every scene (default: the one each truth file names).
    #[arg(long)]
    target: Option<String>,
    /// Gripper (name or .toml).
    #[arg(long, default_value = "robotiq-2f85")]
    gripper: String,
    /// Print JSON (results and summary) instead of the table.
    #[arg(long)]
    json: bool,
    /// No progress bar.
    #[arg(short, long)]
    quiet: bool,
}

#[derive(Args)]
struct SynthArgs {
    /// Target: star13b, star24c, star48b or a target .toml file.
    #[arg(long, default_value = "star24c")]
    target: String,
    /// Nozzle contour; default: the target model's.
    #[arg(long, value_enum)]
    profile: Option<ProfileArg>,
    /// Wall thickness of the rendered nozzle (m); default: the model's (the truth file records what was drawn).
    #[arg(long)]
    wall_thickness: Option<f64>,
    /// Contour angle at the exit of the rendered nozzle (degrees): a cone's half-angle or a bell's exit angle.
    #[arg(long)]
    exit_angle_deg: Option<f64>,
    /// Ovality of the rendered nozzle: semi-axes r(1 ± E) (e.g. 0.01).
    #[arg(long)]
    ovality: Option<f64>,
    /// A dent in the rendered wall, AZIMUTH_DEG:BELOW_EXIT_M:DEPTH_M:WIDTH_M (repeatable).
    #[arg(long)]
    dent: Vec<String>,
    /// Specular drop-out rate on metal near normal incidence, in [0, 1] (default 0).
    #[arg(long)]
    specular_dropout: Option<f64>,
    /// A scene with a circular edge but no open nozzle, sized by the target's exit radius (truth: no rim).
    #[arg(long, value_enum)]
    scene: Option<nozzle_grasp::synth::Distractor>,
    /// Camera distance to the rim centre (or to the rim point with --closeup) (m); default: seeded, 2.5–5 exit
    /// radii (0.3–0.5 m close-up).
    #[arg(long)]
    distance: Option<f64>,
    /// Nozzle axis tilt from the optical axis (degrees); default: seeded, 5–55.
    #[arg(long)]
    tilt_deg: Option<f64>,
    /// A wrist-camera close-up of one rim point (only an arc visible).
    #[arg(long)]
    closeup: bool,
    /// Background.
    #[arg(long, value_enum, default_value = "none")]
    background: nozzle_grasp::synth::Background,
    /// Resolution: 848x480 or 1280x720.
    #[arg(long, default_value = "848x480")]
    resolution: String,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Render the clean ray cast (quantised) without noise or artefacts.
    #[arg(long)]
    clean: bool,
    /// Also write the organized PREFIX.pcd.
    #[arg(long)]
    pcd: bool,
    /// Also write PREFIX-depth.png and PREFIX-intrinsics.json.
    #[arg(long)]
    png: bool,
    /// Output prefix: PREFIX.ply and PREFIX.truth.json are always written.
    #[arg(short = 'o', long = "output")]
    output: PathBuf,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum ProfileArg {
    Bell,
    Cone,
}

#[derive(Args)]
struct FeaturesArgs {
    /// Input cloud: .ply, .pcd, or a 16-bit depth .png (with --intrinsics or PREFIX-intrinsics.json beside it).
    input: PathBuf,
    /// Patch radius (m) for normals and curvatures.
    #[arg(long, conflicts_with = "knn")]
    radius: Option<f32>,
    /// Use the K nearest neighbours instead of a radius.
    #[arg(long)]
    knn: Option<usize>,
    /// Voxel-grid the input first (m).
    #[arg(long)]
    voxel: Option<f32>,
    /// Intrinsics JSON for a depth PNG.
    #[arg(long)]
    intrinsics: Option<PathBuf>,
    /// Output binary PLY with x y z nx ny nz k1 k2 d1x d1y d1z quality.
    #[arg(short = 'o', long = "output")]
    output: PathBuf,
    /// Print counts and curvature histograms.
    #[arg(long)]
    stats: bool,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Frame {
    Base,
    Camera,
}

#[derive(Args)]
struct IkArgs {
    /// Robot: ur5, ur10 or a robot .toml file (with --setup: the setup's robot unless given).
    #[arg(long)]
    robot: Option<String>,
    /// Position (m).
    #[arg(long, num_args = 3, value_names = ["X", "Y", "Z"], allow_hyphen_values = true, required = true)]
    position: Vec<f64>,
    /// Orientation quaternion, order x y z w.
    #[arg(long, num_args = 4, value_names = ["X", "Y", "Z", "W"], allow_hyphen_values = true, required = true)]
    quaternion: Vec<f64>,
    /// Frame of the pose: base, or camera (optical frame; needs --setup for the extrinsics).
    #[arg(long, value_enum, default_value = "base")]
    frame: Frame,
    /// A setup (name or .toml): then the pose is the TCP's and the setup's tool, limits and extrinsics apply.
    #[arg(long)]
    setup: Option<String>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Clone)]
struct PinchArgs {
    /// Target: star13b, star24c, star48b, or a target .toml file.
    #[arg(long, default_value = "star24c")]
    target: String,
    /// Grip force of each finger F_n (N).
    #[arg(long, default_value_t = 180.0)]
    force: f64,
    /// Fingertip sphere radius r_f (m), or "planar" for flat pads (then give --stiffness).
    #[arg(long, default_value = "0.01")]
    finger_radius: String,
    /// Hoop radius of curvature r of the nozzle wall at the contact (m) (paper Table 1: 0.04).
    #[arg(long, default_value_t = 0.04)]
    nozzle_radius: f64,
    /// Wall thickness t (m); default: the target model's.
    #[arg(long)]
    wall: Option<f64>,
    /// Gripper yaw ψ about the wall normal (degrees).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    psi_deg: f64,
    /// Contact depth below the nozzle exit plane (m): places the contact relative to the target's COM.
    #[arg(long, default_value_t = 0.01)]
    depth: f64,
    /// Fingertip material (a name from models/materials).
    #[arg(long, default_value = "aluminium")]
    finger_material: String,
    /// Wall material; default: the target model's.
    #[arg(long)]
    wall_material: Option<String>,
    /// Contact stiffness override for both contacts: k_n (N/m) k_t (N/m) k_θ (N·m/rad).
    #[arg(long, num_args = 3, value_names = ["KN", "KT", "KTHETA"])]
    stiffness: Option<Vec<f64>>,
}

#[derive(Args)]
struct ScoreArgs {
    /// An N-contact grasp as JSON (schema in README.md); replaces the pinch flags.
    #[arg(long)]
    contacts: Option<PathBuf>,
    #[command(flatten)]
    pinch: PinchArgs,
    /// Print the full result as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct SweepArgs {
    /// The parameter to sweep; all five when omitted.
    #[arg(long, value_enum)]
    parameter: Option<Parameter>,
    /// Values to use instead of the defaults (in the parameter's unit: N, m, deg, kg), comma-separated.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    values: Option<Vec<f64>>,
    /// Also write the rows as CSV to this file.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Print the rows as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Also plot λ_min against each swept parameter to this PNG (one panel per parameter, the nominal ringed).
    #[arg(long)]
    plot: Option<PathBuf>,
    #[command(flatten)]
    pinch: PinchArgs,
}

fn main() -> ExitCode {
    // Piping into `head` closes stdout early: exit quietly as Unix tools do rather than panic in println!.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    let verbosity = if cli.quiet {
        Verbosity::Quiet
    } else if cli.verbose {
        Verbosity::Verbose
    } else {
        Verbosity::Normal
    };
    let result = match cli.command {
        Command::Plan(a) => run_plan(a, verbosity),
        #[cfg(feature = "realsense")]
        Command::Live(a) => run_live(a, verbosity),
        Command::Score(a) => run_score(a),
        Command::Sweep(a) => run_sweep(a),
        Command::Ik(a) => run_ik(a),
        Command::Features(a) => run_features(a),
        Command::Synth(a) => run_synth(a),
        Command::Eval(a) => run_eval(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if !e.message.is_empty() {
                eprintln!("error: {}", e.message);
            }
            ExitCode::from(e.code)
        }
    }
}

/// How much goes to stderr.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Verbosity {
    Quiet,
    Normal,
    Verbose,
}

struct Failure {
    message: String,
    code: u8,
}

impl From<InputError> for Failure {
    fn from(e: InputError) -> Self {
        Self { message: e.to_string(), code: EXIT_INPUT }
    }
}

fn input_failure(message: String) -> Failure {
    Failure { message, code: EXIT_INPUT }
}

fn pinch_setup(a: &PinchArgs) -> Result<PinchSetup, Failure> {
    let target = models::target(&a.target)?;
    let shape = if a.finger_radius.eq_ignore_ascii_case("planar") {
        FingerShape::Planar
    } else {
        let r: f64 = a.finger_radius.parse().map_err(|_| {
            input_failure(format!("--finger-radius: expected metres or 'planar', got '{}'", a.finger_radius))
        })?;
        FingerShape::Sphere { radius: r }
    };
    let stiffness = match a.stiffness.as_deref() {
        Some([kn, kt, kth]) => StiffnessOverride::full(*kn, *kt, *kth),
        _ => StiffnessOverride::default(),
    };
    let wall_material = match &a.wall_material {
        Some(m) => models::material(m)?,
        None => target.nozzle.material,
    };
    let params = PinchParams {
        hoop_radius: a.nozzle_radius,
        wall_thickness: a.wall.unwrap_or(target.nozzle.wall_thickness),
        force: a.force,
        psi: a.psi_deg.to_radians(),
        finger: Fingertip { shape, material: models::material(&a.finger_material)?, stiffness },
        wall_material,
    };
    if !(a.depth >= 0.0 && a.depth <= target.nozzle.length) {
        return Err(input_failure(format!(
            "--depth must lie in [0, {}] m (the nozzle's length)",
            target.nozzle.length
        )));
    }
    Ok(PinchSetup { target, depth: a.depth, azimuth: 0.0, params, mass_scale: 1.0 })
}

fn run_score(a: ScoreArgs) -> Result<(), Failure> {
    let opts = ScoreOptions::default();
    let (description, header, stability) = if let Some(path) = &a.contacts {
        let file = ContactsFile::read(path)?;
        let grasp = file.to_grasp(path)?;
        let s = score::evaluate(&grasp, &opts).map_err(|e| describe_score_error(path, &e))?;
        let header = format!("grasp from {} ({} contacts)", path.display(), grasp.contacts.len());
        (serde_json::json!({ "contacts_file": path }), header, s)
    } else {
        let setup = pinch_setup(&a.pinch)?;
        let s = setup.evaluate(&opts).map_err(|e| input_failure(e.to_string()))?;
        let p = &setup.params;
        let header = format!(
            "{} nozzle pinch: F_n {} N per finger, fingertip {}, r {} m, t {} m, psi {:.1} deg, depth {} m",
            setup.target.name,
            p.force,
            p.finger.shape,
            p.hoop_radius,
            p.wall_thickness,
            p.psi.to_degrees(),
            setup.depth
        );
        (pinch_description(&setup), header, s)
    };
    if a.json {
        let mut v = serde_json::to_value(&stability).expect("serialisable");
        v.as_object_mut().expect("object").insert("input".into(), description);
        println!("{}", serde_json::to_string_pretty(&v).expect("serialisable"));
    } else {
        print_stability(&header, &stability);
    }
    Ok(())
}

fn pinch_description(s: &PinchSetup) -> serde_json::Value {
    let p = &s.params;
    serde_json::json!({
        "target": s.target.name,
        "target_mass_kg": s.target.mass.mass * s.mass_scale,
        "force_n": p.force,
        "finger": p.finger.shape,
        "finger_material": p.finger.material.name,
        "wall_material": p.wall_material.name,
        "nozzle_radius_m": p.hoop_radius,
        "wall_thickness_m": p.wall_thickness,
        "psi_rad": p.psi,
        "depth_m": s.depth,
        "frame": "pinch: origin mid-wall at the contact, x circumferential, y along the wall toward the exit, z radially outward",
    })
}

fn print_stability(header: &str, s: &Stability) {
    println!("{header}");
    let eig: Vec<String> =
        s.eigenvalues.iter().map(|x| if x.is_finite() { format!("{x:.4e}") } else { "rigid".into() }).collect();
    println!("eigenvalues of M^-1 K_o (1/s^2): {}", eig.join("  "));
    let hz = s.softest_mode_hz.map(|f| format!(", softest mode {f:.3} Hz")).unwrap_or_default();
    println!("lambda_min = {:.6e} 1/s^2 -> {}{} (mostly {})", s.lambda_min, s.class, hz, s.softest_mode_axis);
    if s.balanced {
        println!("equilibrium: balanced (asymmetry {:.1e})", s.asymmetry);
    } else {
        let w = s.net_wrench;
        println!(
            "equilibrium: NOT balanced: net force [{:.3}, {:.3}, {:.3}] N, moment [{:.3}, {:.3}, {:.3}] N*m, asymmetry {:.3e}; eigenvalues are of K_o's symmetric part",
            w[0], w[1], w[2], w[3], w[4], w[5], s.asymmetry
        );
    }
    if s.nonconservative > 0.0 {
        println!(
            "non-conservative part (follower tangential/torsional preloads, ism.md §4): {:.3e} of K_o, beside the \
             imbalance's {:.3e}; eigenvalues are of K_o's symmetric part",
            s.nonconservative, s.imbalance_asymmetry
        );
    }
    if s.rigid_modes > 0 {
        println!(
            "planar pads: {} rolling mode(s) rigid (line-contact limit) and removed from the eigenproblem",
            s.rigid_modes
        );
    }
    for (i, c) in s.contacts.iter().enumerate() {
        let a = c.contact_radius.map(|a| format!(", a {:.3} mm", a * 1e3)).unwrap_or_default();
        println!(
            "contact {i}: k_n {:.3e} N/m, k_t {:.3e} N/m, k_theta {:.3e} N*m/rad{a} ({:?}, {})",
            c.k_n,
            c.k_t,
            c.k_theta,
            c.stiffness_source,
            match c.contact_model {
                score::ContactModel::Hertzian { .. } => "Hertzian point".to_string(),
                score::ContactModel::PlanarLimit { concave: true, .. } =>
                    "planar line-contact limit; on a concave wall the real pad bears on its edges".to_string(),
                score::ContactModel::PlanarLimit { .. } => "planar line-contact limit".to_string(),
            }
        );
    }
}

fn run_sweep(a: SweepArgs) -> Result<(), Failure> {
    let nominal = pinch_setup(&a.pinch)?;
    let opts = ScoreOptions::default();
    let params: Vec<Parameter> = a.parameter.map(|p| vec![p]).unwrap_or_else(|| Parameter::ALL.to_vec());
    let mut rows: Vec<SweepRow> = Vec::new();
    for p in &params {
        let values = a.values.clone().unwrap_or_else(|| p.default_values());
        rows.extend(sweep::sweep(&nominal, *p, &values, &opts));
    }
    if let Some(path) = &a.csv {
        write_csv_file(path, &rows)?;
    }
    if let Some(path) = &a.plot {
        nozzle_grasp::picture::sweep_plot(&rows, path).map_err(|e| input_failure(format!("--plot: {e}")))?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rows).expect("serialisable"));
        return Ok(());
    }
    println!(
        "{}: one-at-a-time sweep around F_n {} N, r_f {}, r {} m, psi {} deg",
        nominal.target.name, a.pinch.force, a.pinch.finger_radius, a.pinch.nozzle_radius, a.pinch.psi_deg
    );
    let mut last = None;
    for r in &rows {
        if last != Some(r.parameter) {
            println!(
                "\n{:>14} {:>12} {:>16} {:>9} {:>10}",
                r.parameter.name(),
                format!("value ({})", r.unit),
                "lambda_min 1/s^2",
                "class",
                "mode Hz"
            );
            last = Some(r.parameter);
        }
        let mark = if r.nominal { "*" } else { " " };
        match (r.lambda_min, r.class) {
            (Some(l), Some(c)) => println!(
                "{:>14} {:>12} {:>16.6e} {:>9} {:>10}",
                mark,
                r.value,
                l,
                c.to_string(),
                r.softest_mode_hz.map(|f| format!("{f:.3}")).unwrap_or_else(|| "-".into())
            ),
            _ => println!("{:>14} {:>12} {:>16} {}", mark, r.value, "invalid", r.note.as_deref().unwrap_or("")),
        }
    }
    println!("\n* nominal");
    Ok(())
}

fn write_csv_file(path: &Path, rows: &[SweepRow]) -> Result<(), Failure> {
    let mut f =
        std::fs::File::create(path).map_err(|e| input_failure(format!("{}: cannot write: {e}", path.display())))?;
    sweep::write_csv(rows, &mut f).map_err(|e| input_failure(format!("{}: cannot write: {e}", path.display())))
}

fn run_ik(a: IkArgs) -> Result<(), Failure> {
    let setup = a.setup.as_deref().map(Setup::load).transpose()?;
    let mut robot = match (&a.robot, &setup) {
        (Some(r), _) => Robot::load(r)?,
        (None, Some(s)) => s.robot.clone(),
        (None, None) => Robot::load("ur5")?,
    };
    if let (Some(_), Some(s)) = (&a.robot, &setup) {
        robot.tool = s.robot.tool;
        robot.joint_limits = s.robot.joint_limits;
    }
    let spec = PoseSpec {
        translation: [a.position[0], a.position[1], a.position[2]],
        quaternion_xyzw: [a.quaternion[0], a.quaternion[1], a.quaternion[2], a.quaternion[3]],
    };
    let pose = spec.to_isometry().map_err(|e| input_failure(format!("--quaternion/--position: {e}")))?;
    let in_base = match (a.frame, &setup) {
        (Frame::Base, _) => pose,
        (Frame::Camera, Some(s)) => s.camera_to_base * pose,
        (Frame::Camera, None) => {
            return Err(input_failure("--frame camera needs --setup for the camera-to-base extrinsics".into()));
        }
    };
    // Without a setup the pose is the flange's; with one it is the TCP's.
    let flange = if setup.is_some() { in_base * robot.tool.inverse() } else { in_base };
    match robot.ik(&flange.to_homogeneous(), &[0.0; 6]) {
        Ok(sols) => {
            if a.json {
                let v = serde_json::json!({
                    "robot": robot.name,
                    "frame": if setup.is_some() { "tcp in base" } else { "flange (tool0) in base" },
                    "solutions": sols,
                });
                println!("{}", serde_json::to_string_pretty(&v).expect("serialisable"));
            } else {
                println!(
                    "{}: {} solution(s) for the {} pose",
                    robot.name,
                    sols.len(),
                    if setup.is_some() { "TCP" } else { "flange (tool0)" }
                );
                for s in &sols {
                    let j: Vec<String> = s.joints.iter().map(|x| format!("{x:9.5}")).collect();
                    let sing = s.singularity.map(|x| format!("  singular: {x:?}")).unwrap_or_default();
                    println!(
                        "  branch {}: joints (rad) [{}]  residual {:.1e}  manipulability {:.4}{sing}",
                        s.branch,
                        j.join(","),
                        s.residual,
                        s.manipulability
                    );
                }
            }
            Ok(())
        }
        Err(e) => Err(Failure { message: format!("{}: pose unreachable: {e}", robot.name), code: EXIT_UNREACHABLE }),
    }
}

fn run_features(a: FeaturesArgs) -> Result<(), Failure> {
    use nozzle_grasp::cloud::{self, filter};
    use nozzle_grasp::geometry::{self, GeometryParams, Neighbourhood};
    let t0 = std::time::Instant::now();
    let mut cloud = cloud::io::read(&a.input, a.intrinsics.as_deref())?;
    let read_ms = t0.elapsed().as_secs_f64() * 1e3;
    let total = cloud.len();
    let valid = cloud.valid_count();
    if valid == 0 {
        return Err(input_failure(format!("{}: all {total} points are invalid (NaN or infinite)", a.input.display())));
    }
    let mut removed_voxel = 0;
    if let Some(v) = a.voxel {
        if v.is_nan() || v <= 0.0 {
            return Err(input_failure("--voxel must be positive (m)".into()));
        }
        filter::remove_invalid(&mut cloud);
        removed_voxel = filter::voxel_grid(&mut cloud, v);
    }
    let neighbourhood = match (a.radius, a.knn) {
        (_, Some(k)) if k >= 6 => Neighbourhood::Knn(k),
        (_, Some(k)) => return Err(input_failure(format!("--knn must be at least 6, got {k}"))),
        (Some(r), None) if r > 0.0 => Neighbourhood::Radius(r),
        (Some(r), None) => return Err(input_failure(format!("--radius must be positive (m), got {r}"))),
        (None, None) => Neighbourhood::Radius(0.02),
    };
    let params = GeometryParams { neighbourhood, ..Default::default() };
    let t1 = std::time::Instant::now();
    let g = if cloud.organized.is_some() && cloud.intrinsics.is_some() {
        geometry::estimate_organized(&cloud, &params)
    } else {
        geometry::estimate(&cloud, &params)
    };
    let geo_ms = t1.elapsed().as_secs_f64() * 1e3;
    // Write the valid points only (CloudCompare and MeshLab do not like NaN coordinates).
    let keep: Vec<usize> = (0..cloud.len()).filter(|&i| cloud::is_finite(&cloud.positions[i])).collect();
    let out = cloud::PointCloud {
        positions: keep.iter().map(|&i| cloud.positions[i]).collect(),
        normals: Some(keep.iter().map(|&i| g.normals[i]).collect()),
        colors: cloud.colors.as_ref().map(|c| keep.iter().map(|&i| c[i]).collect()),
        ..Default::default()
    };
    let col = |f: &dyn Fn(usize) -> f32| -> Vec<f32> { keep.iter().map(|&i| f(i)).collect() };
    let (k1, k2) = (col(&|i| g.k1[i]), col(&|i| g.k2[i]));
    let (d1x, d1y, d1z) = (col(&|i| g.d1[i][0]), col(&|i| g.d1[i][1]), col(&|i| g.d1[i][2]));
    let quality = col(&|i| g.quality[i]);
    cloud::io::write_ply(
        &a.output,
        &out,
        &[("k1", &k1), ("k2", &k2), ("d1x", &d1x), ("d1y", &d1y), ("d1z", &d1z), ("quality", &quality)],
    )?;
    let estimated = k1.iter().filter(|k| k.is_finite()).count();
    println!(
        "{}: {total} points, {valid} valid{}; curvature estimated at {estimated}; wrote {}",
        a.input.display(),
        if a.voxel.is_some() { format!(", {removed_voxel} merged by the voxel grid") } else { String::new() },
        a.output.display()
    );
    if a.stats {
        println!("timing: read {read_ms:.1} ms, normals + curvatures {geo_ms:.1} ms");
        for (name, v) in [("k1", &k1), ("k2", &k2)] {
            let mut f: Vec<f32> = v.iter().copied().filter(|x| x.is_finite()).collect();
            if f.is_empty() {
                continue;
            }
            f.sort_by(f32::total_cmp);
            let q = |p: f64| f[((f.len() - 1) as f64 * p) as usize];
            println!(
                "{name} (1/m): min {:.1}  p5 {:.1}  median {:.1}  p95 {:.1}  max {:.1}",
                f[0],
                q(0.05),
                q(0.5),
                q(0.95),
                f[f.len() - 1]
            );
            let edges = [-f32::INFINITY, -100.0, -50.0, -20.0, -5.0, 5.0, 20.0, 50.0, 100.0, f32::INFINITY];
            let mut line = String::new();
            for w in edges.windows(2) {
                let c = f.iter().filter(|x| **x >= w[0] && **x < w[1]).count();
                line += &format!("  [{}, {}): {c}", w[0], w[1]);
            }
            println!("  histogram{line}");
        }
    }
    Ok(())
}

/// PREFIX-depth.png and PREFIX-intrinsics.json of a rendered scene.
fn write_depth(prefix: &str, scene: &nozzle_grasp::synth::Scene) -> Result<(), Failure> {
    let i = &scene.intrinsics;
    nozzle_grasp::cloud::io::write_depth_png(
        Path::new(&format!("{prefix}-depth.png")),
        &scene.depth,
        i.width,
        i.height,
    )?;
    let path = format!("{prefix}-intrinsics.json");
    let intr = serde_json::to_string_pretty(i).expect("serialisable");
    std::fs::write(&path, intr).map_err(|e| input_failure(format!("{path}: cannot write: {e}")))?;
    Ok(())
}

fn parse_dents(v: &[String]) -> Result<Vec<nozzle_grasp::synth::Dent>, Failure> {
    v.iter()
        .map(|d| {
            let x: Vec<f64> = d.split(':').filter_map(|x| x.trim().parse().ok()).collect();
            match x[..] {
                [az, below, depth, width] if below >= 0.0 && depth.abs() < 0.05 && width > 0.0 => {
                    Ok(nozzle_grasp::synth::Dent { azimuth: az.to_radians(), below_exit: below, depth, width })
                }
                _ => Err(input_failure(format!(
                    "--dent {d}: expected AZIMUTH_DEG:BELOW_EXIT_M:DEPTH_M:WIDTH_M (below ≥ 0, |depth| < 0.05 m, width > 0)"
                ))),
            }
        })
        .collect()
}

fn run_synth(a: SynthArgs) -> Result<(), Failure> {
    use nozzle_grasp::cloud;
    use nozzle_grasp::models::NozzleProfile;
    use nozzle_grasp::synth::{self, SensorModel, SynthParams};
    use rand::{Rng, SeedableRng};
    let mut target = models::target(&a.target)?;
    if let Some(p) = a.profile {
        let profile = match p {
            ProfileArg::Bell => NozzleProfile::Bell,
            ProfileArg::Cone => NozzleProfile::Cone,
        };
        target = target.with_profile(profile).map_err(|e| input_failure(format!("--profile: {e}")))?;
    }
    if a.wall_thickness.is_some_and(|w| !(w > 0.0 && w < 0.1)) {
        return Err(input_failure("--wall-thickness must be in (0, 0.1) m".into()));
    }
    target = target
        .with_contour(a.wall_thickness, a.exit_angle_deg.map(f64::to_radians))
        .map_err(|e| input_failure(format!("--wall-thickness/--exit-angle-deg: {e}")))?;
    let resolution = match a.resolution.as_str() {
        "848x480" => (848, 480),
        "1280x720" => (1280, 720),
        other => return Err(input_failure(format!("--resolution: expected 848x480 or 1280x720, got '{other}'"))),
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(a.seed ^ 0x5eed);
    let re = target.nozzle.exit_radius;
    let distance = a
        .distance
        .unwrap_or_else(|| if a.closeup { rng.random_range(0.3..0.5) } else { re * rng.random_range(2.5..5.0) });
    let tilt = a.tilt_deg.unwrap_or_else(|| rng.random_range(5.0..55.0));
    if a.ovality.is_some_and(|e| !(-0.1..0.1).contains(&e))
        || a.specular_dropout.is_some_and(|r| !(0.0..=1.0).contains(&r))
    {
        return Err(input_failure("--ovality must be within ±0.1 and --specular-dropout within [0, 1]".into()));
    }
    if !(distance > 0.0 && distance.is_finite() && (0.0..=85.0).contains(&tilt)) {
        return Err(input_failure("--distance must be positive and --tilt-deg within [0, 85]".into()));
    }
    let params = SynthParams {
        target,
        distance,
        tilt: tilt.to_radians(),
        tilt_azimuth: rng.random_range(0.0..std::f64::consts::TAU),
        closeup: a.closeup,
        background: a.background,
        resolution,
        seed: a.seed,
        sensor: SensorModel {
            artefacts: !a.clean,
            specular_dropout: a.specular_dropout.unwrap_or(0.0),
            ..Default::default()
        },
        flaws: synth::Flaws { ovality: a.ovality.unwrap_or(0.0), dents: parse_dents(&a.dent)? },
    };
    let prefix = a.output.to_string_lossy().to_string();
    if let Some(kind) = a.scene {
        let scene = synth::render_distractor(kind, &params);
        let mut cloud = scene.cloud();
        cloud::filter::remove_invalid(&mut cloud);
        cloud::io::write_ply(Path::new(&format!("{prefix}.ply")), &cloud, &[])?;
        write_depth(&prefix, &scene)?;
        let truth = serde_json::json!({ "negative": kind, "rim": null, "target": params.target.name,
            "note": "a circular edge but no open nozzle: a planner must find no rim", "distance": distance,
            "tilt_deg": tilt, "seed": a.seed, "intrinsics": scene.intrinsics });
        std::fs::write(format!("{prefix}.negative.json"), serde_json::to_string_pretty(&truth).expect("json"))
            .map_err(|e| input_failure(format!("{prefix}.negative.json: cannot write: {e}")))?;
        println!(
            "{prefix}: {kind:?} sized for {} at {distance:.3} m, tilt {tilt:.1} deg: {} points",
            params.target.name,
            cloud.len()
        );
        return Ok(());
    }
    let scene = synth::render(&params);
    let mut cloud = scene.cloud();
    let organized = cloud.clone();
    cloud::filter::remove_invalid(&mut cloud);
    let ply = PathBuf::from(format!("{prefix}.ply"));
    cloud::io::write_ply(&ply, &cloud, &[])?;
    if a.pcd {
        cloud::io::write_pcd(Path::new(&format!("{prefix}.pcd")), &organized)?;
    }
    if a.png {
        write_depth(&prefix, &scene)?;
    }
    let truth_path = format!("{prefix}.truth.json");
    std::fs::write(&truth_path, serde_json::to_string_pretty(&scene.truth).expect("serialisable"))
        .map_err(|e| input_failure(format!("{truth_path}: cannot write: {e}")))?;
    println!(
        "{}: {} at {:.3} m, tilt {:.1} deg{}: {} points {:?}; wrote {}",
        prefix,
        scene.truth.target,
        distance,
        tilt,
        if a.closeup { ", close-up" } else { "" },
        cloud.len(),
        scene.truth.counts,
        ply.display()
    );
    Ok(())
}

fn run_plan(a: PlanArgs, verbosity: Verbosity) -> Result<(), Failure> {
    use nozzle_grasp::batch::{self, Outputs};
    use nozzle_grasp::plan::PlanError;
    use rayon::prelude::*;
    use std::io::IsTerminal;
    let mut cfg = plan_config(&a.models)?;
    cfg.candidates.include_inferred = a.inferred;
    cfg.top = a.top.max(1);
    let inputs = batch::expand_inputs(&a.inputs)?;
    let many = inputs.len() > 1;
    let json_stdout = a.json.as_deref() == Some(Path::new("-"));
    // With several inputs, per-input outputs go into folders.
    let dir_for = |p: &Option<PathBuf>, flag: &str| -> Result<(), Failure> {
        if let Some(d) = p
            && many
        {
            std::fs::create_dir_all(d)
                .map_err(|e| input_failure(format!("{flag} {}: cannot create the folder: {e}", d.display())))?;
        }
        Ok(())
    };
    dir_for(&a.image, "--image")?;
    dir_for(&a.export_ply, "--export-ply")?;
    let json_dir = a.json.as_ref().filter(|p| many && (p.is_dir() || p.to_string_lossy().ends_with('/')));
    if let Some(d) = json_dir {
        std::fs::create_dir_all(d).map_err(|e| input_failure(format!("--json {}: {e}", d.display())))?;
    }
    let stem = |p: &Path| {
        let n = p.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
        n.trim_end_matches(".ply").trim_end_matches(".pcd").trim_end_matches(".png").to_string()
    };
    let outputs = |input: &Path| Outputs {
        image: a.image.as_ref().map(|p| if many { p.join(format!("{}.png", stem(input))) } else { p.clone() }),
        export_ply: a
            .export_ply
            .as_ref()
            .map(|p| if many { p.join(format!("{}.ply", stem(input))) } else { p.clone() }),
    };
    let bar = if many && verbosity != Verbosity::Quiet && std::io::stderr().is_terminal() {
        indicatif::ProgressBar::new(inputs.len() as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let pretty = !many || json_dir.is_some();
    let outcomes: Vec<batch::Outcome> = inputs
        .par_iter()
        .map(|p| {
            let o = batch::run_one(p, a.intrinsics.as_deref(), &cfg, &outputs(p), pretty);
            bar.inc(1);
            o
        })
        .collect();
    bar.finish_and_clear();
    // Machine output.
    if let Some(j) = &a.json {
        if let Some(d) = json_dir {
            for o in &outcomes {
                if let Some(text) = &o.json {
                    let path = d.join(format!("{}.json", stem(&o.input)));
                    std::fs::write(&path, format!("{text}\n"))
                        .map_err(|e| input_failure(format!("{}: cannot write the report: {e}", path.display())))?;
                }
            }
        } else {
            let text: String = outcomes.iter().filter_map(|o| o.json.as_ref()).map(|t| format!("{t}\n")).collect();
            if json_stdout {
                print!("{text}");
            } else {
                std::fs::write(j, text)
                    .map_err(|e| input_failure(format!("{}: cannot write the report: {e}", j.display())))?;
            }
        }
    }
    // Human output: stdout unless JSON goes there.
    let human = |t: &str| {
        if verbosity == Verbosity::Quiet {
        } else if json_stdout {
            eprint!("{t}");
        } else {
            print!("{t}");
        }
    };
    let code_of = |f: &batch::Failure| match f {
        batch::Failure::Input(_) => EXIT_INPUT,
        batch::Failure::Plan(PlanError::NoGrasp { .. }) => EXIT_NO_GRASP,
        batch::Failure::Plan(_) => EXIT_NO_RIM,
    };
    if !many {
        let o = &outcomes[0];
        return match &o.result {
            Ok(p) => {
                human(&nozzle_grasp::report::summary(p, &o.input.display().to_string()));
                Ok(())
            }
            Err(f) => Err(Failure { message: format!("{}: {f}", o.input.display()), code: code_of(f) }),
        };
    }
    let mut worst: Option<u8> = None;
    let mut reasons: std::collections::BTreeMap<String, usize> = Default::default();
    let mut ok = 0;
    for o in &outcomes {
        match &o.result {
            Ok(p) => {
                ok += 1;
                if verbosity == Verbosity::Verbose {
                    human(&nozzle_grasp::report::summary(p, &o.input.display().to_string()));
                } else if let Some(g) = p.grasps.first() {
                    human(&format!(
                        "{}: grasp, λ_min {:.3e} s⁻² ({}), ψ {:+.0}°, rim {:.0}° seen, {:.0} ms\n",
                        o.input.display(),
                        g.stability.lambda_min,
                        g.stability.class,
                        g.psi.to_degrees(),
                        p.rim.arc_coverage_deg,
                        p.timing_ms.total
                    ));
                }
            }
            Err(f) => {
                let code = code_of(f);
                // Priority: bad input, then no rim, then no grasp.
                let rank = |c: u8| match c {
                    EXIT_INPUT => 0,
                    EXIT_NO_RIM => 1,
                    _ => 2,
                };
                worst = Some(worst.map_or(code, |w| if rank(code) < rank(w) { code } else { w }));
                let kind = match f {
                    batch::Failure::Input(_) => "bad input".to_string(),
                    batch::Failure::Plan(PlanError::NoGrasp { .. }) => "no valid grasp".to_string(),
                    batch::Failure::Plan(PlanError::OtherTarget { likely, .. }) => {
                        format!("no rim (another target's: {}?)", likely.target)
                    }
                    batch::Failure::Plan(e) => {
                        format!("no rim ({})", e.no_rim().map_or("unknown", nozzle_grasp::segment::NoRim::kind))
                    }
                };
                *reasons.entry(kind).or_default() += 1;
                eprintln!("error: {}: {f}", o.input.display());
            }
        }
    }
    let mut line = format!("{} inputs: {ok} with a grasp", outcomes.len());
    for (k, v) in &reasons {
        line += &format!(", {v} {k}");
    }
    human(&format!("{line}\n"));
    match worst {
        None => Ok(()),
        Some(code) => Err(Failure { message: String::new(), code }),
    }
}

#[cfg(feature = "realsense")]
fn run_live(a: LiveArgs, verbosity: Verbosity) -> Result<(), Failure> {
    use nozzle_grasp::live::{self, GraspTracker, Source, SourceOptions};
    use std::io::Write;
    let cfg = plan_config(&a.models)?;
    let resolution = a
        .resolution
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
        .ok_or_else(|| input_failure(format!("--resolution: expected WxH, got '{}'", a.resolution)))?;
    let opts = SourceOptions { bag: a.bag.clone(), serial: a.serial.clone(), resolution, fps: a.fps };
    live::install_interrupt_handler();
    let mut source = Source::open(&opts).map_err(|e| input_failure(e.to_string()))?;
    let name = a.bag.as_ref().map_or_else(|| "live".to_string(), |b| b.display().to_string());
    let mut out: Option<Box<dyn Write>> = match &a.json_lines {
        Some(p) if p.as_os_str() == "-" => Some(Box::new(std::io::stdout().lock())),
        Some(p) => Some(Box::new(std::io::BufWriter::new(
            std::fs::File::create(p).map_err(|e| input_failure(format!("{}: {e}", p.display())))?,
        ))),
        None => None,
    };
    let to_stdout = a.json_lines.as_deref() == Some(Path::new("-"));
    let mut tracker = GraspTracker::default();
    let (mut seen, mut processed, mut with_grasp) = (0usize, 0usize, 0usize);
    let mut times = Vec::new();
    loop {
        if a.frames.is_some_and(|n| processed >= n) {
            break;
        }
        let frame = match source.next_frame() {
            Ok(Some(f)) => f,
            Ok(None) => break,
            Err(e) => return Err(input_failure(format!("{name}: {e}"))),
        };
        seen += 1;
        if (seen - 1) % a.every.max(1) != 0 {
            continue;
        }
        processed += 1;
        let result = nozzle_grasp::plan::plan(&frame.cloud, &cfg);
        let tracked = result.as_ref().ok().and_then(|p| tracker.update(&p.grasps));
        if let Ok(p) = &result {
            with_grasp += 1;
            times.push(p.timing_ms.total);
        }
        let v = live::frame_json(
            &name,
            &frame,
            source.dropped,
            result.as_ref(),
            tracked,
            &cfg.target.name,
            &cfg.gripper.name,
        );
        if let Some(w) = out.as_mut() {
            let line = serde_json::to_string(&v).expect("serialisable");
            if writeln!(w, "{line}").and_then(|_| w.flush()).is_err() {
                break;
            }
        }
        if verbosity != Verbosity::Quiet {
            let msg = match (&result, tracked) {
                (Ok(p), Some((k, changed))) => {
                    let g = &p.grasps[k];
                    format!(
                        "frame {}: grasp #{} {}, TCP [{:.1}, {:.1}, {:.1}] mm, ψ {:+.0}°, λ_min {:.3e}, {:.0} ms",
                        frame.number,
                        k + 1,
                        if changed { "(new)" } else { "(held)" },
                        g.pose.position[0] * 1e3,
                        g.pose.position[1] * 1e3,
                        g.pose.position[2] * 1e3,
                        g.psi.to_degrees(),
                        g.stability.lambda_min,
                        p.timing_ms.total
                    )
                }
                (Ok(_), None) => format!("frame {}: no grasp", frame.number),
                (Err(e), _) => format!("frame {}: {e}", frame.number),
            };
            if to_stdout { eprintln!("{msg}") } else { println!("{msg}") }
        }
    }
    times.sort_by(f64::total_cmp);
    let q = |f: f64| times.get(((times.len().max(1) - 1) as f64 * f).round() as usize).copied().unwrap_or(f64::NAN);
    let summary = format!(
        "{name}: {processed} frames processed ({seen} received, {} dropped), grasp on {with_grasp}; plan time median {:.1} ms, p95 {:.1} ms{}",
        source.dropped,
        q(0.5),
        q(0.95),
        if live::INTERRUPTED.load(std::sync::atomic::Ordering::SeqCst) { "; interrupted" } else { "" }
    );
    if verbosity != Verbosity::Quiet {
        eprintln!("{summary}");
    }
    Ok(())
}

fn plan_config(m: &ModelArgs) -> Result<nozzle_grasp::plan::PlanConfig, Failure> {
    use nozzle_grasp::gripper::Gripper;
    use nozzle_grasp::plan::{PlanConfig, TargetChoice};
    let given = m.setup.as_deref().map(Setup::load).transpose()?;
    let base = given.clone().unwrap_or_else(Setup::default_setup);
    let builtins = || models::TARGETS.iter().map(|(n, _)| models::target(n)).collect::<Result<Vec<_>, _>>();
    let auto = m.target.iter().any(|t| t.eq_ignore_ascii_case("auto"));
    let listed: Vec<_> = m
        .target
        .iter()
        .filter(|t| !t.eq_ignore_ascii_case("auto"))
        .map(|t| models::target(t))
        .collect::<Result<_, _>>()?;
    let (choice, target, known) = match (auto, listed.len()) {
        // No target: the setup's when one is given, else auto among the built-ins.
        (false, 0) if given.is_some() => (TargetChoice::Given, models::target(&base.target)?, builtins()?),
        (false, 1) => (TargetChoice::Given, listed[0].clone(), builtins()?),
        (false, n) if n > 1 => (TargetChoice::Auto, listed[0].clone(), listed),
        _ => {
            let mut known = listed;
            known.extend(builtins()?);
            (TargetChoice::Auto, models::target(&base.target)?, known)
        }
    };
    let gripper = Gripper::load(m.gripper.as_deref().unwrap_or(&base.gripper))?;
    let mut cfg = PlanConfig::new(target, gripper);
    cfg.target_choice = choice;
    cfg.known_targets = known;
    cfg.candidates.psi_range = base.psi_range;
    cfg.collision.pregrasp_offset = base.pregrasp_offset;
    if let Some(s) = given {
        cfg = cfg.with_setup(s);
    }
    if let Some(r) = &m.psi_range_deg {
        if !(r[0] <= r[1] && r.iter().all(|x| x.abs() <= 90.0)) {
            return Err(input_failure("--psi-range-deg: expected MIN MAX within [-90, 90]".into()));
        }
        cfg.candidates.psi_range = [r[0].to_radians(), r[1].to_radians()];
    }
    if let Some(c) = m.min_confidence {
        if !(0.0..=1.0).contains(&c) {
            return Err(input_failure(format!("--min-confidence must be in [0, 1], got {c}")));
        }
        cfg.min_confidence = c;
    }
    if let Some(f) = m.force {
        if !(f.is_finite() && f > 0.0) {
            return Err(input_failure(format!("--force must be positive (N), got {f}")));
        }
        cfg.force = Some(f);
    }
    Ok(cfg)
}

fn run_eval(a: EvalArgs) -> Result<(), Failure> {
    use nozzle_grasp::eval;
    use rayon::prelude::*;
    use std::io::IsTerminal;
    let scenes = eval::collect(&a.inputs)?;
    if scenes.is_empty() {
        return Err(input_failure("no *.truth.json scenes found".into()));
    }
    let bar = if !a.quiet && std::io::stderr().is_terminal() {
        indicatif::ProgressBar::new(scenes.len() as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let results: Vec<Result<eval::SceneResult, String>> = scenes
        .par_iter()
        .map(|s| {
            let r = eval::evaluate_scene(s, a.target.as_deref(), &a.gripper).map_err(|e| e.to_string());
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    let (ok, bad): (Vec<_>, Vec<_>) = results.into_iter().partition(|r| r.is_ok());
    let ok: Vec<eval::SceneResult> = ok.into_iter().filter_map(Result::ok).collect();
    let summary = eval::summarise(&ok);
    if a.json {
        let errors: Vec<String> = bad.into_iter().filter_map(Result::err).collect();
        let v = serde_json::json!({ "results": ok, "summary": summary, "errors": errors });
        println!("{}", serde_json::to_string_pretty(&v).expect("serialisable"));
    } else {
        println!(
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
        for r in &ok {
            let name = r
                .scene
                .file_name()
                .map(|n| n.to_string_lossy().replace(".truth.json", "").replace(".negative.json", " (neg)"))
                .unwrap_or_default();
            println!(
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
        for e in bad.iter().filter_map(|r| r.as_ref().err()) {
            println!("error: {e}");
        }
        println!(
            "\n{} scenes, rim found in {:.0} %; centre error median {:.2} mm (p95 {:.2}); axis {:.2}° ({:.2}); |radius| {:.2} % ({:.2})",
            summary.scenes,
            summary.found_rate * 100.0,
            summary.center_error_mm[0],
            summary.center_error_mm[1],
            summary.axis_error_deg[0],
            summary.axis_error_deg[1],
            summary.radius_error_pct[0],
            summary.radius_error_pct[1]
        );
        println!(
            "grasp on {:.0} % of the rims found; closing direction error median {:.2}° (p95 {:.2}); TCP to wall {:.2} mm ({:.2})",
            summary.grasp_rate * 100.0,
            summary.closing_error_deg[0],
            summary.closing_error_deg[1],
            summary.tcp_wall_mm[0],
            summary.tcp_wall_mm[1]
        );
        println!(
            "wall measured on {:.0} % of the rims found, |error| median {:.2} mm (p95 {:.2}); {} negative scenes: {} with a rim, {} with a grasp (false positives)",
            summary.wall_measured_rate * 100.0,
            summary.wall_error_mm[0],
            summary.wall_error_mm[1],
            summary.negatives,
            summary.false_rims,
            summary.false_positives
        );
    }
    Ok(())
}
