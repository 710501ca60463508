//! `eval`: the planner against synthetic ground truth.

use super::*;

pub(crate) fn run_eval(a: EvalArgs) -> Result<(), Failure> {
    use nozzle_grasp::eval;
    use rayon::prelude::*;
    use std::io::IsTerminal;
    let scenes = eval::collect(&a.inputs)?;
    if scenes.is_empty() {
        return Err(input_failure("no *.truth.json scenes found".into()));
    }
    let scenes = nozzle_grasp::batch::shard(scenes, a.shard.unwrap_or_default());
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
    if a.json_lines {
        // One line per scene, errors as {"scene", "error"}: shards' lines concatenate into one run's.
        for r in &results {
            let v = match r {
                Ok(r) => serde_json::to_value(r).expect("serialisable"),
                Err(e) => serde_json::json!({ "error": e }),
            };
            println!("{}", serde_json::to_string(&v).expect("serialisable"));
        }
        return Ok(());
    }
    let (ok, bad): (Vec<_>, Vec<_>) = results.into_iter().partition(|r| r.is_ok());
    let ok: Vec<eval::SceneResult> = ok.into_iter().filter_map(Result::ok).collect();
    let summary = eval::summarise(&ok);
    if a.json {
        let errors: Vec<String> = bad.into_iter().filter_map(Result::err).collect();
        let v = serde_json::json!({ "results": ok, "summary": summary, "errors": errors });
        println!("{}", serde_json::to_string_pretty(&v).expect("serialisable"));
    } else {
        print!("{}", eval::table(&ok));
        for e in bad.iter().filter_map(|r| r.as_ref().err()) {
            println!("error: {e}");
        }
        print!("\n{summary}");
    }
    Ok(())
}
