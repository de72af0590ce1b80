//! Explicit SIMD lanes of f32 for the hot image loops: one kernel is written once, generic over
//! [`Lanes`], and compiled four times: for one lane (`f32`, the portable path and every loop's
//! tail), four (SSE2, every x86-64 CPU), eight (AVX2) and sixteen (AVX-512). Only elementwise adds, subtracts, multiplies,
//! divides and maxima, never a fused multiply-add, so every path gives the same bits as the
//! scalar one: a run does not depend on which CPU it ran on.
//!
//! [`best_path`] picks the widest path the CPU has; each kernel's entry point matches on it and
//! calls the kernel's copy compiled for that instruction set. The AVX2 and AVX-512 types are
//! only ever made inside functions compiled for that instruction set after the CPU was checked
//! for it, which is what makes their intrinsics sound to call.

/// A vector of `N` f32 lanes.
///
/// # Safety
/// `load` and `store` read and write `N` floats at the pointer; the caller guarantees they are
/// in bounds.
pub(crate) trait Lanes: Copy {
    const N: usize;
    /// # Safety
    /// `p..p + N` must be readable.
    unsafe fn load(p: *const f32) -> Self;
    /// # Safety
    /// `p..p + N` must be writable.
    unsafe fn store(self, p: *mut f32);
    fn splat(v: f32) -> Self;
    fn add(self, o: Self) -> Self;
    fn sub(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    fn div(self, o: Self) -> Self;
    /// `self` where `self > o`, else `o` (lane by lane).
    fn max(self, o: Self) -> Self;
    /// Bit i set where lane i of `self` is greater than that of `o`.
    fn gt_bits(self, o: Self) -> u32;
    /// Bit i set where lane i of `self` is at least that of `o`.
    fn ge_bits(self, o: Self) -> u32;
    /// The largest lane.
    fn hmax(self) -> f32;
    /// Whether [`Lanes::window`] is one register instruction: then a filter along a row builds
    /// its shifted vectors from one load a vector instead of loading each tap (AVX-512's
    /// `valignd`). AVX2 has no shift across its two halves in one instruction: its window
    /// from `vperm2f128` and `vpalignr` made Harris slower (0.833 -> 0.856 ms on the Zen 5's
    /// AVX2 path, 2026-12-24), so there the taps stay loads.
    const FAST_WINDOW: bool = false;
    /// Lanes `k .. k + N` of the `2 N` lanes `[self, hi]` (`k` at most `N`): the vector
    /// loaded at `p + k` when `self` was loaded at `p` and `hi` at `p + N`. The same bits as
    /// that load, whatever the path.
    #[inline(always)]
    fn window(self, hi: Self, k: usize) -> Self {
        assert!(k <= Self::N && Self::N <= 16);
        let mut l = [0.0f32; 32];
        // SAFETY: `l` holds 32 floats; the stores write 0 .. 2N and the load reads k .. k + N,
        // all within 2N <= 32.
        unsafe {
            self.store(l.as_mut_ptr());
            hi.store(l.as_mut_ptr().add(Self::N));
            Self::load(l.as_ptr().add(k))
        }
    }
}

impl Lanes for f32 {
    const N: usize = 1;
    #[inline(always)]
    unsafe fn load(p: *const f32) -> f32 {
        // SAFETY: the caller guarantees p is readable.
        unsafe { *p }
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f32) {
        // SAFETY: the caller guarantees p is writable.
        unsafe { *p = self }
    }
    #[inline(always)]
    fn splat(v: f32) -> f32 {
        v
    }
    #[inline(always)]
    fn add(self, o: f32) -> f32 {
        self + o
    }
    #[inline(always)]
    fn sub(self, o: f32) -> f32 {
        self - o
    }
    #[inline(always)]
    fn mul(self, o: f32) -> f32 {
        self * o
    }
    #[inline(always)]
    fn div(self, o: f32) -> f32 {
        self / o
    }
    #[inline(always)]
    fn max(self, o: f32) -> f32 {
        if self > o { self } else { o }
    }
    #[inline(always)]
    fn gt_bits(self, o: f32) -> u32 {
        (self > o) as u32
    }
    #[inline(always)]
    fn ge_bits(self, o: f32) -> u32 {
        (self >= o) as u32
    }
    #[inline(always)]
    fn hmax(self) -> f32 {
        self
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use x86::{Avx2, Avx512, Sse2};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::Lanes;
    use std::arch::x86_64::*;

    /// Four lanes: SSE2, which every x86-64 CPU has.
    #[derive(Clone, Copy)]
    pub(crate) struct Sse2(__m128);

    // SAFETY (every method): SSE2 is part of the x86-64 baseline, so these intrinsics are
    // valid everywhere this module is compiled.
    impl Lanes for Sse2 {
        const N: usize = 4;
        #[inline(always)]
        unsafe fn load(p: *const f32) -> Sse2 {
            // SAFETY: SSE2 is in the x86-64 baseline, so every CPU this module builds for has it;
            // the caller upholds `Lanes::load`: `p..p + 4` is readable, and the unaligned
            // load has no alignment requirement.
            unsafe { Sse2(_mm_loadu_ps(p)) }
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f32) {
            // SAFETY: SSE2 is in the x86-64 baseline, so every CPU this module builds for has it;
            // the caller upholds `Lanes::store`: `p..p + 4` is writable, and the unaligned
            // store has no alignment requirement.
            unsafe { _mm_storeu_ps(p, self.0) }
        }
        #[inline(always)]
        fn splat(v: f32) -> Sse2 {
            // SAFETY: SSE2 is in the x86-64 baseline, so every CPU this module builds for has it;
            // the intrinsic only works on registers.
            unsafe { Sse2(_mm_set1_ps(v)) }
        }
        #[inline(always)]
        fn add(self, o: Sse2) -> Sse2 {
            // SAFETY: SSE2 is in the x86-64 baseline, so every CPU this module builds for has it;
            // the intrinsic only works on registers.
            unsafe { Sse2(_mm_add_ps(self.0, o.0)) }
        }
        #[inline(always)]
        fn sub(self, o: Sse2) -> Sse2 {
            // SAFETY: SSE2 is in the x86-64 baseline, so every CPU this module builds for has it;
            // the intrinsic only works on registers.
            unsafe { Sse2(_mm_sub_ps(self.0, o.0)) }
        }
        #[inline(always)]
        fn mul(self, o: Sse2) -> Sse2 {
            // SAFETY: SSE2 is in the x86-64 baseline, so every CPU this module builds for has it;
            // the intrinsic only works on registers.
            unsafe { Sse2(_mm_mul_ps(self.0, o.0)) }
        }
        #[inline(always)]
        fn div(self, o: Sse2) -> Sse2 {
            // SAFETY: SSE2 is in the x86-64 baseline, so every CPU this module builds for has it;
            // the intrinsic only works on registers.
            unsafe { Sse2(_mm_div_ps(self.0, o.0)) }
        }
        #[inline(always)]
        fn max(self, o: Sse2) -> Sse2 {
            // SAFETY: SSE2 is in the x86-64 baseline, so every CPU this module builds for has it;
            // the intrinsic only works on registers.
            unsafe { Sse2(_mm_max_ps(self.0, o.0)) }
        }
        #[inline(always)]
        fn gt_bits(self, o: Sse2) -> u32 {
            // SAFETY: SSE2 is in the x86-64 baseline, so every CPU this module builds for has it;
            // the intrinsic only works on registers.
            unsafe { _mm_movemask_ps(_mm_cmpgt_ps(self.0, o.0)) as u32 }
        }
        #[inline(always)]
        fn ge_bits(self, o: Sse2) -> u32 {
            // SAFETY: SSE2 is in the x86-64 baseline, so every CPU this module builds for has it;
            // the intrinsic only works on registers.
            unsafe { _mm_movemask_ps(_mm_cmpge_ps(self.0, o.0)) as u32 }
        }
        #[inline(always)]
        fn hmax(self) -> f32 {
            let mut l = [0.0f32; 4];
            // SAFETY: SSE2 is in the x86-64 baseline, so every CPU this module builds for has it;
            // `l` is a local `[f32; 4]`, exactly the 4 floats the unaligned store writes.
            unsafe { _mm_storeu_ps(l.as_mut_ptr(), self.0) };
            l.iter().copied().fold(f32::MIN, Lanes::max)
        }
    }

    /// Eight lanes. Made only in code compiled for AVX2 on a CPU that has it.
    #[derive(Clone, Copy)]
    pub(crate) struct Avx2(__m256);

    // SAFETY (every method): an `Avx2` exists only inside functions compiled with AVX2 enabled
    // after `is_x86_feature_detected!("avx2")`, where these intrinsics are inlined and valid.
    impl Lanes for Avx2 {
        const N: usize = 8;
        #[inline(always)]
        unsafe fn load(p: *const f32) -> Avx2 {
            // SAFETY: an `Avx2` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx2")]`, which the dispatchers enter only when
            // `best_path`/`available_paths` found AVX2 with
            // `is_x86_feature_detected!("avx2")`, so the CPU has the instruction; the
            // caller upholds `Lanes::load`: `p..p + 8` is readable, and the unaligned load
            // has no alignment requirement.
            unsafe { Avx2(_mm256_loadu_ps(p)) }
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f32) {
            // SAFETY: an `Avx2` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx2")]`, which the dispatchers enter only when
            // `best_path`/`available_paths` found AVX2 with
            // `is_x86_feature_detected!("avx2")`, so the CPU has the instruction; the
            // caller upholds `Lanes::store`: `p..p + 8` is writable, and the unaligned
            // store has no alignment requirement.
            unsafe { _mm256_storeu_ps(p, self.0) }
        }
        #[inline(always)]
        fn splat(v: f32) -> Avx2 {
            // SAFETY: an `Avx2` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx2")]`, which the dispatchers enter only when
            // `best_path`/`available_paths` found AVX2 with
            // `is_x86_feature_detected!("avx2")`, so the CPU has the instruction; the
            // intrinsic only works on registers.
            unsafe { Avx2(_mm256_set1_ps(v)) }
        }
        #[inline(always)]
        fn add(self, o: Avx2) -> Avx2 {
            // SAFETY: an `Avx2` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx2")]`, which the dispatchers enter only when
            // `best_path`/`available_paths` found AVX2 with
            // `is_x86_feature_detected!("avx2")`, so the CPU has the instruction; the
            // intrinsic only works on registers.
            unsafe { Avx2(_mm256_add_ps(self.0, o.0)) }
        }
        #[inline(always)]
        fn sub(self, o: Avx2) -> Avx2 {
            // SAFETY: an `Avx2` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx2")]`, which the dispatchers enter only when
            // `best_path`/`available_paths` found AVX2 with
            // `is_x86_feature_detected!("avx2")`, so the CPU has the instruction; the
            // intrinsic only works on registers.
            unsafe { Avx2(_mm256_sub_ps(self.0, o.0)) }
        }
        #[inline(always)]
        fn mul(self, o: Avx2) -> Avx2 {
            // SAFETY: an `Avx2` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx2")]`, which the dispatchers enter only when
            // `best_path`/`available_paths` found AVX2 with
            // `is_x86_feature_detected!("avx2")`, so the CPU has the instruction; the
            // intrinsic only works on registers.
            unsafe { Avx2(_mm256_mul_ps(self.0, o.0)) }
        }
        #[inline(always)]
        fn div(self, o: Avx2) -> Avx2 {
            // SAFETY: an `Avx2` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx2")]`, which the dispatchers enter only when
            // `best_path`/`available_paths` found AVX2 with
            // `is_x86_feature_detected!("avx2")`, so the CPU has the instruction; the
            // intrinsic only works on registers.
            unsafe { Avx2(_mm256_div_ps(self.0, o.0)) }
        }
        #[inline(always)]
        fn max(self, o: Avx2) -> Avx2 {
            // MAXPS a, b = a > b ? a : b.
            // SAFETY: an `Avx2` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx2")]`, which the dispatchers enter only when
            // `best_path`/`available_paths` found AVX2 with
            // `is_x86_feature_detected!("avx2")`, so the CPU has the instruction; the
            // intrinsic only works on registers.
            unsafe { Avx2(_mm256_max_ps(self.0, o.0)) }
        }
        #[inline(always)]
        fn gt_bits(self, o: Avx2) -> u32 {
            // SAFETY: an `Avx2` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx2")]`, which the dispatchers enter only when
            // `best_path`/`available_paths` found AVX2 with
            // `is_x86_feature_detected!("avx2")`, so the CPU has the instruction; the
            // intrinsic only works on registers.
            unsafe { _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(self.0, o.0)) as u32 }
        }
        #[inline(always)]
        fn ge_bits(self, o: Avx2) -> u32 {
            // SAFETY: an `Avx2` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx2")]`, which the dispatchers enter only when
            // `best_path`/`available_paths` found AVX2 with
            // `is_x86_feature_detected!("avx2")`, so the CPU has the instruction; the
            // intrinsic only works on registers.
            unsafe { _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(self.0, o.0)) as u32 }
        }
        #[inline(always)]
        fn hmax(self) -> f32 {
            let mut l = [0.0f32; 8];
            // SAFETY: an `Avx2` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx2")]`, which the dispatchers enter only when
            // `best_path`/`available_paths` found AVX2 with
            // `is_x86_feature_detected!("avx2")`, so the CPU has the instruction; `l` is a
            // local `[f32; 8]`, exactly the 8 floats the unaligned store writes.
            unsafe { _mm256_storeu_ps(l.as_mut_ptr(), self.0) };
            l.iter().copied().fold(f32::MIN, Lanes::max)
        }
    }

