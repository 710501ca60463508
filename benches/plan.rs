//! The planner end to end (issue 6 targets, 2 cores): `plan` on an 848×480 synthetic D435 frame of a STAR-24C at
//! 0.75 m in front of a lab wall and floor (the shipped `data/star24c-lab` scene): ≤ 100 ms including reading for
//! the unorganized ~400k-point PLY, ≤ 33 ms for the organized frame (the live path, 30 fps; issue 14: ≤ 15 ms, and
//! ≤ 5 ms tracked: the rim from the last frame's, and its grasps checked again).

use criterion::{Criterion, criterion_group, criterion_main};
use nozzle_grasp::cloud::{PointCloud, io};
use nozzle_grasp::gripper::Gripper;
use nozzle_grasp::plan::{PlanConfig, RimHint, plan, plan_from};

fn config() -> PlanConfig {
    PlanConfig::new(nozzle_grasp::models::target("star24c").unwrap(), Gripper::load("robotiq-2f85").unwrap())
}

fn bench(c: &mut Criterion) {
    let organized = io::read(std::path::Path::new("data/star24c-lab-depth.png"), None).expect("sample scene");
    let dir = tempfile::tempdir().unwrap();
    let ply = dir.path().join("frame.ply");
    let loose = PointCloud::from_positions(
        organized.positions.iter().copied().filter(nozzle_grasp::cloud::is_finite).collect(),
    );
    io::write_ply(&ply, &loose, &[]).unwrap();
    let cfg = config();
    let mut g = c.benchmark_group("plan");
    g.sample_size(20);
    g.bench_function("organized 848x480 (in memory)", |b| b.iter(|| plan(&organized, &cfg).unwrap()));
    // Tracking (live): the rim searched for about the last frame's (here the same frame's) first, and on it the
    // last frame's grasps checked again (held), or every candidate searched (every 10th frame of a stream).
    let last = plan(&organized, &cfg).unwrap();
    let held = RimHint::of(&last);
    assert!(held.held.is_some());
    g.bench_function("organized 848x480, rim tracked", |b| {
        b.iter(|| plan_from(&organized, &cfg, Some(&held)).unwrap())
    });
    let rim_only = RimHint::of_rim(&last.target_selection.chosen, &last.rim);
    g.bench_function("organized 848x480, rim tracked, every candidate", |b| {
        b.iter(|| plan_from(&organized, &cfg, Some(&rim_only)).unwrap())
    });
    g.bench_function("unorganized PLY, read + plan", |b| {
        b.iter(|| {
            let cloud = io::read(&ply, None).unwrap();
            plan(&cloud, &cfg).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
