//! The values the dead-reckoning kernel is written over, [`Lanes`], in three forms: `wide`'s
//! eight-lane vectors, `Avx2`'s 256-bit registers, and (for tests) single pixels.
//!
//! `wide` chooses SSE2 or AVX2 when the crate is compiled, so a default x86-64 build never runs
//! 256-bit code through it. The kernel is generic: over `wide::i32x8` it is the baseline build
//! (SSE2 on x86-64), and over `Avx2` inside a `#[target_feature(enable = "avx2")]` function it
//! runs 256-bit code (see [`Vectors`]). Explicit registers, not single pixels left to the loop
//! vectoriser, so that the AVX2 code does not hang on its run-time alias checks and cost model
//! (the row loops touch a dozen arrays), and the sweeps' step tests are 256-bit too. Every operation is
//! exact integer or correctly rounded IEEE arithmetic, so all give the same bits.

#[cfg(test)]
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
    /// Whether any bit is set.
    fn any(self) -> bool;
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

/// The scalar model of every operation, which the vector forms are tested against.
#[cfg(test)]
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
    fn any(self) -> bool {
        self.0 != 0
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

/// `view` and `view_mut` of a [`Lanes`] whose values are eight lanes.
macro_rules! eight_lane_views {
    () => {
        #[inline(always)]
        fn view(row: &[i32]) -> &[[i32; LANES]] {
            row.as_chunks().0
        }
        #[inline(always)]
        fn view_mut(row: &mut [i32]) -> &mut [[i32; LANES]] {
            row.as_chunks_mut().0
        }
    };
}

impl Lanes for i32x8 {
    const WIDTH: usize = LANES;
    type Array = [i32; LANES];

    eight_lane_views!();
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
    fn any(self) -> bool {
        i32x8::any(self)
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

#[cfg(target_arch = "x86_64")]
pub(crate) use avx2::Avx2;

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod avx2 {
    use std::arch::x86_64::*;
    use std::ops::{Add, BitAnd, BitOr, BitXor, Not, Sub};

    use super::{LANES, Lanes};

    /// Eight pixels in one 256-bit register. Its methods are AVX2 instructions and inline into
    /// their caller, so they may only run inside code compiled with AVX2 enabled on a CPU that has
    /// it: the row kernels marked `#[target_feature(enable = "avx2")]`, entered only after
    /// [`super::Vectors::avx2_available`]. Elsewhere they would be undefined behaviour.
    #[derive(Clone, Copy)]
    pub(crate) struct Avx2(__m256i);

    macro_rules! binary {
        ($($trait:ident, $method:ident => $intrinsic:ident;)*) => {$(
            impl $trait for Avx2 {
                type Output = Self;
                #[inline(always)]
                fn $method(self, other: Self) -> Self {
                    // SAFETY: see the type: only run in AVX2 code on an AVX2 CPU.
                    Avx2(unsafe { $intrinsic(self.0, other.0) })
                }
            }
        )*};
    }

    binary! {
        Add, add => _mm256_add_epi32;
        Sub, sub => _mm256_sub_epi32;
        BitAnd, bitand => _mm256_and_si256;
        BitOr, bitor => _mm256_or_si256;
        BitXor, bitxor => _mm256_xor_si256;
    }

    impl Not for Avx2 {
        type Output = Self;
        #[inline(always)]
        fn not(self) -> Self {
            self ^ Self::splat(-1)
        }
    }

    // SAFETY (every block below): see the type: only run in AVX2 code on an AVX2 CPU; loads and
    // stores go through `[i32; 8]`, exactly 256 bits, unaligned.
    impl Lanes for Avx2 {
        const WIDTH: usize = LANES;
        type Array = [i32; LANES];

        eight_lane_views!();
        #[inline(always)]
        fn from_array(lanes: [i32; LANES]) -> Self {
            Avx2(unsafe { _mm256_loadu_si256(lanes.as_ptr().cast()) })
        }
        #[inline(always)]
        fn to_array(self) -> [i32; LANES] {
            let mut lanes = [0; LANES];
            unsafe { _mm256_storeu_si256(lanes.as_mut_ptr().cast(), self.0) };
            lanes
        }
        #[inline(always)]
        fn splat(value: i32) -> Self {
            Avx2(unsafe { _mm256_set1_epi32(value) })
        }
        #[inline(always)]
        fn shift_left(self, bits: u32) -> Self {
            Avx2(unsafe { _mm256_sll_epi32(self.0, _mm_cvtsi32_si128(bits as i32)) })
        }
        #[inline(always)]
        fn shift_right(self, bits: u32) -> Self {
            Avx2(unsafe { _mm256_sra_epi32(self.0, _mm_cvtsi32_si128(bits as i32)) })
        }
        #[inline(always)]
        fn simd_lt(self, other: Self) -> Self {
            Avx2(unsafe { _mm256_cmpgt_epi32(other.0, self.0) })
        }
        #[inline(always)]
        fn simd_eq(self, other: Self) -> Self {
            Avx2(unsafe { _mm256_cmpeq_epi32(self.0, other.0) })
        }
        #[inline(always)]
        fn any(self) -> bool {
            unsafe { _mm256_movemask_epi8(self.0) != 0 }
        }
        #[inline(always)]
        fn select(self, yes: Self, no: Self) -> Self {
            // Masks are all bits set or none, so the bytes' top bits say the same.
            Avx2(unsafe { _mm256_blendv_epi8(no.0, yes.0, self.0) })
        }
        #[inline(always)]
        fn halves_squared(self) -> Self {
            Avx2(unsafe { _mm256_madd_epi16(self.0, self.0) })
        }
        #[inline(always)]
        fn field_bits(squared: Self, class: Self) -> Self {
            unsafe {
                let distance = _mm256_sub_ps(_mm256_sqrt_ps(_mm256_cvtepi32_ps(squared.0)), _mm256_set1_ps(0.5));
                let sign = _mm256_andnot_si256(class.0, _mm256_set1_epi32(i32::MIN));
                Avx2(_mm256_xor_si256(_mm256_castps_si256(distance), sign))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sprig_runtime::sim::rng::SplitMix64;

    /// Every operation of the trait on eight lanes of `V`, in a fixed order.
    #[inline(always)]
    fn operations<V: Lanes<Array = [i32; LANES]>>(
        [a, b, m, pairs, squared]: [[i32; LANES]; 5],
    ) -> [[i32; LANES]; OPERATIONS] {
        let (a, b, m) = (V::from_array(a), V::from_array(b), V::from_array(m));
        [
            (a + b).to_array(),
            (a - b).to_array(),
            (a ^ b | (a & !b)).to_array(),
            a.shift_left(16).shift_right(16).to_array(),
            a.simd_lt(b).to_array(),
            a.simd_eq(a & m).to_array(),
            m.select(a, b).to_array(),
            V::from_array(pairs).halves_squared().to_array(),
            V::field_bits(V::from_array(squared), m).to_array(),
            [-i32::from(a.simd_lt(b).any()); LANES],
        ]
    }
    const OPERATIONS: usize = 10;

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn avx2_operations(inputs: [[i32; LANES]; 5]) -> [[i32; LANES]; OPERATIONS] {
        operations::<Avx2>(inputs)
    }

    /// Every operation on single pixels, on `wide`'s vectors and on AVX2 registers (where the CPU
    /// has them), on random lanes: the same bits.
    #[test]
    #[allow(unsafe_code)]
    fn single_pixels_wide_vectors_and_avx2_give_the_same_bits() {
        let mut random = SplitMix64::new(7);
        let mut draw = || std::array::from_fn::<i32, LANES, _>(|_| random.next_u64() as i32);
        for _ in 0..20_000 {
            let (a, b, m) = (draw(), draw(), draw());
            let m = m.map(|lane| lane >> 31);
            // Two signed 16-bit halves, neither -2^15; and squared distances up to 2^31 - 1.
            let half = |value: i32| i32::from((value as i16).max(-i16::MAX)) & 0xffff;
            let pairs: [i32; LANES] = std::array::from_fn(|lane| half(a[lane]) | half(b[lane]) << 16);
            let squared = a.map(|lane| lane & i32::MAX);
            let inputs = [a, b, m, pairs, squared];
            let wide_results = operations::<i32x8>(inputs);
            #[cfg(target_arch = "x86_64")]
            if Vectors::avx2_available() {
                // SAFETY: this CPU has AVX2.
                assert_eq!(unsafe { avx2_operations(inputs) }, wide_results, "AVX2 against wide");
            }
            for lane in 0..LANES {
                let single = operations_on_one_lane(inputs, lane);
                for (operation, (single, wide)) in single.iter().zip(&wide_results).enumerate() {
                    assert_eq!(*single, wide[lane], "operation {operation}, lane {lane}");
                }
            }
        }
    }

    /// [`operations`] on single pixels: lane `lane` of each input.
    fn operations_on_one_lane(inputs: [[i32; LANES]; 5], lane: usize) -> [i32; OPERATIONS] {
        let [a, b, m, pairs, squared] = inputs.map(|lanes| Wrapping(lanes[lane]));
        [
            a + b,
            a - b,
            a ^ b | (a & !b),
            a.shift_left(16).shift_right(16),
            a.simd_lt(b),
            a.simd_eq(a & m),
            Lanes::select(m, a, b),
            pairs.halves_squared(),
            Wrapping::field_bits(squared, m),
            // Whether any lane is below: the same for every lane.
            Wrapping(-i32::from(
                inputs[0].iter().zip(&inputs[1]).any(|(a, b)| Wrapping(*a).simd_lt(Wrapping(*b)).any()),
            )),
        ]
        .map(|value| value.0)
    }
}