    /// Sixteen lanes. Made only in code compiled for AVX-512F on a CPU that has it.
    #[derive(Clone, Copy)]
    pub(crate) struct Avx512(__m512);

    // SAFETY (every method): as for `Avx2`, with AVX-512F.
    impl Lanes for Avx512 {
        const N: usize = 16;
        #[inline(always)]
        unsafe fn load(p: *const f32) -> Avx512 {
            // SAFETY: an `Avx512` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx512f")]`, which the dispatchers enter only
            // when `best_path`/`available_paths` found AVX-512F with
            // `is_x86_feature_detected!("avx512f")`, so the CPU has the instruction; the
            // caller upholds `Lanes::load`: `p..p + 16` is readable, and the unaligned load
            // has no alignment requirement.
            unsafe { Avx512(_mm512_loadu_ps(p)) }
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f32) {
            // SAFETY: an `Avx512` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx512f")]`, which the dispatchers enter only
            // when `best_path`/`available_paths` found AVX-512F with
            // `is_x86_feature_detected!("avx512f")`, so the CPU has the instruction; the
            // caller upholds `Lanes::store`: `p..p + 16` is writable, and the unaligned
            // store has no alignment requirement.
            unsafe { _mm512_storeu_ps(p, self.0) }
        }
        #[inline(always)]
        fn splat(v: f32) -> Avx512 {
            // SAFETY: an `Avx512` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx512f")]`, which the dispatchers enter only
            // when `best_path`/`available_paths` found AVX-512F with
            // `is_x86_feature_detected!("avx512f")`, so the CPU has the instruction; the
            // intrinsic only works on registers.
            unsafe { Avx512(_mm512_set1_ps(v)) }
        }
        #[inline(always)]
        fn add(self, o: Avx512) -> Avx512 {
            // SAFETY: an `Avx512` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx512f")]`, which the dispatchers enter only
            // when `best_path`/`available_paths` found AVX-512F with
            // `is_x86_feature_detected!("avx512f")`, so the CPU has the instruction; the
            // intrinsic only works on registers.
            unsafe { Avx512(_mm512_add_ps(self.0, o.0)) }
        }
        #[inline(always)]
        fn sub(self, o: Avx512) -> Avx512 {
            // SAFETY: an `Avx512` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx512f")]`, which the dispatchers enter only
            // when `best_path`/`available_paths` found AVX-512F with
            // `is_x86_feature_detected!("avx512f")`, so the CPU has the instruction; the
            // intrinsic only works on registers.
            unsafe { Avx512(_mm512_sub_ps(self.0, o.0)) }
        }
        #[inline(always)]
        fn mul(self, o: Avx512) -> Avx512 {
            // SAFETY: an `Avx512` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx512f")]`, which the dispatchers enter only
            // when `best_path`/`available_paths` found AVX-512F with
            // `is_x86_feature_detected!("avx512f")`, so the CPU has the instruction; the
            // intrinsic only works on registers.
            unsafe { Avx512(_mm512_mul_ps(self.0, o.0)) }
        }
        #[inline(always)]
        fn div(self, o: Avx512) -> Avx512 {
            // SAFETY: an `Avx512` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx512f")]`, which the dispatchers enter only
            // when `best_path`/`available_paths` found AVX-512F with
            // `is_x86_feature_detected!("avx512f")`, so the CPU has the instruction; the
            // intrinsic only works on registers.
            unsafe { Avx512(_mm512_div_ps(self.0, o.0)) }
        }
        #[inline(always)]
        fn max(self, o: Avx512) -> Avx512 {
            // SAFETY: an `Avx512` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx512f")]`, which the dispatchers enter only
            // when `best_path`/`available_paths` found AVX-512F with
            // `is_x86_feature_detected!("avx512f")`, so the CPU has the instruction; the
            // intrinsic only works on registers.
            unsafe { Avx512(_mm512_max_ps(self.0, o.0)) }
        }
        #[inline(always)]
        fn gt_bits(self, o: Avx512) -> u32 {
            // SAFETY: an `Avx512` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx512f")]`, which the dispatchers enter only
            // when `best_path`/`available_paths` found AVX-512F with
            // `is_x86_feature_detected!("avx512f")`, so the CPU has the instruction; the
            // intrinsic only works on registers.
            unsafe { _mm512_cmp_ps_mask::<_CMP_GT_OQ>(self.0, o.0) as u32 }
        }
        #[inline(always)]
        fn ge_bits(self, o: Avx512) -> u32 {
            // SAFETY: an `Avx512` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx512f")]`, which the dispatchers enter only
            // when `best_path`/`available_paths` found AVX-512F with
            // `is_x86_feature_detected!("avx512f")`, so the CPU has the instruction; the
            // intrinsic only works on registers.
            unsafe { _mm512_cmp_ps_mask::<_CMP_GE_OQ>(self.0, o.0) as u32 }
        }
        #[inline(always)]
        fn hmax(self) -> f32 {
            let mut l = [0.0f32; 16];
            // SAFETY: an `Avx512` is only constructed inside kernels compiled with
            // `#[target_feature(enable = "avx512f")]`, which the dispatchers enter only
            // when `best_path`/`available_paths` found AVX-512F with
            // `is_x86_feature_detected!("avx512f")`, so the CPU has the instruction; `l` is
            // a local `[f32; 16]`, exactly the 16 floats the unaligned store writes.
            unsafe { _mm512_storeu_ps(l.as_mut_ptr(), self.0) };
            l.iter().copied().fold(f32::MIN, Lanes::max)
        }
        const FAST_WINDOW: bool = true;
        #[inline(always)]
        fn window(self, hi: Avx512, k: usize) -> Avx512 {
            // `valignd` shifts by an immediate: one arm per shift, folded away where `k` is a
            // constant after the tap loop is unrolled.
            macro_rules! align {
                ($($k:literal)*) => {
                    match k {
                        0 => self,
                        $($k => {
                            // SAFETY: an `Avx512` is only constructed inside kernels compiled
                            // with `#[target_feature(enable = "avx512f")]` on a CPU found to
                            // have AVX-512F (`best_path`/`available_paths`), and `valignd` is
                            // AVX-512F; the intrinsics only work on registers.
                            unsafe {
                                Avx512(_mm512_castsi512_ps(_mm512_alignr_epi32::<$k>(
                                    _mm512_castps_si512(hi.0),
                                    _mm512_castps_si512(self.0),
                                )))
                            }
                        })*
                        16 => hi,
                        _ => panic!("Lanes::window: shift {k} of at most 16"),
                    }
                };
            }
            align!(1 2 3 4 5 6 7 8 9 10 11 12 13 14 15)
        }
    }
}

