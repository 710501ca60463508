//! Instruction-set dispatch for the hot loops: the same Rust code compiled a second time for AVX2, taken when
//! the CPU has it. The portable build targets baseline x86-64 (SSE2), whose two-operand forms need a register
//! copy before most vector operations; the organized geometry path's AVX2 build runs 16 % fewer instructions.
//! AVX2 does not bring fused multiply-add (that is the separate FMA feature, not enabled here, and Rust never
//! fuses on its own), and IEEE add, multiply, divide and square root round the same in either encoding, so both
//! builds give the same bits.
//!
//! A kernel's AVX2 build is a `#[target_feature(enable = "avx2")]` function whose body calls the portable one,
//! marked `#[inline(always)]` (as are the functions it calls in its loop), so that the compiler inlines it and
//! compiles it again with AVX2; the caller takes it only when [`Isa::avx2`] says the CPU has it.

/// Which build of a kernel runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Isa {
    /// AVX2 where the CPU has it (checked at run time), else portable.
    #[default]
    Detect,
    /// The portable build only (tests hold the AVX2 build to its bits).
    Portable,
}

impl Isa {
    /// Whether kernels run their AVX2 build.
    pub fn avx2(self) -> bool {
        match self {
            Isa::Portable => false,
            #[cfg(target_arch = "x86_64")]
            Isa::Detect => std::is_x86_feature_detected!("avx2"),
            #[cfg(not(target_arch = "x86_64"))]
            Isa::Detect => false,
        }
    }
}
