//! Plan a grasp on one file, choosing the target from the frame, as an embedding planner would:
//! `cargo run --release --example plan_file -- [FILE]` (default: the shipped STAR-13B close-up).
use nozzle_grasp::{Gripper, PlanConfig, PlanError, TargetChoice, models, plan, read_cloud};

fn main() {
    let path = std::env::args().nth(1).unwrap_or_else(|| "data/star13b-closeup-depth.png".into());
    let cloud = match read_cloud(std::path::Path::new(&path), None) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    let known: Vec<_> = models::TARGETS.iter().map(|(n, _)| models::target(n).expect("shipped target")).collect();
    let mut cfg = PlanConfig::new(known[0].clone(), Gripper::load("robotiq-2f85").expect("shipped gripper"));
    cfg.known_targets = known;
    cfg.target_choice = TargetChoice::Auto;
    match plan(&cloud, &cfg) {
        Ok(p) => {
            let g = &p.grasps[0];
            println!(
                "{path}: {} rim r = {:.1} mm (confidence {:.2}); top grasp at {:?} m, q_xyzw {:?}, λ_min {:.3e} s⁻²",
                p.target_selection.chosen,
                p.rim.radius * 1e3,
                p.rim.confidence,
                g.pose.position,
                g.pose.orientation_xyzw,
                g.stability.lambda_min
            );
        }
        Err(e @ (PlanError::NoRim(_) | PlanError::NoKnownRim { .. } | PlanError::OtherTarget { .. })) => {
            println!("{path}: no rim: {e}");
            std::process::exit(4);
        }
        Err(e) => {
            println!("{path}: {e}");
            std::process::exit(5);
        }
    }
}