/// Which lanes a kernel runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Path {
    /// One lane: any CPU (and each loop's tail).
    Scalar,
    /// Four lanes, the x86-64 baseline.
    Sse2,
    /// Eight lanes, AVX2 (only after `is_x86_feature_detected!("avx2")`).
    Avx2,
    /// Sixteen lanes, AVX-512F (only after `is_x86_feature_detected!("avx512f")`).
    Avx512,
}

/// Every path this CPU can run, narrowest first (for tests that compare them).
pub fn available_paths() -> Vec<Path> {
    let mut paths = vec![Path::Scalar];
    #[cfg(target_arch = "x86_64")]
    {
        paths.push(Path::Sse2);
        if std::arch::is_x86_feature_detected!("avx2") {
            paths.push(Path::Avx2);
        }
        if std::arch::is_x86_feature_detected!("avx512f") {
            paths.push(Path::Avx512);
        }
    }
    paths
}

/// The widest path this CPU has. `AGV_SIMD=scalar|sse2|avx2` asks for a narrower one (for
/// comparing them; the results are the same bits).
pub fn best_path() -> Path {
    use std::sync::OnceLock;
    static BEST: OnceLock<Path> = OnceLock::new();
    *BEST.get_or_init(|| {
        let wanted = std::env::var("AGV_SIMD").ok();
        let limit = match wanted.as_deref() {
            Some("scalar") => Path::Scalar,
            Some("sse2") => Path::Sse2,
            Some("avx2") => Path::Avx2,
            _ => Path::Avx512,
        };
        #[cfg(target_arch = "x86_64")]
        {
            if limit >= Path::Avx512 && std::arch::is_x86_feature_detected!("avx512f") {
                return Path::Avx512;
            }
            if limit >= Path::Avx2 && std::arch::is_x86_feature_detected!("avx2") {
                return Path::Avx2;
            }
            if limit >= Path::Sse2 {
                return Path::Sse2;
            }
        }
        let _ = limit;
        Path::Scalar
    })
}

