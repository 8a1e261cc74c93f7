//! The pair loops' SIMD lanes: one trait ([`Lanes`]) that the pair arithmetic of both
//! passes is written in, and two widths of it.
//!
//! - `F8`: 8 lanes of f32 in an AVX register, with fused multiply-adds; used where the
//!   CPU has AVX2 and FMA (a runtime check, [`for_each_layer`]), compiled a second time
//!   with AVX-512's 32 registers for AMD CPUs that have AVX-512F and VL (the same
//!   results; [`amd`] says why AMD's only).
//! - `wide::f32x4`: 4 lanes in an SSE register, without fusion (x86_64's baseline, and
//!   other CPUs).
//!
//! The two round differently (fused multiply-adds, and the lanes' sums added in another
//! order), so a run's results depend on which the CPU takes; for one CPU they do not
//! depend on the thread count.

use crate::kernel::{Kernel, KernelLanes};
use crate::neighbors::Grid;
use crate::Real;
use glam::{Vec3A, Vec4};
use std::ops::{AddAssign, Neg};
use wide::f32x4;

/// Lane-parallel f32 arithmetic: lane `l` of every value belongs to the pair of lane `l`.
/// `splat` and the arithmetic operators come from [`KernelLanes`], the kernels' own.
pub(super) trait Lanes: KernelLanes + Neg<Output = Self> + AddAssign {
    /// The lane count.
    const N: usize;
    #[inline(always)]
    fn zero() -> Self {
        Self::splat(0.0)
    }
    fn sqrt(self) -> Self;
    /// `self * b + c`, with one rounding where the width fuses it.
    fn mul_add(self, b: Self, c: Self) -> Self;
    /// `c - self * b`, with one rounding where the width fuses it.
    fn neg_mul_add(self, b: Self, c: Self) -> Self;
    /// The kernel's `grad_over_r` per lane.
    fn grad_over_r<K: Kernel>(kernel: K, r: Self) -> Self;
    /// The kernel's Laplacian per lane.
    fn laplacian<K: Kernel>(kernel: K, r: Self) -> Self;
    /// Lane `l` is `f(l)`.
    fn gather(f: impl Fn(usize) -> Real) -> Self;
    /// Lane `l` of `(x, y, z)` holds the components of `f(l)`.
    fn gather3(f: impl Fn(usize) -> Vec3A) -> [Self; 3];
    /// Lane `l` of `(x, y, z, w)` holds the components of `f(l)`.
    fn gather4(f: impl Fn(usize) -> Vec4) -> [Self; 4];
    /// Calls `f(l, lane l of (x, y, z))` for each `l < count`, in order.
    fn scatter3(v: [Self; 3], count: usize, f: impl FnMut(usize, Vec3A));
    /// Calls `f(l, lane l)` for each `l < count`, in order.
    fn for_each_lane(self, count: usize, f: impl FnMut(usize, Real));
    /// Adds lane `l` of the 16 values `v` to the 16 floats at `f(l)`, for `l < count`.
    ///
    /// # Safety
    /// Each `f(l)` must point to 16 floats that nothing else accesses meanwhile.
    unsafe fn scatter_add16(v: &[Self; 16], count: usize, f: impl FnMut(usize) -> *mut Real);
    /// The lanes of each of 16 values added up, in an order fixed by the width.
    fn sum16(v: &[Self; 16]) -> [Real; 16];
    /// The lanes added up, in an order fixed by the width.
    fn lane_sum(self) -> Real;
    /// `N` floats from `p`.
    ///
    /// # Safety
    /// `p` must point to `N` readable floats.
    unsafe fn load(p: *const Real) -> Self;
    /// Bit `l` set where lane `l` of `self` is below that of `b`.
    fn lt_bits(self, b: Self) -> u32;
}

