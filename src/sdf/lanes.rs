//! The values the dead-reckoning kernel is written over, [`Lanes`], in two forms: `wide`'s
//! eight-lane vectors, and single pixels that the compiler vectorises itself.
//!
//! `wide` chooses SSE2 or AVX2 when the crate is compiled, so a default x86-64 build never runs
//! 256-bit code through it. The kernel is generic: over `wide::i32x8` it is the baseline build
//! (SSE2 on x86-64, whose loops LLVM will not vectorise well on its own), and over single pixels
//! ([`Wrapping<i32>`]) inside a `#[target_feature(enable = "avx2")]` function the loop vectoriser
//! turns each row loop into 256-bit code (see [`Vectors`]). Every operation is exact integer or
//! correctly rounded IEEE arithmetic, so both give the same bits.

use std::num::Wrapping;
use std::ops::{Add, BitAnd, BitOr, BitXor, Not, Sub};

use wide::{bytemuck, f32x8, i16x16, i32x8};

/// Lanes of the widest vector step; rows are padded to a multiple of it.
pub const LANES: usize = 8;

/// Which instructions the dead-reckoning kernel runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Vectors {
    /// The build's own target (SSE2 on a default x86-64 build).
    Baseline,
    /// 256-bit AVX2, chosen at run time; only on x86-64 CPUs that have it.
    Avx2,
}

impl Vectors {
    /// The widest this CPU runs, unless `SPRIG_SDF_VECTORS=baseline` asks for the build's own
    /// (to measure one against the other; the bits are the same).
    pub fn best() -> Self {
        let baseline_asked = std::env::var_os("SPRIG_SDF_VECTORS").is_some_and(|value| value == "baseline");
        if Self::avx2_available() && !baseline_asked { Self::Avx2 } else { Self::Baseline }
    }

    /// Whether this CPU can run [`Vectors::Avx2`].
    pub fn avx2_available() -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            std::arch::is_x86_feature_detected!("avx2")
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    }
}

/// What the row kernels compute with: a number of pixels' `i32` values at once. Arithmetic wraps;
/// right shifts are arithmetic; masks are all bits set or none.
pub trait Lanes:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + BitAnd<Output = Self>
    + BitOr<Output = Self>
    + BitXor<Output = Self>
    + Not<Output = Self>
{
    /// Pixels per value.
    const WIDTH: usize;
    /// How a value lies in a row.
    type Array: Copy + Default + AsRef<[i32]> + AsMut<[i32]>;

    /// `row` as whole values (a shorter tail is left out).
    fn view(row: &[i32]) -> &[Self::Array];
    fn view_mut(row: &mut [i32]) -> &mut [Self::Array];
    fn from_array(lanes: Self::Array) -> Self;
    fn to_array(self) -> Self::Array;
    fn splat(value: i32) -> Self;
    fn shift_left(self, bits: u32) -> Self;
    fn shift_right(self, bits: u32) -> Self;
    /// All bits set where `self < other`.
    fn simd_lt(self, other: Self) -> Self;
    /// All bits set where `self == other`.
    fn simd_eq(self, other: Self) -> Self;
    /// `low^2 + high^2` of each lane's two 16-bit halves (sign-extended, neither -2^15).
    fn halves_squared(self) -> Self;
    /// The bits of `sqrt(squared) - 0.5` as `f32`, negated where `class` is 0 (outside).
    fn field_bits(squared: Self, class: Self) -> Self;

    /// Bits of `yes` where `self` (a mask) is set, of `no` elsewhere.
    #[inline(always)]
    fn select(self, yes: Self, no: Self) -> Self {
        (self & yes) | (!self & no)
    }
}

impl Lanes for Wrapping<i32> {
    const WIDTH: usize = 1;
    type Array = [i32; 1];

    #[inline(always)]
    fn view(row: &[i32]) -> &[[i32; 1]] {
        row.as_chunks().0
    }
    #[inline(always)]
    fn view_mut(row: &mut [i32]) -> &mut [[i32; 1]] {
        row.as_chunks_mut().0
    }
    #[inline(always)]
    fn from_array([lane]: [i32; 1]) -> Self {
        Wrapping(lane)
    }
    #[inline(always)]
    fn to_array(self) -> [i32; 1] {
        [self.0]
    }
    #[inline(always)]
    fn splat(value: i32) -> Self {
        Wrapping(value)
    }
    #[inline(always)]
    fn shift_left(self, bits: u32) -> Self {
        Wrapping(self.0.wrapping_shl(bits))
    }
    #[inline(always)]
    fn shift_right(self, bits: u32) -> Self {
        Wrapping(self.0.wrapping_shr(bits))
    }
    #[inline(always)]
    fn simd_lt(self, other: Self) -> Self {
        Wrapping(-i32::from(self.0 < other.0))
    }
    #[inline(always)]
    fn simd_eq(self, other: Self) -> Self {
        Wrapping(-i32::from(self.0 == other.0))
    }
    #[inline(always)]
    fn halves_squared(self) -> Self {
        let (low, high) = (i32::from(self.0 as i16), self.0 >> 16);
        Wrapping(low * low + high * high)
    }
    #[inline(always)]
    fn field_bits(squared: Self, class: Self) -> Self {
        let distance = (squared.0 as f32).sqrt() - 0.5;
        Wrapping(distance.to_bits() as i32 ^ (i32::MIN & !class.0))
    }
}

