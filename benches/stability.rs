//! The two-contact nozzle pinch scored end to end (build contacts → K_o → λ), single-threaded and as a rayon
//! batch of 100k candidates, and the solvers alone. Targets (issue 14, per core): all six λ ≥ 2.5 M pinches/s,
//! λ_min alone ≥ 5 M/s, positive definiteness ≥ 10 M/s; rayon batches ≥ 1.8× one thread on 2 cores.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nozzle_grasp::models;
use nozzle_grasp::score::{
    FingerShape, Fingertip, PinchParams, PinchScorer, ScoreOptions, StiffnessOverride, eig, evaluate_pinch,
};
use rayon::prelude::*;

fn nominal() -> PinchParams {
    let al = models::material("aluminium").unwrap();
    PinchParams {
        hoop_radius: 0.04,
        wall_thickness: 0.002,
        force: 180.0,
        psi: 0.0,
        finger: Fingertip {
            shape: FingerShape::Sphere { radius: 0.01 },
            material: al,
            stiffness: StiffnessOverride::default(),
        },
        wall_material: al,
    }
}

fn bench(c: &mut Criterion) {
    let target = models::target("star24c").unwrap();
    let scorer = PinchScorer::new(&target.mass).unwrap();
    let site = target.wall_site(0.01, 0.0);
    let at = scorer.at(&site).unwrap();
    let p = nominal();

    let mut g = c.benchmark_group("pinch_single");
    g.throughput(Throughput::Elements(1));
    g.bench_function("all_six_eigenvalues", |b| b.iter(|| at.eigenvalues(black_box(&p)).unwrap()));
    g.bench_function("lambda_min", |b| b.iter(|| at.lambda_min(black_box(&p)).unwrap()));
    g.bench_function("is_stable", |b| b.iter(|| at.is_stable(black_box(&p)).unwrap()));
    g.bench_function("stiffness_only", |b| b.iter(|| at.stiffness(black_box(&p)).unwrap()));
    g.bench_function("site_factorisation", |b| b.iter(|| scorer.at(black_box(&site)).unwrap()));
    g.bench_function("all_six_eigenvalues_new_site_each_call", |b| {
        b.iter(|| scorer.eigenvalues(black_box(&site), black_box(&p)).unwrap())
    });
    g.bench_function("full_report", |b| {
        b.iter(|| evaluate_pinch(&target.mass, black_box(&site), black_box(&p), &ScoreOptions::default()).unwrap())
    });
    g.finish();

    // The solver alone on this pinch's pencil: the reduction L⁻¹ K L⁻ᵀ, Householder, then the eigenvalues.
    let k = at.stiffness(&p).unwrap();
    let reduced = at.metric().reduce(&k).data.0;
    let (d, e) = eig::tridiagonalize(&reduced);
    let mut g = c.benchmark_group("eig6");
    g.throughput(Throughput::Elements(1));
    g.bench_function("reduce", |b| b.iter(|| at.metric().reduce(black_box(&k))));
    g.bench_function("tridiagonalize", |b| b.iter(|| eig::tridiagonalize(black_box(&reduced))));
    g.bench_function("ql_all_six", |b| b.iter(|| eig::tridiagonal_eigenvalues(black_box(d), black_box(e))));
    g.bench_function("rational_ql_all_six", |b| {
        b.iter(|| eig::tridiagonal_eigenvalues_rational(black_box(d), black_box(e)))
    });
    g.bench_function("laguerre_min", |b| b.iter(|| eig::tridiagonal_min_eigenvalue(black_box(d), black_box(e))));
    g.bench_function("cholesky", |b| b.iter(|| eig::is_positive_definite6(black_box(&reduced))));
    g.finish();

    // The 3×3 solver of the mirror split: a stiffness-like block (one stiff translation, two soft rotations: the
    // deflation) and a block with three well-separated eigenvalues (the closed form alone).
    let block = |w: [f64; 3]| -> eig::Mat<3> {
        let q = nalgebra::Matrix3::new(0.36, 0.48, -0.8, -0.8, 0.6, 0.0, 0.48, 0.64, 0.6);
        let m = q * nalgebra::Matrix3::from_diagonal(&w.into()) * q.transpose();
        std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
    };
    let (stiff, spread) = (block([0.55, 38.9, 9.5e6]), block([4.9, 2.1e6, 8.5e6]));
    let mut g = c.benchmark_group("eig3");
    g.throughput(Throughput::Elements(1));
    g.bench_function("stiff_block_deflation", |b| b.iter(|| eig::sym3_eigenvalues(black_box(&stiff))));
    g.bench_function("separated_closed_form", |b| b.iter(|| eig::sym3_eigenvalues(black_box(&spread))));
    g.bench_function("stiff_block_householder_ql", |b| b.iter(|| eig::sym_eigenvalues(black_box(&stiff))));
    // λ_min alone: Newton's first step from 0 (the harmonic sum), then its steps up to λ_min.
    g.bench_function("stiff_block_newton_min", |b| {
        b.iter(|| {
            let a = black_box(&stiff);
            eig::sym3_newton_step(a, 0.0).and_then(|h| eig::sym3_min_eigenvalue_from_harmonic(a, h))
        })
    });
    g.finish();

    // 100k candidates around the rim: 1000 sites (azimuth × depth) × 100 yaw angles.
    let sites: Vec<_> =
        (0..1000).map(|i| target.wall_site(0.002 + 0.03 * (i % 10) as f64 / 10.0, i as f64 * 0.00628)).collect();
    let params: Vec<PinchParams> =
        (0..100).map(|j| PinchParams { psi: (-30.0 + 0.6 * j as f64).to_radians(), ..nominal() }).collect();
    let n = sites.len() * params.len();
    let mut g = c.benchmark_group("pinch_batch_100k");
    g.throughput(Throughput::Elements(n as u64));
    g.sample_size(20);
    g.bench_function("all_six_eigenvalues_rayon", |b| {
        b.iter(|| {
            sites
                .par_iter()
                .map(|s| {
                    let at = scorer.at(s).unwrap();
                    params.iter().map(|p| at.eigenvalues(p).unwrap()[0]).fold(f64::INFINITY, f64::min)
                })
                .reduce(|| f64::INFINITY, f64::min)
        })
    });
    g.bench_function("lambda_min_rayon", |b| {
        b.iter(|| {
            sites
                .par_iter()
                .map(|s| {
                    let at = scorer.at(s).unwrap();
                    params.iter().map(|p| at.lambda_min(p).unwrap()).fold(f64::INFINITY, f64::min)
                })
                .reduce(|| f64::INFINITY, f64::min)
        })
    });
    g.bench_function("is_stable_rayon", |b| {
        b.iter(|| {
            sites
                .par_iter()
                .map(|s| {
                    let at = scorer.at(s).unwrap();
                    params.iter().filter(|p| at.is_stable(p).unwrap()).count()
                })
                .sum::<usize>()
        })
    });
    g.finish();
}

