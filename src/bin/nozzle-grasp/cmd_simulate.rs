//! `simulate`: the paper's pull experiment on a planned grasp, in rapier3d.

use super::*;

pub(crate) fn run_simulate(a: SimulateArgs) -> Result<(), Failure> {
    use nozzle_grasp::score::pull::PullProfile;
    use nozzle_grasp::sim;
    let grasp = sim::scene_from_report(&a.report, a.grasp, a.target.as_deref(), a.gripper.as_deref())?;
    let profiles = if a.profile.is_empty() {
        vec![PullProfile::Slow, PullProfile::Moderate, PullProfile::Fast]
    } else {
        a.profile
    };
    if !(a.dt > 0.0 && a.dt <= 0.01) {
        return Err(input_failure(format!("--dt {} s: expected (0, 0.01]", a.dt)));
    }
    let opts = sim::SimOptions { dt_s: a.dt, ..Default::default() };
    let runs = sim::simulate_profiles(&grasp, &profiles, &opts).map_err(|e| input_failure(e.to_string()))?;
    let write = |path: &Path, text: &str| {
        std::fs::write(path, text).map_err(|e| input_failure(format!("{}: {e}", path.display())))
    };
    if let Some(p) = &a.csv {
        write(p, &sim::csv(&runs))?;
    }
    if let Some(p) = &a.plot {
        nozzle_grasp::picture::pull_plot(&runs, p)?;
    }
    let s = &grasp.scene;
    let json = serde_json::json!({
        "report": a.report.display().to_string(),
        "grasp": grasp.rank,
        "target": grasp.target.name,
        "gripper": grasp.gripper.name,
        "tip": s.tip,
        "grip_force_n": s.grip_force_n,
        "mu": s.mu,
        "mass_kg": s.mass.mass,
        "a_max_m_s2": grasp.a_max_m_s2,
        "runs": runs,
    });
    match &a.json {
        Some(p) if p.as_os_str() == "-" => println!("{}", serde_json::to_string_pretty(&json).expect("serialisable")),
        Some(p) => write(p, &serde_json::to_string_pretty(&json).expect("serialisable"))?,
        None => {}
    }
    if a.json.as_deref() != Some(Path::new("-")) {
        println!(
            "{}: grasp #{} on {} with {} ({:.0} N, μ {}); the planner's a_max {}",
            a.report.display(),
            grasp.rank,
            grasp.target.name,
            grasp.gripper.name,
            s.grip_force_n,
            s.mu,
            grasp.a_max_m_s2.map_or("not in the report".into(), |x| format!("{x:.2} m/s²"))
        );
        for r in &runs {
            println!("  {}", r.line());
        }
    }
    if runs.iter().all(|r| r.run.held) { Ok(()) } else { Err(Failure { message: String::new(), code: EXIT_SLIPS }) }
}