impl Lanes for i32x8 {
    const WIDTH: usize = LANES;
    type Array = [i32; LANES];

    #[inline(always)]
    fn view(row: &[i32]) -> &[[i32; LANES]] {
        row.as_chunks().0
    }
    #[inline(always)]
    fn view_mut(row: &mut [i32]) -> &mut [[i32; LANES]] {
        row.as_chunks_mut().0
    }
    #[inline(always)]
    fn from_array(lanes: [i32; LANES]) -> Self {
        i32x8::new(lanes)
    }
    #[inline(always)]
    fn to_array(self) -> [i32; LANES] {
        i32x8::to_array(self)
    }
    #[inline(always)]
    fn splat(value: i32) -> Self {
        i32x8::splat(value)
    }
    #[inline(always)]
    fn shift_left(self, bits: u32) -> Self {
        self << bits
    }
    #[inline(always)]
    fn shift_right(self, bits: u32) -> Self {
        self >> bits
    }
    #[inline(always)]
    fn simd_lt(self, other: Self) -> Self {
        i32x8::simd_lt(self, other)
    }
    #[inline(always)]
    fn simd_eq(self, other: Self) -> Self {
        i32x8::simd_eq(self, other)
    }
    #[inline(always)]
    fn select(self, yes: Self, no: Self) -> Self {
        i32x8::select(self, yes, no)
    }
    #[inline(always)]
    fn halves_squared(self) -> Self {
        // One multiply-add of 16-bit pairs.
        let pairs: i16x16 = bytemuck::cast(self);
        pairs.dot(pairs)
    }
    #[inline(always)]
    fn field_bits(squared: Self, class: Self) -> Self {
        let distance = squared.round_float().sqrt() - f32x8::splat(0.5);
        let bits: i32x8 = bytemuck::cast(distance);
        bits ^ (i32x8::splat(i32::MIN) & !class)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sprig_runtime::sim::rng::SplitMix64;

    /// Every operation on single pixels against the same on `wide`'s vectors, on random lanes.
    #[test]
    fn single_pixels_give_the_bits_of_wide_vectors() {
        let mut random = SplitMix64::new(7);
        let mut draw = || std::array::from_fn::<i32, LANES, _>(|_| random.next_u64() as i32);
        for _ in 0..20_000 {
            let (a, b, m) = (draw(), draw(), draw());
            let m = m.map(|lane| lane >> 31);
            // Two signed 16-bit halves, neither -2^15; and squared distances up to 2^31 - 1.
            let half = |value: i32| i32::from((value as i16).max(-i16::MAX)) & 0xffff;
            let pairs: [i32; LANES] = std::array::from_fn(|lane| half(a[lane]) | half(b[lane]) << 16);
            let squared = a.map(|lane| lane & i32::MAX);
            let vector = |lanes: [i32; LANES]| i32x8::new(lanes);
            let single = |lanes: [i32; LANES], lane: usize| Wrapping(lanes[lane]);
            let wide_results = [
                (vector(a) + vector(b)).to_array(),
                (vector(a) - vector(b)).to_array(),
                (vector(a) ^ vector(b) | (vector(a) & !vector(b))).to_array(),
                vector(a).shift_left(16).shift_right(16).to_array(),
                Lanes::simd_lt(vector(a), vector(b)).to_array(),
                Lanes::simd_eq(vector(a), vector(a) & vector(m)).to_array(),
                Lanes::select(vector(m), vector(a), vector(b)).to_array(),
                vector(pairs).halves_squared().to_array(),
                i32x8::field_bits(vector(squared), vector(m)).to_array(),
            ];
            for lane in 0..LANES {
                let (a, b, m) = (single(a, lane), single(b, lane), single(m, lane));
                let single_results = [
                    a + b,
                    a - b,
                    a ^ b | (a & !b),
                    a.shift_left(16).shift_right(16),
                    a.simd_lt(b),
                    a.simd_eq(a & m),
                    Lanes::select(m, a, b),
                    single(pairs, lane).halves_squared(),
                    Wrapping::field_bits(single(squared, lane), m),
                ];
                for (operation, (single, wide)) in single_results.iter().zip(&wide_results).enumerate() {
                    assert_eq!(single.0, wide[lane], "operation {operation}, lane {lane}");
                }
            }
        }
    }
}
