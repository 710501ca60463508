//! Plans one file N times in one process and prints nothing, for counting the instructions of a plan under
//! valgrind (`scripts/count-instructions.sh`): on a shared VM wall time varies by ±20 % or more from minute to
//! minute, an instruction count by less than 0.1 %.
//! `cargo run --release --example plan_loop -- data/star24c-lab-depth.png star24c 6 [tracked]`; "tracked": each
//! run seeded with a first plan's rim ([`plan_from`] with [`RimHint::of`]), as the live loop's frames are.

use nozzle_grasp::cloud::io;
use nozzle_grasp::gripper::Gripper;
use nozzle_grasp::plan::{PlanConfig, RimHint, plan, plan_from};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: plan_loop FILE TARGET RUNS [tracked]";
    let (file, target) = (args.get(1).ok_or(usage)?, args.get(2).ok_or(usage)?);
    let runs: usize = args.get(3).ok_or(usage)?.parse()?;
    let tracked = args.get(4).is_some_and(|s| s == "tracked");
    let cloud = io::read(std::path::Path::new(file), None)?;
    let cfg = PlanConfig::new(nozzle_grasp::models::target(target)?, Gripper::load("robotiq-2f85")?);
    let hint = tracked.then(|| plan(&cloud, &cfg).map(|p| RimHint::of(&p))).transpose()?;
    for _ in 0..runs {
        std::hint::black_box(plan_from(&cloud, &cfg, hint.as_ref())?);
    }
    Ok(())
}
