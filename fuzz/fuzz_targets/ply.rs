#![no_main]
//! Any bytes given to the PLY reader: an error or a cloud, never a panic, hang or over-allocation.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(c) = nozzle_grasp::cloud::io::parse_ply(data) {
        assert!(!c.positions.is_empty());
    }
});