/// Eight flags a byte each (1 or 0) from the low eight bits of `bits`.
pub(crate) const BYTE_FLAGS: [u64; 256] = {
    let mut t = [0u64; 256];
    let mut i = 0;
    while i < 256 {
        let mut v = 0u64;
        let mut b = 0;
        while b < 8 {
            if i & (1 << b) != 0 {
                v |= 1 << (8 * b);
            }
            b += 1;
        }
        t[i] = v;
        i += 1;
    }
    t
};

/// Write `V::N` flags (1 or 0 a byte) from `bits` at `out`.
///
/// # Safety
/// `out..out + V::N` must be writable.
#[inline(always)]
pub(crate) unsafe fn store_flags<V: Lanes>(bits: u32, out: *mut u8) {
    if V::N >= 8 {
        for i in 0..V::N / 8 {
            let v = BYTE_FLAGS[((bits >> (8 * i)) & 0xff) as usize];
            // SAFETY: the caller guarantees V::N bytes at out.
            unsafe { (out.add(8 * i) as *mut u64).write_unaligned(v) };
        }
    } else {
        for i in 0..V::N {
            // SAFETY: as above.
            unsafe { *out.add(i) = ((bits >> i) & 1) as u8 };
        }
    }
}

/// A cache line of floats.
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Line([f32; 16]);

