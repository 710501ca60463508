#![no_main]
//! Any bytes given to the PCD reader: an error or a cloud, never a panic, hang or over-allocation.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(c) = nozzle_grasp::cloud::io::parse_pcd(data) {
        if let Some((w, h)) = c.organized {
            assert_eq!(w * h, c.positions.len());
        }
    }
});
