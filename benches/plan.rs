//! The planner end to end (issue 6 targets, 2 cores): `plan` on an 848×480 synthetic D435 frame of a STAR-24C at
//! 0.75 m in front of a lab wall and floor (the shipped `data/star24c-lab` scene): ≤ 100 ms including reading for
//! the unorganized ~400k-point PLY, ≤ 33 ms for the organized frame (the live path, 30 fps). Also one collision
//! check, the planner's inner loop.

use criterion::{Criterion, criterion_group, criterion_main};
use nozzle_grasp::cloud::{PointCloud, io};
use nozzle_grasp::gripper::Gripper;
use nozzle_grasp::plan::{PlanConfig, plan};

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