/// The pull resistance of one pinch (an 11-variable cone program per grasp; Clarabel), for a Hertz-patch pinch and
/// a line-contact (flat pad) pinch with the COM 1.2 m behind the rim.
fn pull(c: &mut Criterion) {
    use nozzle_grasp::score::pull::{ContactPatch, PullContact, PullLoad, pull_resistance};
    let pinch = |patch| {
        [
            PullContact { position: [0.188, 0.0, -0.03], normal: [-1.0, 0.0, 0.0], mu: 1.6, patch },
            PullContact { position: [0.19, 0.0, -0.03], normal: [1.0, 0.0, 0.0], mu: 1.6, patch },
        ]
    };
    let load = PullLoad { mass_kg: 200.0, com: [0.0, 0.0, -1.2], direction: [0.0, 0.0, 1.0], grip_force_n: 150.0 };
    let mut g = c.benchmark_group("pull resistance");
    g.throughput(Throughput::Elements(1));
    for (name, patch) in [
        ("hertz patch", ContactPatch::Hertz { radius_m: 0.001 }),
        ("line", ContactPatch::Line { length_m: 0.03, direction: [0.0, 0.0, 1.0] }),
    ] {
        let contacts = pinch(patch);
        g.bench_function(name, |b| b.iter(|| pull_resistance(std::hint::black_box(&contacts), &load).unwrap()));
    }
    g.finish();
}

criterion_group!(benches, bench, pull);
criterion_main!(benches);
