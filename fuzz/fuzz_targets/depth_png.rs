#![no_main]
//! A depth PNG and its intrinsics JSON, split at the first NUL byte: an error or a cloud, never a panic.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let split = data.iter().position(|&b| b == 0).unwrap_or(data.len());
    let (json, png) = (&data[..split], data.get(split + 1..).unwrap_or(&[]));
    if let Ok(intr) = nozzle_grasp::cloud::io::parse_intrinsics(json)
        && let Ok(c) = nozzle_grasp::cloud::io::parse_depth_png(png, &intr)
    {
        assert_eq!(Some(c.positions.len()), c.organized.map(|(w, h)| w * h));
    }
});
