//! A simulated pull (`nozzle_grasp::sim`): one 0.3 m pull of the moderate profile (7.6 s of simulated time at
//! 2 ms steps, 3,900 steps) on the top grasp of two samples: STAR-24C with the flat-pad 2F-85 (the wall as 5 mm
//! facets) and STAR-13B with 10 mm spheres (1 mm facets). Each iteration is one whole pull.

use criterion::{Criterion, criterion_group, criterion_main};
use nozzle_grasp::plan::{ModelChoice, PlanConfig, plan};
use nozzle_grasp::score::pull::PullProfile;
use nozzle_grasp::sim::{self, PullMotion, SimOptions};

fn grasp(file: &str, target: &str, gripper: &str) -> sim::ReportGrasp {
    let cloud = nozzle_grasp::read_cloud(std::path::Path::new(file), None).unwrap();
    let choice = ModelChoice { targets: vec![target.into()], gripper: Some(gripper.into()), ..Default::default() };
    let cfg = PlanConfig::resolve(&choice).unwrap();
    let p = plan(&cloud, &cfg).unwrap();
    sim::scene_of_plan(&p, &cfg, file, 1).unwrap()
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("simulated pull (0.3 m, moderate)");
    g.sample_size(10);
    let motion = PullMotion::of(PullProfile::Moderate);
    for (name, file, target, gripper) in [
        ("star24c pads", "data/star24c-lab-depth.png", "star24c", "robotiq-2f85"),
        ("star13b 10 mm spheres", "data/star13b-closeup.ply", "star13b", "robotiq-2f85-sphere10"),
    ] {
        let s = grasp(file, target, gripper);
        g.bench_function(name, |b| b.iter(|| sim::simulate(&s.scene, &motion, &SimOptions::default()).unwrap()));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