impl Lanes for f32x4 {
    const N: usize = 4;
    #[inline(always)]
    fn sqrt(self) -> Self {
        f32x4::sqrt(self)
    }
    #[inline(always)]
    fn mul_add(self, b: Self, c: Self) -> Self {
        self * b + c
    }
    #[inline(always)]
    fn neg_mul_add(self, b: Self, c: Self) -> Self {
        c - self * b
    }
    #[inline(always)]
    fn grad_over_r<K: Kernel>(kernel: K, r: Self) -> Self {
        kernel.grad_over_r4(r)
    }
    #[inline(always)]
    fn laplacian<K: Kernel>(kernel: K, r: Self) -> Self {
        kernel.laplacian4(r)
    }
    #[inline(always)]
    fn gather(f: impl Fn(usize) -> Real) -> Self {
        f32x4::new(std::array::from_fn(f))
    }
    #[inline(always)]
    fn gather3(f: impl Fn(usize) -> Vec3A) -> [Self; 3] {
        let v: [f32x4; 4] = std::array::from_fn(|l| f32x4::new(f(l).extend(0.0).to_array()));
        let [a, b, c, _] = f32x4::transpose(v);
        [a, b, c]
    }
    #[inline(always)]
    fn gather4(f: impl Fn(usize) -> Vec4) -> [Self; 4] {
        f32x4::transpose(std::array::from_fn(|l| f32x4::new(f(l).to_array())))
    }
    #[inline(always)]
    fn scatter3(v: [Self; 3], count: usize, mut f: impl FnMut(usize, Vec3A)) {
        let out = f32x4::transpose([v[0], v[1], v[2], f32x4::ZERO]);
        for (l, v) in out.iter().enumerate().take(count) {
            f(l, Vec3A::from_vec4(glam::Vec4::from_array(v.to_array())));
        }
    }
    #[inline(always)]
    fn for_each_lane(self, count: usize, mut f: impl FnMut(usize, Real)) {
        for (l, &v) in self.to_array().iter().enumerate().take(count) {
            f(l, v);
        }
    }
    #[inline(always)]
    unsafe fn scatter_add16(v: &[Self; 16], count: usize, mut f: impl FnMut(usize) -> *mut Real) {
        // Lane l of each group of four rows, as one vector per neighbour and group.
        let t: [[f32x4; 4]; 4] =
            std::array::from_fn(|b| f32x4::transpose(std::array::from_fn(|r| v[4 * b + r])));
        for l in 0..count {
            let p = f(l) as *mut f32x4;
            for (b, t) in t.iter().enumerate() {
                // SAFETY: 16 floats at p (the caller's contract), 4 vectors; unaligned
                // access is fine for the read-modify-write of a copy.
                unsafe {
                    let q = p.add(b);
                    q.write_unaligned(q.read_unaligned() + t[l]);
                }
            }
        }
    }
    #[inline(always)]
    fn sum16(v: &[Self; 16]) -> [Real; 16] {
        let mut out = [0.0; 16];
        for b in 0..4 {
            let [l0, l1, l2, l3] = f32x4::transpose(std::array::from_fn(|r| v[4 * b + r]));
            out[4 * b..4 * b + 4].copy_from_slice(&((l0 + l2) + (l1 + l3)).to_array());
        }
        out
    }
    #[inline(always)]
    fn lane_sum(self) -> Real {
        let v = self.to_array();
        (v[0] + v[2]) + (v[1] + v[3])
    }
    #[inline(always)]
    unsafe fn load(p: *const Real) -> Self {
        // SAFETY: 4 readable floats at p (the caller's contract).
        unsafe { (p as *const f32x4).read_unaligned() }
    }
    #[inline(always)]
    fn lt_bits(self, b: Self) -> u32 {
        use wide::CmpLt;
        self.cmp_lt(b).move_mask() as u32
    }
}

