//! The vector lanes of the quadric evaluations ([`super::Quadric::lanes`]): four f32 lanes of an SSE register
//! (`wide::f32x4`, every build) or eight of an AVX one ([`Avx8`], the AVX2 build of the organized fill only).
//! Every operation here is lane by lane and IEEE-exact (add, subtract, multiply, divide, square root; max,
//! comparisons and blends pick a lane's value), so a lane's bits are the scalar form's whatever the width.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// A vector of `N` f32 lanes; a comparison's mask is a vector of the same type (each lane all ones or all zeros).
pub(super) trait Lanes<const N: usize>:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> + Neg<Output = Self>
{
    /// Every lane `x`.
    fn splat(x: f32) -> Self;
    /// The lanes of `a`.
    fn from_array(a: [f32; N]) -> Self;
    /// The lanes as an array.
    fn to_array(self) -> [f32; N];
    /// Square root of each lane.
    fn sqrt(self) -> Self;
    /// Absolute value of each lane.
    fn abs(self) -> Self;
    /// The larger of each pair of lanes; where `other`'s lane is NaN, `self`'s (`wide`'s `max`).
    fn max(self, other: Self) -> Self;
    /// Mask of the lanes where `self > other` (false where either is NaN).
    fn gt(self, other: Self) -> Self;
    /// Mask of the lanes where `self >= other` (false where either is NaN).
    fn ge(self, other: Self) -> Self;
    /// With `self` a mask: `yes`'s lane where it is set, else `no`'s.
    fn select(self, yes: Self, no: Self) -> Self;
}

impl Lanes<4> for wide::f32x4 {
    #[inline(always)]
    fn splat(x: f32) -> Self {
        wide::f32x4::splat(x)
    }
    #[inline(always)]
    fn from_array(a: [f32; 4]) -> Self {
        wide::f32x4::new(a)
    }
    #[inline(always)]
    fn to_array(self) -> [f32; 4] {
        wide::f32x4::to_array(self)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        wide::f32x4::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        wide::f32x4::abs(self)
    }
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        wide::f32x4::max(self, other)
    }
    #[inline(always)]
    fn gt(self, other: Self) -> Self {
        wide::f32x4::simd_gt(self, other)
    }
    #[inline(always)]
    fn ge(self, other: Self) -> Self {
        wide::f32x4::simd_ge(self, other)
    }
    #[inline(always)]
    fn select(self, yes: Self, no: Self) -> Self {
        wide::f32x4::select(self, yes, no)
    }
}

#[cfg(target_arch = "x86_64")]
pub(super) use avx::Avx8;

#[cfg(target_arch = "x86_64")]
mod avx {
    use std::arch::x86_64::*;
    use std::ops::{Add, Div, Mul, Neg, Sub};

    /// Eight f32 lanes of an AVX register. Its operations are AVX instructions: only kernels compiled for AVX2 and
    /// run after [`crate::isa::Isa::avx2`] said yes may make or use one (the type is private to this module's
    /// parent, whose AVX2 fill is its only user).
    #[derive(Clone, Copy)]
    pub(in crate::geometry) struct Avx8(__m256);

    impl super::Lanes<8> for Avx8 {
        #[inline(always)]
        fn splat(x: f32) -> Self {
            // SAFETY (here and below): only the AVX2 build of the organized fill makes an Avx8 (see the type).
            Self(unsafe { _mm256_set1_ps(x) })
        }
        #[inline(always)]
        fn from_array(a: [f32; 8]) -> Self {
            Self(unsafe { _mm256_loadu_ps(a.as_ptr()) })
        }
        #[inline(always)]
        fn to_array(self) -> [f32; 8] {
            let mut out = [0.0; 8];
            unsafe { _mm256_storeu_ps(out.as_mut_ptr(), self.0) };
            out
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            Self(unsafe { _mm256_sqrt_ps(self.0) })
        }
        #[inline(always)]
        fn abs(self) -> Self {
            Self(unsafe { _mm256_and_ps(self.0, _mm256_castsi256_ps(_mm256_set1_epi32(i32::MAX))) })
        }
        #[inline(always)]
        fn max(self, other: Self) -> Self {
            // maxps gives its second operand where either is NaN; a NaN in `other` then takes `self`, as wide's.
            unsafe {
                let m = _mm256_max_ps(self.0, other.0);
                Self(_mm256_blendv_ps(m, self.0, _mm256_cmp_ps::<_CMP_UNORD_Q>(other.0, other.0)))
            }
        }
        #[inline(always)]
        fn gt(self, other: Self) -> Self {
            Self(unsafe { _mm256_cmp_ps::<_CMP_GT_OQ>(self.0, other.0) })
        }
        #[inline(always)]
        fn ge(self, other: Self) -> Self {
            Self(unsafe { _mm256_cmp_ps::<_CMP_GE_OQ>(self.0, other.0) })
        }
        #[inline(always)]
        fn select(self, yes: Self, no: Self) -> Self {
            Self(unsafe { _mm256_blendv_ps(no.0, yes.0, self.0) })
        }
    }

