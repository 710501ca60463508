//! Per-stage times of the planner on one file, warm (the median of N runs in one process), for finding where a
//! frame's time goes: `cargo run --release --example stage_times -- data/star24c-lab-depth.png star24c 30 [tracked]`.
//! `MALLOPT=1` sets the allocator as the binary does (freed memory kept for reuse: fewer page faults).

use nozzle_grasp::cloud::io;
use nozzle_grasp::gripper::Gripper;
use nozzle_grasp::plan::{PlanConfig, RimHint, plan, plan_from};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if std::env::var("MALLOPT").is_ok() {
        // SAFETY: allocator parameters only, before any thread starts.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, 512 << 20);
            libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
        }
    }
    let (file, target) = (args.get(1).ok_or("usage: stage_times FILE TARGET [RUNS]")?, args.get(2).ok_or("TARGET")?);
    let runs: usize = args.get(3).map_or(Ok(30), |s| s.parse())?;
    // A fourth argument "tracked": each run seeded with the first run's rim (plan_from), as the live loop is.
    let tracked = args.get(4).is_some_and(|s| s == "tracked");
    let cloud = io::read(std::path::Path::new(file), None)?;
    let cfg = PlanConfig::new(nozzle_grasp::models::target(target)?, Gripper::load("robotiq-2f85")?);
    let hint = tracked.then(|| plan(&cloud, &cfg).map(|p| RimHint::of(&p))).transpose()?;
    let mut rows = Vec::new();
    for _ in 0..runs {
        let p = plan_from(&cloud, &cfg, hint.as_ref())?;
        let t = p.timing_ms;
        rows.push([t.filter, t.segment, t.candidates, t.score, t.select, t.geometry, t.total]);
    }
    // The organized path's first step on its own: depth-edge points of the whole image.
    let mut edges = Vec::new();
    for _ in 0..runs {
        let t = std::time::Instant::now();
        std::hint::black_box(nozzle_grasp::segment::edge_points(&cloud));
        edges.push(t.elapsed().as_secs_f64() * 1e3);
    }
    edges.sort_by(f64::total_cmp);
    println!("{:>10}: median {:6.2} ms  (min {:6.2}, max {:6.2})", "edges", edges[runs / 2], edges[0], edges[runs - 1]);
    let names = ["filter", "segment", "candidates", "score", "select", "geometry", "total"];
    for (k, name) in names.iter().enumerate() {
        let mut v: Vec<f64> = rows.iter().map(|r| r[k]).collect();
        v.sort_by(f64::total_cmp);
        println!("{name:>10}: median {:6.2} ms  (min {:6.2}, max {:6.2})", v[v.len() / 2], v[0], v[v.len() - 1]);
    }
    Ok(())
}
