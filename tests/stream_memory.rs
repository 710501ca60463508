//! A stream planned frame after frame keeps its memory (issue 14, item 5). Its own test binary: RSS is the whole
//! process's, so no other test may run beside it (the two tests here take turns).

use nozzle_grasp::cloud::PointCloud;
use nozzle_grasp::gripper::Gripper;
use nozzle_grasp::models;
use nozzle_grasp::plan::PlanConfig;
use nozzle_grasp::synth;

mod util;

static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Resident set size of this process (KiB), from /proc.
#[cfg(target_os = "linux")]
fn rss_kib() -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = s.lines().find(|l| l.starts_with("VmRSS:")).unwrap();
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

/// A stream planned frame after frame with the rim tracked does not grow: four distinct 424×240 frames, cycled,
/// `NOZZLE_GRASP_STREAM_FRAMES` of them (default 120; issue 14 asks for 1,000: the ignored test below).
#[cfg(target_os = "linux")]
fn stream_keeps_its_memory(frames: usize) {
    use nozzle_grasp::track::RimTracker;
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let t = models::target("star13b").unwrap();
    let cfg = PlanConfig::new(t.clone(), Gripper::load("robotiq-2f85").unwrap());
    let clouds: Vec<PointCloud> = (0..4)
        .map(|k| {
            let s = util::lab_scene(
                &t,
                0.5 + 0.004 * k as f64,
                (20.0 + k as f64).to_radians(),
                0.3,
                (424, 240),
                7 + k as u64,
            );
            synth::render(&s).cloud()
        })
        .collect();
    let mut tracker = RimTracker::default();
    let warm = 20.min(frames / 2);
    let mut base = 0;
    for k in 0..frames {
        tracker.plan(&clouds[k % 4], &cfg).unwrap_or_else(|e| panic!("frame {k}: {e}"));
        if k + 1 == warm {
            base = rss_kib();
        }
    }
    let end = rss_kib();
    eprintln!("RSS after {warm} frames {base} KiB, after {frames} {end} KiB");
    assert!(end <= base + 8 * 1024, "the stream grew from {base} to {end} KiB over {} frames", frames - warm);
}

#[cfg(target_os = "linux")]
#[test]
fn a_tracked_stream_does_not_grow() {
    let n = std::env::var("NOZZLE_GRASP_STREAM_FRAMES").ok().and_then(|v| v.parse().ok()).unwrap_or(120);
    stream_keeps_its_memory(n);
}

#[cfg(target_os = "linux")]
#[test]
#[ignore = "slow: 1,000 frames (cargo test --release -- --ignored)"]
fn a_tracked_stream_of_a_thousand_frames_does_not_grow() {
    stream_keeps_its_memory(1000);
}
