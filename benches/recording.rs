//! Reading recordings: frames per second of 848×480 16-bit depth through each pure-Rust reader (decode and
//! back-projection to an organized cloud), on 10 frames of the lab scene written to a rosbag2 `.db3` and an
//! `.mcap` (zstd). A ROS 1 `.bag` cannot be written without librealsense; set NOZZLE_GRASP_BENCH_BAG to one (for
//! example the one `tests/live.rs` keeps with NOZZLE_GRASP_BAG_OUT) to time it too. Each iteration reads every
//! frame of the file: divide by the frame count for the time per frame.

use criterion::{Criterion, criterion_group, criterion_main};
use nozzle_grasp::cloud::recording::write::{DepthFrame, write_db3, write_mcap};
use nozzle_grasp::cloud::recording::{Recording, Selection};
use nozzle_grasp::{models, synth};

fn read_all(path: &std::path::Path) -> usize {
    let rec = Recording::open(path).unwrap();
    let mut n = 0;
    rec.for_each_frame(&Selection::default(), &mut |f| {
        n += f.cloud.valid_count().min(1);
        true
    })
    .unwrap();
    n
}

fn bench(c: &mut Criterion) {
    let t = models::target("star24c").unwrap();
    let scene = synth::render(&synth::SynthParams::lab(&t, 0.75, 30f64.to_radians(), 1.0));
    let frames: Vec<DepthFrame> =
        (0..10).map(|k| DepthFrame { stamp_ns: 1_000_000_000 + k * 33_333_333, depth: &scene.depth }).collect();
    let dir = tempfile::tempdir().unwrap();
    let (db3, mcap) = (dir.path().join("lab.db3"), dir.path().join("lab.mcap"));
    write_db3(&db3, &frames, &scene.intrinsics).unwrap();
    write_mcap(&mcap, &frames, &scene.intrinsics).unwrap();
    let mut g = c.benchmark_group("recording 10 frames 848x480");
    g.sample_size(10);
    g.bench_function("db3", |b| b.iter(|| assert_eq!(read_all(&db3), 10)));
    g.bench_function("mcap (zstd)", |b| b.iter(|| assert_eq!(read_all(&mcap), 10)));
    if let Some(bag) = std::env::var_os("NOZZLE_GRASP_BENCH_BAG") {
        let bag = std::path::PathBuf::from(bag);
        let n = read_all(&bag);
        g.bench_function(format!("bag ({n} frames)"), |b| b.iter(|| read_all(&bag)));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
