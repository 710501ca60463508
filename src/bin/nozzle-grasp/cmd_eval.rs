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
