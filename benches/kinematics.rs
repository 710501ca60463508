//! UR5 closed-form IK (all solutions, with FK residual and manipulability per solution) and the bare solve.
//! Target (issue 5): ≥ 1 M solves/s per core.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nozzle_grasp::kinematics::Robot;

fn bench(c: &mut Criterion) {
    let robot = Robot::load("ur5").unwrap();
    let poses: Vec<_> = (0..64)
        .map(|i| {
            let f = i as f64 * 0.1;
            robot.fk(&[0.3 + f, -1.2 + 0.3 * f.sin(), 1.1 - 0.2 * f.cos(), -0.7 + f, 1.2 + 0.1 * f, 0.4 - f])
        })
        .collect();
    let mut g = c.benchmark_group("ur5_ik");
    g.throughput(Throughput::Elements(poses.len() as u64));
    g.bench_function("all_solutions_with_residual_and_manipulability", |b| {
        b.iter(|| poses.iter().map(|t| robot.ik(black_box(t), &[0.0; 6]).map(|s| s.len()).unwrap_or(0)).sum::<usize>())
    });
    g.bench_function("bare_solve_all_solutions", |b| {
        b.iter(|| {
            poses.iter().map(|t| robot.ik_joints(black_box(t), &[0.0; 6]).map(|s| s.len()).unwrap_or(0)).sum::<usize>()
        })
    });
    g.finish();
    let mut g = c.benchmark_group("ur5_fk");
    g.throughput(Throughput::Elements(1));
    g.bench_function("fk", |b| b.iter(|| robot.fk(black_box(&[0.3, -1.2, 1.1, -0.7, 1.2, 0.4]))));
    g.bench_function("jacobian_manipulability", |b| {
        b.iter(|| robot.manipulability(black_box(&[0.3, -1.2, 1.1, -0.7, 1.2, 0.4])))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
