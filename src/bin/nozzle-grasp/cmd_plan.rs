//! `plan`: the planner over one or many inputs, and the model flags shared with `live`.

use super::*;

pub(crate) fn run_plan(a: PlanArgs, verbosity: Verbosity) -> Result<(), Failure> {
    use nozzle_grasp::batch::{self, BatchSummary, FailureKind, Outputs};
    use nozzle_grasp::report;
    use rayon::prelude::*;
    use std::io::IsTerminal;
    let mut cfg = plan_config(&a.models)?;
    cfg.candidates.include_inferred = a.inferred;
    cfg.top = a.top.max(1);
    cfg.profile = a.profile;
    let inputs = batch::shard(batch::expand_inputs(&a.inputs)?, a.shard.unwrap_or_default());
    let recording = |p: &PathBuf| nozzle_grasp::cloud::recording::Format::of(p).is_some();
    // A recording is many inputs, one per frame.
    let many = inputs.len() != 1 || inputs.iter().any(recording);
    let json_stdout = a.json.as_deref() == Some(Path::new("-"));
    let json_dir = a.json.as_deref().filter(|p| many && (p.is_dir() || p.to_string_lossy().ends_with('/')));
    // With several inputs, per-input outputs go into folders.
    for (d, flag) in [(a.image.as_deref(), "--image"), (a.export_ply.as_deref(), "--export-ply"), (json_dir, "--json")]
    {
        if let Some(d) = d.filter(|_| many) {
            std::fs::create_dir_all(d)
                .map_err(|e| input_failure(format!("{flag} {}: cannot create the folder: {e}", d.display())))?;
        }
    }
    let bar = if many && verbosity != Verbosity::Quiet && std::io::stderr().is_terminal() {
        indicatif::ProgressBar::new(inputs.len() as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let pretty = !many || json_dir.is_some();
    let outputs = |stem: &str| Outputs::for_stem(a.image.as_deref(), a.export_ply.as_deref(), stem, many);
    let sel = a.recording.selection();
    let read = batch::ReadOptions { intrinsics: a.intrinsics.as_deref(), units: a.units };
    let outcomes: Vec<batch::Outcome> = inputs
        .par_iter()
        .flat_map_iter(|p| {
            let o = match recording(p) {
                true => batch::run_recording(p, &sel, &cfg, &outputs, pretty),
                false => vec![batch::run_one(p, &read, &cfg, &outputs(&batch::stem(p)), pretty)],
            };
            bar.inc(1);
            o
        })
        .collect();
    bar.finish_and_clear();
    if let Some(j) = &a.json
        && let Some(text) = batch::write_reports(&outcomes, j, json_dir)?
    {
        print!("{text}");
    }
    // Human output: stdout unless JSON goes there.
    let human = |t: &str| match (verbosity, json_stdout) {
        (Verbosity::Quiet, _) => {}
        (_, true) => eprint!("{t}"),
        (_, false) => print!("{t}"),
    };
    let code_of = |k: FailureKind| match k {
        FailureKind::Input => EXIT_INPUT,
        FailureKind::NoRim => EXIT_NO_RIM,
        FailureKind::NoGrasp => EXIT_NO_GRASP,
    };
    for o in &outcomes {
        let name = o.name();
        // A plan's summary lists its warnings; a failure's are printed here.
        for w in o.warnings.iter().filter(|_| verbosity != Verbosity::Quiet && o.result.is_err()) {
            eprintln!("warning: {name}: {w}");
        }
        match &o.result {
            Ok(p) if !many || verbosity == Verbosity::Verbose => human(&report::summary(p, &name)),
            Ok(p) => human(&report::one_line(p, &name).unwrap_or_default()),
            // A read failure names its file already.
            Err(f @ batch::Failure::Input(_)) if !many => {
                return Err(Failure { message: f.to_string(), code: EXIT_INPUT });
            }
            Err(f) if !many => return Err(Failure { message: format!("{name}: {f}"), code: code_of(f.kind()) }),
            Err(f @ batch::Failure::Input(_)) => eprintln!("error: {f}"),
            Err(f) => eprintln!("error: {name}: {f}"),
        }
    }
    if !many {
        return Ok(());
    }
    let summary = BatchSummary::of(&outcomes);
    human(&format!("{summary}\n"));
    match summary.worst {
        None => Ok(()),
        Some(k) => Err(Failure { message: String::new(), code: code_of(k) }),
    }
}