/// 8 lanes in an AVX register. Every method runs AVX2/FMA instructions: values of this
/// type are made only inside `run_layer`, which [`for_each_layer`] enters after
/// checking that the CPU has both, and every method is inlined into it.
#[cfg(target_arch = "x86_64")]
mod avx {
    use super::{Kernel, KernelLanes, Lanes, Real, Vec3A, Vec4};
    use std::arch::x86_64::*;
    use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub};
    use wide::f32x4;

    #[derive(Clone, Copy)]
    #[repr(transparent)]
    pub(in crate::passes) struct F8(__m256);

    // SAFETY (every `unsafe` block of this module): AVX2 and FMA are present (the type's
    // contract above); memory accesses are stated where they occur.
    macro_rules! binop {
        ($tr:ident, $f:ident, $op:ident) => {
            impl $tr for F8 {
                type Output = F8;
                #[inline(always)]
                fn $f(self, b: F8) -> F8 {
                    unsafe { F8($op(self.0, b.0)) }
                }
            }
        };
    }
    binop!(Add, add, _mm256_add_ps);
    binop!(Sub, sub, _mm256_sub_ps);
    binop!(Mul, mul, _mm256_mul_ps);
    binop!(Div, div, _mm256_div_ps);

    impl Neg for F8 {
        type Output = F8;
        #[inline(always)]
        fn neg(self) -> F8 {
            unsafe { F8(_mm256_xor_ps(self.0, _mm256_set1_ps(-0.0))) }
        }
    }
    // The kernels' branch-free forms on all 8 lanes at once (each lane as on 4).
    impl KernelLanes for F8 {
        #[inline(always)]
        fn splat(v: Real) -> Self {
            unsafe { F8(_mm256_set1_ps(v)) }
        }
        #[inline(always)]
        fn lt_select(self, b: Self, yes: Self, no: Self) -> Self {
            unsafe {
                let mask = _mm256_cmp_ps::<_CMP_LT_OQ>(self.0, b.0);
                F8(_mm256_blendv_ps(no.0, yes.0, mask))
            }
        }
    }
    impl AddAssign for F8 {
        #[inline(always)]
        fn add_assign(&mut self, b: F8) {
            *self = *self + b;
        }
    }

    #[inline(always)]
    fn halves(v: F8) -> [f32x4; 2] {
        // SAFETY: as above; __m128 and f32x4 are both one SSE register.
        unsafe {
            let lo = _mm256_castps256_ps128(v.0);
            let hi = _mm256_extractf128_ps::<1>(v.0);
            [
                std::mem::transmute::<__m128, f32x4>(lo),
                std::mem::transmute::<__m128, f32x4>(hi),
            ]
        }
    }

    /// `lo` and `hi` as the two halves of one register.
    #[inline(always)]
    fn pair(lo: Vec3A, hi: Vec3A) -> __m256 {
        unsafe { _mm256_set_m128(__m128::from(hi), __m128::from(lo)) }
    }

    /// [`pair`] of two `Vec4`s.
    #[inline(always)]
    fn pair4(lo: Vec4, hi: Vec4) -> __m256 {
        unsafe { _mm256_set_m128(__m128::from(hi), __m128::from(lo)) }
    }

    /// Rows `(a, b, c, d)` of four lanes each, in both 128-bit halves, to columns.
    #[inline(always)]
    fn transpose4(r: [__m256; 4]) -> [__m256; 4] {
        unsafe {
            let t0 = _mm256_unpacklo_ps(r[0], r[1]);
            let t1 = _mm256_unpackhi_ps(r[0], r[1]);
            let t2 = _mm256_unpacklo_ps(r[2], r[3]);
            let t3 = _mm256_unpackhi_ps(r[2], r[3]);
            [
                _mm256_shuffle_ps::<0x44>(t0, t2),
                _mm256_shuffle_ps::<0xEE>(t0, t2),
                _mm256_shuffle_ps::<0x44>(t1, t3),
                _mm256_shuffle_ps::<0xEE>(t1, t3),
            ]
        }
    }

    /// Eight rows of eight to columns: `out[l][k] = r[k][l]`.
    #[inline(always)]
    fn transpose8(r: &[F8]) -> [__m256; 8] {
        let a = transpose4([r[0].0, r[1].0, r[2].0, r[3].0]);
        let b = transpose4([r[4].0, r[5].0, r[6].0, r[7].0]);
        unsafe {
            [
                _mm256_permute2f128_ps::<0x20>(a[0], b[0]),
                _mm256_permute2f128_ps::<0x20>(a[1], b[1]),
                _mm256_permute2f128_ps::<0x20>(a[2], b[2]),
                _mm256_permute2f128_ps::<0x20>(a[3], b[3]),
                _mm256_permute2f128_ps::<0x31>(a[0], b[0]),
                _mm256_permute2f128_ps::<0x31>(a[1], b[1]),
                _mm256_permute2f128_ps::<0x31>(a[2], b[2]),
                _mm256_permute2f128_ps::<0x31>(a[3], b[3]),
            ]
        }
    }

    /// `p[0..8] += lo`, `p[8..16] += hi`.
    ///
    /// # Safety
    /// 16 floats at `p`, accessed by nothing else meanwhile.
    #[inline(always)]
    unsafe fn add16(p: *mut Real, lo: __m256, hi: __m256) {
        unsafe {
            _mm256_storeu_ps(p, _mm256_add_ps(_mm256_loadu_ps(p), lo));
            let p = p.add(8);
            _mm256_storeu_ps(p, _mm256_add_ps(_mm256_loadu_ps(p), hi));
        }
    }

    impl Lanes for F8 {
        const N: usize = 8;
        #[inline(always)]
        fn sqrt(self) -> Self {
            unsafe { F8(_mm256_sqrt_ps(self.0)) }
        }
        #[inline(always)]
        fn mul_add(self, b: Self, c: Self) -> Self {
            unsafe { F8(_mm256_fmadd_ps(self.0, b.0, c.0)) }
        }
        #[inline(always)]
        fn neg_mul_add(self, b: Self, c: Self) -> Self {
            unsafe { F8(_mm256_fnmadd_ps(self.0, b.0, c.0)) }
        }
        #[inline(always)]
        fn grad_over_r<K: Kernel>(kernel: K, r: Self) -> Self {
            kernel.grad_over_r_lanes(r)
        }
        #[inline(always)]
        fn laplacian<K: Kernel>(kernel: K, r: Self) -> Self {
            kernel.laplacian_lanes(r)
        }
        #[inline(always)]
        fn gather(f: impl Fn(usize) -> Real) -> Self {
            unsafe {
                F8(_mm256_setr_ps(
                    f(0),
                    f(1),
                    f(2),
                    f(3),
                    f(4),
                    f(5),
                    f(6),
                    f(7),
                ))
            }
        }
        #[inline(always)]
        fn gather3(f: impl Fn(usize) -> Vec3A) -> [Self; 3] {
            let [x, y, z, _] = transpose4([
                pair(f(0), f(4)),
                pair(f(1), f(5)),
                pair(f(2), f(6)),
                pair(f(3), f(7)),
            ]);
            [F8(x), F8(y), F8(z)]
        }
        #[inline(always)]
        fn gather4(f: impl Fn(usize) -> Vec4) -> [Self; 4] {
            let [x, y, z, w] = transpose4([
                pair4(f(0), f(4)),
                pair4(f(1), f(5)),
                pair4(f(2), f(6)),
                pair4(f(3), f(7)),
            ]);
            [F8(x), F8(y), F8(z), F8(w)]
        }
        #[inline(always)]
        fn scatter3(v: [Self; 3], count: usize, mut f: impl FnMut(usize, Vec3A)) {
            let r = unsafe { transpose4([v[0].0, v[1].0, v[2].0, _mm256_setzero_ps()]) };
            let lane = |l: usize| unsafe {
                Vec3A::from(if l < 4 {
                    _mm256_castps256_ps128(r[l])
                } else {
                    _mm256_extractf128_ps::<1>(r[l - 4])
                })
            };
            // A whole group with constant lane numbers, so that `r` stays in registers.
            if count == 8 {
                for l in 0..8 {
                    f(l, lane(l));
                }
            } else {
                for l in 0..count {
                    f(l, lane(l));
                }
            }
        }
        #[inline(always)]
        fn for_each_lane(self, count: usize, mut f: impl FnMut(usize, Real)) {
            let mut a = [0.0; 8];
            unsafe { _mm256_storeu_ps(a.as_mut_ptr(), self.0) };
            for (l, &v) in a.iter().enumerate().take(count) {
                f(l, v);
            }
        }
        #[inline(always)]
        unsafe fn scatter_add16(
            v: &[Self; 16],
            count: usize,
            mut f: impl FnMut(usize) -> *mut Real,
        ) {
            let lo = transpose8(&v[..8]);
            let hi = transpose8(&v[8..]);
            // A whole group with constant lane numbers, so that `lo` and `hi` stay in
            // registers. SAFETY: 16 floats at each f(l) (the caller's contract).
            if count == 8 {
                for l in 0..8 {
                    unsafe { add16(f(l), lo[l], hi[l]) };
                }
            } else {
                for l in 0..count {
                    unsafe { add16(f(l), lo[l], hi[l]) };
                }
            }
        }
        #[inline(always)]
        fn sum16(v: &[Self; 16]) -> [Real; 16] {
            let mut h = [f32x4::ZERO; 16];
            for k in 0..16 {
                let [lo, hi] = halves(v[k]);
                h[k] = lo + hi;
            }
            <f32x4 as Lanes>::sum16(&h)
        }
        #[inline(always)]
        fn lane_sum(self) -> Real {
            let [lo, hi] = halves(self);
            (lo + hi).lane_sum()
        }
        #[inline(always)]
        unsafe fn load(p: *const Real) -> Self {
            // SAFETY: 8 readable floats at p (the caller's contract).
            unsafe { F8(_mm256_loadu_ps(p)) }
        }
        #[inline(always)]
        fn lt_bits(self, b: Self) -> u32 {
            unsafe { _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(self.0, b.0)) as u32 }
        }
    }

    /// Runs layer `z` of `pass` on [`F8`], compiled for AVX2 and FMA. `LayerPass::run` and
    /// everything it calls that touches an `F8` are `#[inline(always)]` (closures
    /// included), so that they are inlined here and the `F8` methods become single
    /// instructions (a function or closure left out of line could not inline them).
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub(in crate::passes) unsafe fn run_layer<P: super::LayerPass>(pass: &P, z: usize) {
        pass.run::<F8>(z)
    }

    /// [`run_layer`] compiled for AVX-512F and VL as well: the same 8-lane instructions,
    /// in their EVEX encoding, with 32 vector registers instead of AVX2's 16. Pass 1 holds
    /// 16 lane accumulators per particle, which AVX2 keeps on the stack; here they stay in
    /// registers (measured: 0.90-0.92x the step at 2 threads, 0.94x at 1; the same sums to
    /// the bit, since every operation is the same intrinsic and nothing is contracted).
    ///
    /// # Safety
    /// The CPU must have AVX2, FMA, AVX-512F and AVX-512VL.
    #[target_feature(enable = "avx2,fma,avx512f,avx512vl")]
    pub(in crate::passes) unsafe fn run_layer_evex<P: super::LayerPass>(pass: &P, z: usize) {
        pass.run::<F8>(z)
    }

    #[cfg(test)]
    mod tests {
        use super::*;
        use crate::kernel::{CubicSpline, WendlandC2};

        /// The kernels on 8 lanes against the scalar forms, lane by lane, across both
        /// pieces, the support edge and r = 0: exactly the same values (the scalar forms
        /// are the kernels crate's reference). Where the CPU lacks AVX2 and FMA the 8-lane
        /// forms never run; the 4-lane ones are checked against the scalar forms in the
        /// kernels crate.
        #[test]
        fn eight_lane_kernels_equal_the_scalar_ones() {
            if !(is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")) {
                return;
            }
            check::<CubicSpline>();
            check::<WendlandC2>();
        }

        fn check<K: Kernel>() {
            let k = K::new(0.37);
            for i in 0..=100 {
                let r: [Real; 8] = std::array::from_fn(|l| (i as Real + l as Real / 8.0) * 0.0085);
                let mut g = [0.0; 8];
                let mut lap = [0.0; 8];
                // SAFETY: the CPU has AVX2 and FMA (checked by the caller).
                unsafe {
                    let v = F8(_mm256_loadu_ps(r.as_ptr()));
                    _mm256_storeu_ps(g.as_mut_ptr(), F8::grad_over_r(k, v).0);
                    _mm256_storeu_ps(lap.as_mut_ptr(), F8::laplacian(k, v).0);
                }
                for l in 0..8 {
                    assert_eq!(g[l], k.grad_over_r(r[l]), "grad at r = {}", r[l]);
                    assert_eq!(lap[l], k.laplacian(r[l]), "laplacian at r = {}", r[l]);
                }
            }
        }
    }
}

