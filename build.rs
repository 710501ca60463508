//! With the `realsense` feature, keep the C libraries linked into our executables (lz4-sys's LZ4 and xxHash, under
//! the recording readers) out of their dynamic symbol tables. librealsense carries its own copies of xxHash with
//! default visibility, so without this the dynamic linker binds librealsense's calls to ours, whose state layout
//! differs: recording or playing an LZ4-compressed .bag through librealsense crashed in XXH32_update.
fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let linux = std::env::var("CARGO_CFG_TARGET_OS").is_ok_and(|os| os == "linux");
    if linux && std::env::var_os("CARGO_FEATURE_REALSENSE").is_some() {
        println!("cargo:rustc-link-arg=-Wl,--exclude-libs,ALL");
    }
}
