#![no_main]
//! Any bytes as a recording: a ROS 1 bag, a rosbag2 SQLite file or an MCAP file (chosen by the magic at the start,
//! else by the length), opened and every frame decoded: an error or frames, never a panic, hang or
//! over-allocation. The fixtures in tests/fixtures/ are good seeds:
//! `RUSTC_BOOTSTRAP=1 cargo fuzz run -O recording fuzz/corpus/recording tests/fixtures`.
use libfuzzer_sys::fuzz_target;
use nozzle_grasp::cloud::recording::{Recording, Selection};

fuzz_target!(|data: &[u8]| {
    let ext = if data.starts_with(b"#ROSBAG") {
        "bag"
    } else if data.starts_with(b"SQLite format 3") {
        "db3"
    } else if data.starts_with(b"\x89MCAP") {
        "mcap"
    } else {
        ["bag", "db3", "mcap"][data.len() % 3]
    };
    let dir = std::env::temp_dir().join(format!("nozzle-grasp-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("input.{ext}"));
    std::fs::write(&path, data).unwrap();
    if let Ok(rec) = Recording::open(&path) {
        let _ = rec.for_each_frame(&Selection::default(), &mut |f| {
            if let Some((w, h)) = f.cloud.organized {
                assert_eq!(w * h, f.cloud.positions.len());
            }
            true
        });
    }
});
