//! `plan`: the planner over one or many inputs, and the model flags shared with `live`.

use super::*;

pub(crate) fn run_plan(a: PlanArgs, verbosity: Verbosity) -> Result<(), Failure> {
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

pub(crate) fn plan_config(m: &ModelArgs) -> Result<nozzle_grasp::plan::PlanConfig, Failure> {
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