/// Whether the CPU is AMD's: the AVX-512 build of the 8-lane passes is used only there.
/// Measured: 0.90-0.92x the AVX2 build's step on an AMD EPYC of family 26 (Zen 5); on the
/// Intel Xeon of 2026-12-16 the same kind of build ran 1.3x slower (docs/tradeoff.md,
/// "Third round", under heavy load; not measured since. A likely cause: the compiler
/// vectorises the lists' decoding over 512-bit registers in that build, and such
/// instructions lower an Intel core's clock), so Intel CPUs keep the AVX2 build.
#[cfg(target_arch = "x86_64")]
fn amd() -> bool {
    static AMD: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *AMD.get_or_init(|| {
        // SAFETY: CPUID exists on every x86_64 CPU; leaf 0 gives the vendor string.
        #[allow(unused_unsafe)]
        let id = unsafe { std::arch::x86_64::__cpuid(0) };
        let vendor: Vec<u8> = [id.ebx, id.edx, id.ecx]
            .iter()
            .flat_map(|r| r.to_le_bytes())
            .collect();
        vendor == b"AuthenticAMD"
    })
}

/// The instruction sets [`for_each_layer`] may run a pass on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Width {
    /// The widest the CPU has: 8 lanes with AVX-512's registers, else with AVX2, else 4.
    Widest,
    /// At most 8 lanes on AVX2 and FMA, without AVX-512 (where the CPU has them).
    #[cfg_attr(not(test), allow(dead_code))]
    Avx2,
    /// 4 lanes (SSE) on any CPU.
    #[cfg_attr(not(test), allow(dead_code))]
    Four,
}