/// A float buffer that starts on a cache line, so that rows laid out at multiples of
/// [`LINE`] floats are aligned for every path's loads and stores (a 64-byte access that
/// straddles two lines costs two).
#[derive(Clone, Default)]
pub(crate) struct AlignedBuf {
    lines: Vec<Line>,
}

/// Floats to a cache line.
pub(crate) const LINE: usize = 16;

/// `n` rounded up to whole cache lines of floats.
pub(crate) fn round_to_line(n: usize) -> usize {
    n.div_ceil(LINE) * LINE
}

impl AlignedBuf {
    /// At least `n` floats (new ones zero).
    pub(crate) fn reserve_floats(&mut self, n: usize) {
        let lines = n.div_ceil(LINE);
        if self.lines.len() < lines {
            self.lines.resize(lines, Line([0.0; 16]));
        }
    }

    pub(crate) fn as_mut_slice(&mut self) -> &mut [f32] {
        let n = self.lines.len() * LINE;
        // SAFETY: `Line` is 16 f32 with no padding (repr(C), size 64 = 16 * 4), so the lines
        // are n contiguous, initialised floats.
        unsafe { std::slice::from_raw_parts_mut(self.lines.as_mut_ptr() as *mut f32, n) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every shift of every path's `window` against the load it stands for.
    fn windows_match_loads<V: Lanes>() {
        let row: Vec<f32> = (0..32).map(|i| (i as f32).mul_add(1.25, -3.0)).collect();
        for k in 0..=V::N {
            // SAFETY: the loads read 0 .. 2N <= 32 of `row` and the store writes N <= 16 of
            // `got`.
            let (got, want) = unsafe {
                let (lo, hi) = (V::load(row.as_ptr()), V::load(row.as_ptr().add(V::N)));
                let mut got = [0.0f32; 16];
                lo.window(hi, k).store(got.as_mut_ptr());
                (got, &row[k..k + V::N])
            };
            assert_eq!(&got[..V::N], want, "{} lanes, shift {k}", V::N);
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn windows_avx2() {
        windows_match_loads::<Avx2>()
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn windows_avx512() {
        windows_match_loads::<Avx512>()
    }

    #[test]
    fn every_window_is_the_shifted_load_on_every_path() {
        for path in available_paths() {
            match path {
                Path::Scalar => windows_match_loads::<f32>(),
                #[cfg(target_arch = "x86_64")]
                Path::Sse2 => windows_match_loads::<Sse2>(),
                // SAFETY: available_paths lists AVX2 only on a CPU that has it.
                #[cfg(target_arch = "x86_64")]
                Path::Avx2 => unsafe { windows_avx2() },
                // SAFETY: available_paths lists AVX-512 only on a CPU with AVX-512F.
                #[cfg(target_arch = "x86_64")]
                Path::Avx512 => unsafe { windows_avx512() },
                #[allow(unreachable_patterns)]
                _ => {}
            }
        }
    }
}
