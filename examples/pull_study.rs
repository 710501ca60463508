//! Does the score predict the pull? Plans the three targets' samples with each fingertip (8, 10, 12 mm PLA
//! spheres and the flat pads) at two grip forces, simulates the paper's three pull profiles on each plan's top
//! grasps (`nozzle_grasp::sim`), and prints the README's table: what held, the slips, and how λ_min and a_max rank
//! the grasps against the simulated slip.
//!
//! `cargo run --release --example pull_study` (a few minutes on 2 cores).

use nozzle_grasp::plan::{ModelChoice, PlanConfig, plan};
use nozzle_grasp::score::pull::PullProfile;
use nozzle_grasp::sim::{self, SimOptions};

struct Row {
    target: String,
    exit_radius_mm: f64,
    tip: &'static str,
    force: f64,
    lambda_min: f64,
    a_max: f64,
    held: [bool; 3],
    slip_mm: [f64; 3],
    tilt_deg: [f64; 3],
}

/// Spearman's rank correlation of two samples (ties get their mean rank).
fn spearman(a: &[f64], b: &[f64]) -> f64 {
    let rank = |x: &[f64]| {
        let mut idx: Vec<usize> = (0..x.len()).collect();
        idx.sort_by(|&i, &j| x[i].total_cmp(&x[j]));
        let mut r = vec![0.0; x.len()];
        let mut i = 0;
        while i < idx.len() {
            let mut j = i;
            while j + 1 < idx.len() && x[idx[j + 1]] == x[idx[i]] {
                j += 1;
            }
            for k in i..=j {
                r[idx[k]] = (i + j) as f64 / 2.0;
            }
            i = j + 1;
        }
        r
    };
    let (ra, rb) = (rank(a), rank(b));
    let n = a.len() as f64;
    let (ma, mb) = (ra.iter().sum::<f64>() / n, rb.iter().sum::<f64>() / n);
    let cov: f64 = ra.iter().zip(&rb).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = ra.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = rb.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

fn main() {
    let samples = [
        ("star13b", "data/star13b-closeup.ply"),
        ("star24c", "data/star24c-lab-depth.png"),
        ("star48b", "data/star48b-closeup-depth.png"),
    ];
    let tips = [
        ("8 mm", "robotiq-2f85-sphere8"),
        ("10 mm", "robotiq-2f85-sphere10"),
        ("12 mm", "robotiq-2f85-sphere12"),
        ("pads", "robotiq-2f85"),
    ];
    let profiles = [PullProfile::Slow, PullProfile::Moderate, PullProfile::Fast];
    let opts = SimOptions::default();
    let mut rows = Vec::new();
    for (key, file) in samples {
        let cloud = nozzle_grasp::read_cloud(std::path::Path::new(file), None).expect("sample");
        for (tip, gripper) in tips {
            for force in [100.0, 150.0] {
                let choice = ModelChoice {
                    targets: vec![key.into()],
                    gripper: Some(gripper.into()),
                    force_n: Some(force),
                    ..Default::default()
                };
                let mut cfg = PlanConfig::resolve(&choice).expect("models");
                cfg.top = 3;
                let Ok(p) = plan(&cloud, &cfg) else {
                    eprintln!("{key} {tip} {force} N: no grasp");
                    continue;
                };
                for g in &p.grasps {
                    let grasp = sim::scene_of_plan(&p, &cfg, file, g.rank).expect("scene");
                    let runs = sim::simulate_profiles(&grasp, &profiles, &opts).expect("simulation");
                    let pick = |f: &dyn Fn(&sim::PullRun) -> f64| [0, 1, 2].map(|k| f(&runs[k].run));
                    rows.push(Row {
                        target: cfg.target.name.clone(),
                        exit_radius_mm: p.rim.radius * 1e3,
                        tip,
                        force,
                        lambda_min: g.stability.lambda_min,
                        a_max: g.pull.as_ref().map_or(f64::NAN, |x| x.resistance.a_max_m_s2),
                        held: [0, 1, 2].map(|k| runs[k].run.held),
                        slip_mm: pick(&|r| r.d_max_m[0].max(r.d_max_m[1]) * 1e3),
                        tilt_deg: pick(&|r| r.tilt_max_rad.to_degrees()),
                    });
                    eprintln!("{key} {tip} {force} N grasp {}: done", g.rank);
                }
            }
        }
    }
    println!(
        "| target (exit r) | tip | F (N) | grasps | λ_min (s⁻²) | a_max (m/s²) | held slow / moderate / fast | max slip (mm) slow / mod / fast | max tilt (°) slow / mod / fast |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let mut groups: Vec<(String, &str, f64)> = Vec::new();
    for r in &rows {
        if !groups.iter().any(|g| g.0 == r.target && g.1 == r.tip && g.2 == r.force) {
            groups.push((r.target.clone(), r.tip, r.force));
        }
    }
    for (t, tip, f) in &groups {
        let g: Vec<&Row> = rows.iter().filter(|r| &r.target == t && r.tip == *tip && r.force == *f).collect();
        let range = |x: &dyn Fn(&Row) -> f64| {
            let v: Vec<f64> = g.iter().map(|r| x(r)).collect();
            let (lo, hi) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, x| (a.0.min(*x), a.1.max(*x)));
            if (hi - lo).abs() <= 1e-3 * hi.abs() { format!("{lo:.3}") } else { format!("{lo:.3}–{hi:.3}") }
        };
        let per = |k: usize, x: &dyn Fn(&Row, usize) -> f64| {
            let m = g.iter().map(|r| x(r, k)).fold(0.0f64, f64::max);
            format!("{m:.2}")
        };
        let held =
            (0..3).map(|k| format!("{}/{}", g.iter().filter(|r| r.held[k]).count(), g.len())).collect::<Vec<_>>();
        println!(
            "| {t} ({:.0} mm) | {tip} | {f:.0} | {} | {} | {} | {} | {} | {} |",
            g[0].exit_radius_mm,
            g.len(),
            range(&|r| r.lambda_min),
            range(&|r| r.a_max),
            held.join(" / "),
            (0..3).map(|k| per(k, &|r, k| r.slip_mm[k])).collect::<Vec<_>>().join(" / "),
            (0..3).map(|k| per(k, &|r, k| r.tilt_deg[k])).collect::<Vec<_>>().join(" / "),
        );
    }
    println!();
    let names = ["slow", "moderate", "fast"];
    for (k, name) in names.iter().enumerate() {
        let held = rows.iter().filter(|r| r.held[k]).count();
        let slip: Vec<f64> = rows.iter().map(|r| r.slip_mm[k]).collect();
        let tilt: Vec<f64> = rows.iter().map(|r| r.tilt_deg[k]).collect();
        let lam: Vec<f64> = rows.iter().map(|r| r.lambda_min).collect();
        let amax: Vec<f64> = rows.iter().map(|r| r.a_max).collect();
        println!(
            "{}: {held}/{} held; Spearman ρ vs max slip: λ_min {:+.2}, a_max {:+.2}; vs max tilt: λ_min {:+.2}, a_max {:+.2}",
            name,
            rows.len(),
            spearman(&lam, &slip),
            spearman(&amax, &slip),
            spearman(&lam, &tilt),
            spearman(&amax, &tilt)
        );
    }
    let mean = |f: &dyn Fn(&Row) -> bool, k: usize| {
        let g: Vec<&Row> = rows.iter().filter(|r| f(r)).collect();
        let slip = g.iter().map(|r| r.slip_mm[k]).sum::<f64>() / g.len().max(1) as f64;
        let tilt = g.iter().map(|r| r.tilt_deg[k]).sum::<f64>() / g.len().max(1) as f64;
        format!("slip {slip:.3} mm, tilt {tilt:.3}°")
    };
    for (k, name) in names.iter().enumerate() {
        println!(
            "{} by tip: 8 mm {}; 10 mm {}; 12 mm {}; pads {}",
            name,
            mean(&|r| r.tip == "8 mm", k),
            mean(&|r| r.tip == "10 mm", k),
            mean(&|r| r.tip == "12 mm", k),
            mean(&|r| r.tip == "pads", k)
        );
        println!(
            "{} by force: 100 N {}; 150 N {}",
            name,
            mean(&|r| r.force == 100.0, k),
            mean(&|r| r.force == 150.0, k)
        );
        println!(
            "{} by target (spheres): STAR-13B {}; STAR-24C {}; STAR-48B {}",
            name,
            mean(&|r| r.target.starts_with("STAR-13B") && r.tip != "pads", k),
            mean(&|r| r.target.starts_with("STAR-24C") && r.tip != "pads", k),
            mean(&|r| r.target.starts_with("STAR-48B") && r.tip != "pads", k)
        );
    }
}
