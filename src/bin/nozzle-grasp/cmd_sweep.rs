//! `sweep`: the one-at-a-time sensitivity analysis of the nozzle pinch.

use super::*;

pub(crate) fn run_sweep(a: SweepArgs) -> Result<(), Failure> {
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
        "{}: one-at-a-time sweep around F_n {} N, fingertip {}, r {} m, psi {} deg",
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

pub(crate) fn write_csv_file(path: &Path, rows: &[SweepRow]) -> Result<(), Failure> {
    let mut f =
        std::fs::File::create(path).map_err(|e| input_failure(format!("{}: cannot write: {e}", path.display())))?;
    sweep::write_csv(rows, &mut f).map_err(|e| input_failure(format!("{}: cannot write: {e}", path.display())))
}