    macro_rules! avx_op {
        ($trait:ident, $method:ident, $intrinsic:ident) => {
            impl $trait for Avx8 {
                type Output = Self;
                #[inline(always)]
                fn $method(self, other: Self) -> Self {
                    Self(unsafe { $intrinsic(self.0, other.0) })
                }
            }
        };
    }
    avx_op!(Add, add, _mm256_add_ps);
    avx_op!(Sub, sub, _mm256_sub_ps);
    avx_op!(Mul, mul, _mm256_mul_ps);
    avx_op!(Div, div, _mm256_div_ps);

    impl Neg for Avx8 {
        type Output = Self;
        /// The sign bit flipped, as wide's and scalar negation do.
        #[inline(always)]
        fn neg(self) -> Self {
            Self(unsafe { _mm256_xor_ps(self.0, _mm256_set1_ps(-0.0)) })
        }
    }
}

#[cfg(test)]
mod tests {
    #[allow(unused_imports)]
    use super::*;

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn eight_avx_lanes_give_the_four_sse_lanes_bits() {
        if !std::is_x86_feature_detected!("avx2") {
            return;
        }
        // Values that test the edges: signed zeros, NaN, infinities, subnormals, negative arguments of sqrt.
        let special = [0.0, -0.0, f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 1e-40, -1e-40, -2.0, 3.5, 1e30];
        let mut xs = vec![];
        for &a in &special {
            for &b in &special {
                xs.push((a, b));
            }
        }
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        xs.extend((0..400).map(|_| (f32::from_bits(rng.random()), f32::from_bits(rng.random()))));
        type F4 = wide::f32x4;
        let bits = |v: [f32; 4]| v.map(f32::to_bits);
        for pair in xs.chunks_exact(8) {
            let a8: [f32; 8] = std::array::from_fn(|i| pair[i].0);
            let b8: [f32; 8] = std::array::from_fn(|i| pair[i].1);
            // SAFETY: the CPU has AVX2 (checked above).
            let wide8 = unsafe { ops8(a8, b8) };
            for half in 0..2 {
                let a = F4::from_array(std::array::from_fn(|i| a8[4 * half + i]));
                let b = F4::from_array(std::array::from_fn(|i| b8[4 * half + i]));
                let four = ops(a, b);
                for (k, (w, f)) in wide8.iter().zip(&four).enumerate() {
                    let w: [f32; 4] = std::array::from_fn(|i| w[4 * half + i]);
                    assert_eq!(bits(w), bits(*f), "operation {k} on {a8:?} and {b8:?}");
                }
            }
        }
    }

    /// Every operation of [`Lanes`] on `a` and `b`.
    #[inline(always)]
    fn ops<const N: usize, L: Lanes<N>>(a: L, b: L) -> Vec<[f32; N]> {
        let mask = a.gt(b);
        [a + b, a - b, a * b, a / b, -a, a.sqrt(), a.abs(), a.max(b), mask, a.ge(b), mask.select(a, b), L::splat(2.5)]
            .iter()
            .map(|v| v.to_array())
            .collect()
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn ops8(a: [f32; 8], b: [f32; 8]) -> Vec<[f32; 8]> {
        ops(Avx8::from_array(a), Avx8::from_array(b))
    }
}