#[cfg(test)]
thread_local! {
    /// Tests set this to run [`for_each_layer`] on a narrower instruction set than the
    /// CPU's widest (read on the calling thread, before the layers are handed out).
    pub(super) static WIDTH: std::cell::Cell<Width> = const { std::cell::Cell::new(Width::Widest) };
}

/// One z layer of a pass ([`for_each_layer`]), for any lane width.
pub(super) trait LayerPass: Sync {
    /// The pass over the particles of layer `z`; must be `#[inline(always)]`, so that it
    /// compiles into the caller's instruction set.
    fn run<L: Lanes>(&self, z: usize);
}

/// Runs `pass` over every non-empty layer of `grid`, each layer after its adjacent
/// layers of a lower colour ([`super::schedule::run_layers`]; the sums as with one colour
/// at a time), one task per layer, on the widest instruction set the CPU has ([`Width`]).
pub(super) fn for_each_layer<P: LayerPass>(grid: &Grid, pass: &P) {
    #[cfg(test)]
    let width = WIDTH.with(|w| w.get());
    #[cfg(not(test))]
    let width = Width::Widest;
    #[cfg(target_arch = "x86_64")]
    let (avx2, evex) = {
        use std::arch::is_x86_feature_detected as has;
        let avx2 = width != Width::Four && has!("avx2") && has!("fma");
        (
            avx2,
            avx2 && width == Width::Widest && has!("avx512f") && has!("avx512vl") && amd(),
        )
    };
    super::schedule::run_layers(grid, |z| {
        #[cfg(target_arch = "x86_64")]
        {
            if evex {
                // SAFETY: the CPU has AVX2, FMA, AVX-512F and AVX-512VL (checked above).
                return unsafe { avx::run_layer_evex(pass, z) };
            }
            if avx2 {
                // SAFETY: the CPU has AVX2 and FMA (checked above).
                return unsafe { avx::run_layer(pass, z) };
            }
        }
        let _ = width;
        pass.run::<f32x4>(z)
    });
}
