//! `plan`: the planner over one or many inputs, and the model flags shared with `live`.

use super::*;

pub(crate) fn run_plan(a: PlanArgs, verbosity: Verbosity) -> Result<(), Failure> {
    use nozzle_grasp::batch::{self, BatchSummary, Outputs};
    use nozzle_grasp::report;
    use std::io::IsTerminal;
    let mut cfg = plan_config(&a.models)?;
    cfg.candidates.include_inferred = a.inferred;
    cfg.top = a.top.max(1);
    let inputs = batch::shard(batch::expand_inputs(&a.inputs)?, a.shard.unwrap_or_default());
    // A recording is many inputs, one per frame.
    let many = inputs.len() != 1 || inputs.iter().any(|p| nozzle_grasp::cloud::recording::Format::of(p).is_some());
    let json_stdout = a.json.as_deref() == Some(Path::new("-"));
    let json_dir = a.json.as_deref().filter(|p| many && (p.is_dir() || p.to_string_lossy().ends_with('/')));
    // With several inputs, per-input outputs go into folders.
    let folders = [(a.image.as_deref(), "--image"), (a.export_ply.as_deref(), "--export-ply"), (json_dir, "--json")];
    batch::create_folders(&folders.map(|(d, f)| (d.filter(|_| many), f)))?;
    let bar = if many && verbosity != Verbosity::Quiet && std::io::stderr().is_terminal() {
        indicatif::ProgressBar::new(inputs.len() as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let pretty = !many || json_dir.is_some();
    let outputs = |stem: &str| Outputs::for_stem(a.image.as_deref(), a.export_ply.as_deref(), stem, many);
    let read = batch::ReadOptions { intrinsics: a.intrinsics.as_deref(), units: a.units };
    let outcomes = batch::run_all(&inputs, &read, &a.recording.selection(), &cfg, &outputs, pretty, &|| bar.inc(1));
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
    for o in &outcomes {
        let name = o.name();
        // A plan's summary lists its warnings; a failure's are printed here.
        for w in o.warnings.iter().filter(|_| verbosity != Verbosity::Quiet && o.result.is_err()) {
            eprintln!("warning: {name}: {w}");
        }
        match (&o.result, o.error_message()) {
            (Ok(p), _) if !many || verbosity == Verbosity::Verbose => human(&report::summary(p, &name)),
            (Ok(p), _) => human(&report::one_line(p, &name).unwrap_or_default()),
            (Err(f), Some(message)) if !many => return Err(Failure { message, code: exit_code(f.kind()) }),
            (Err(_), message) => eprintln!("error: {}", message.unwrap_or_default()),
        }
    }
    if !many {
        return Ok(());
    }
    let summary = BatchSummary::of(&outcomes);
    human(&format!("{summary}\n"));
    match summary.worst {
        None => Ok(()),
        Some(k) => Err(Failure { message: String::new(), code: exit_code(k) }),
    }
}

/// The exit code of a batch failure's kind.
fn exit_code(k: nozzle_grasp::batch::FailureKind) -> u8 {
    use nozzle_grasp::batch::FailureKind;
    match k {
        FailureKind::Input => EXIT_INPUT,
        FailureKind::NoRim => EXIT_NO_RIM,
        FailureKind::NoGrasp => EXIT_NO_GRASP,
    }
}
