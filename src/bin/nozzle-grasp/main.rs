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

mod args;
mod cmd_eval;
mod cmd_features;
mod cmd_ik;
mod cmd_live;
mod cmd_plan;
mod cmd_score;
mod cmd_simulate;
mod cmd_sweep;
mod cmd_synth;
mod exit;
mod live_device;

use args::*;
use cmd_eval::*;
use cmd_features::*;
use cmd_ik::*;
use cmd_live::*;
use cmd_plan::*;
use cmd_score::*;
use cmd_simulate::*;
use cmd_sweep::*;
use cmd_synth::*;
use exit::*;
use live_device::*;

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
    /// Simulate the paper's 0.3 m pull on a planned grasp (rapier3d): slips per finger, hold (exit 0) or slip (6).
    Simulate(SimulateArgs),
    /// Inverse kinematics of a UR arm: every closed-form solution of a pose.
    Ik(IkArgs),
    /// Normals and signed principal curvatures (1/m) of a point cloud, written as a PLY for CloudCompare.
    Features(FeaturesArgs),
    /// A synthetic D435 depth frame of a nozzle, with ground truth.
    Synth(SynthArgs),
    /// Live grasp planning, frame by frame with tracking: a recording (--replay), or a RealSense D435 or its .bag
    /// through librealsense (feature realsense). One JSON line per processed frame.
    Live(LiveArgs),
    /// Accuracy of the planner (rim and top grasp) against synthetic ground truth (folders or *.truth.json files).
    Eval(EvalArgs),
}

fn main() -> ExitCode {
    // Piping into `head` closes stdout early: exit quietly as Unix tools do rather than panic in println!.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // Per-frame buffers of a few hundred KB each: glibc serves those with fresh mmap pages by default, and the page
    // faults cost ~8 % of a frame (11.8k faults in 30 frames; 3.2k with these). Keep freed memory for reuse instead.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets allocator parameters; called before any thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 512 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
    }
    let cli = Cli::parse();
    let verbosity = match (cli.quiet, cli.verbose) {
        (true, _) => Verbosity::Quiet,
        (false, true) => Verbosity::Verbose,
        (false, false) => Verbosity::Normal,
    };
    let result = match cli.command {
        Command::Plan(a) => run_plan(a, verbosity),
        Command::Live(a) => run_live(a, verbosity),
        Command::Score(a) => run_score(a),
        Command::Sweep(a) => run_sweep(a),
        Command::Simulate(a) => run_simulate(a),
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
pub(crate) enum Verbosity {
    Quiet,
    Normal,
    Verbose,
}
