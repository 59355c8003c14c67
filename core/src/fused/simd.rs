//! The LSTM cell passes written with explicit vector operations, for AVX-512 (16 lanes) and for
//! AVX2 with FMA (8 lanes): one generic body per pass over the `Lanes` of either instruction set.
//!
//! Why: the portable passes (`fused::math`, vectorised by the compiler) spend most of their time
//! in the five divisions per unit and step (`1 / (1 + e^-x)` and `1 - 2 / (e^2x + 1)`): a vector
//! division issues once every few cycles, against two FMAs a cycle. Here the reciprocal is the
//! hardware estimate (`vrcp14ps`, 14 bits; `vrcpps`, 12 bits) refined by one Newton step (about
//! 2^-28 and 2^-22 relative error), and the cell's gates, state and output are computed in one
//! pass over a row instead of seven. Everything is safe code: the operations are pulp's wrappers,
//! which take the `V4` or `V3` token that proves the CPU has the instructions.
//!
//! Each function returns `false` (and does nothing) when the hidden width is not a multiple of
//! the vector width; the portable pass is used then.

use core::arch::x86_64::{__m256, __m512, _CMP_LT_OQ};
use pulp::x86::{V3, V4};

const LOG2E: f32 = std::f32::consts::LOG2_E;
const ROUND: f32 = 12_582_912.0;
const ROUND_BITS: i32 = 0x4B40_0000;

/// The instruction set a pass runs on, with the token that proves the CPU has it.
#[derive(Debug, Clone, Copy)]
pub enum Isa {
    /// 16 lanes (`avx512f`).
    Avx512(V4),
    /// 8 lanes (`avx2` and `fma`).
    Avx2(V3),
}

impl Isa {
    /// The vector passes of `isa`, or `None` for the portable ones or a CPU that lacks it.
    pub fn of(isa: super::isa::InstructionSet) -> Option<Isa> {
        use super::isa::InstructionSet;
        match isa {
            InstructionSet::Avx512 => V4::try_new().map(Isa::Avx512),
            InstructionSet::Avx2 => V3::try_new().map(Isa::Avx2),
            InstructionSet::Portable => None,
        }
    }

    /// Every instruction set this CPU has, widest first (the tests check each).
    #[cfg(test)]
    fn all() -> Vec<Isa> {
        V4::try_new().map(Isa::Avx512).into_iter().chain(V3::try_new().map(Isa::Avx2)).collect()
    }

    /// Floats per vector.
    fn width(self) -> usize {
        match self {
            Isa::Avx512(_) => K512::LANES,
            Isa::Avx2(_) => K256::LANES,
        }
    }
}

/// The vector operations the passes are written in, for one instruction set.
trait Lanes: Copy {
    /// A vector of floats.
    type V: Copy;
    /// The floats of one vector in memory, `[f32; LANES]`.
    type Chunk: Copy;
    /// Floats per vector.
    const LANES: usize;
    fn chunks(s: &[f32]) -> &[Self::Chunk];
    fn chunks_mut(s: &mut [f32]) -> &mut [Self::Chunk];
    fn load(a: &Self::Chunk) -> Self::V;
    fn store(a: &mut Self::Chunk, v: Self::V);
    fn splat(self, v: f32) -> Self::V;
    fn add(self, a: Self::V, b: Self::V) -> Self::V;
    fn sub(self, a: Self::V, b: Self::V) -> Self::V;
    fn mul(self, a: Self::V, b: Self::V) -> Self::V;
    /// `a * b + c`.
    fn fma(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// `c - a * b`.
    fn fnma(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// `x` clamped to `[lo, hi]`.
    fn clamp(self, x: Self::V, lo: f32, hi: f32) -> Self::V;
    /// `y * 2^n`, where `t = n + ROUND` holds the integer `n` in its low mantissa bits.
    fn scale_by_rounded(self, y: Self::V, t: Self::V) -> Self::V;
    /// The hardware's estimate of `1 / a` (12 bits or better).
    fn recip_estimate(self, a: Self::V) -> Self::V;
    /// `small` where `|x| < bound`, else `large`.
    fn select_small(self, x: Self::V, bound: f32, small: Self::V, large: Self::V) -> Self::V;

    /// `e^x`, the same reduction and polynomial as [`super::math::exp`].
    #[inline(always)]
    fn exp(self, x: Self::V) -> Self::V {
        let x = self.clamp(x, -87.0, 88.0);
        let t = self.fma(x, self.splat(LOG2E), self.splat(ROUND));
        let n = self.sub(t, self.splat(ROUND));
        let r = self.fnma(n, self.splat(0.693_359_4), x);
        let r = self.fnma(n, self.splat(-2.121_944_4e-4), r);
        let mut p = self.splat(1.987_569_1e-4);
        p = self.fma(p, r, self.splat(1.398_199_9e-3));
        p = self.fma(p, r, self.splat(8.333_452e-3));
        p = self.fma(p, r, self.splat(4.166_579_6e-2));
        p = self.fma(p, r, self.splat(1.666_666_5e-1));
        p = self.fma(p, r, self.splat(0.5));
        let y = self.add(self.fma(self.mul(p, r), r, r), self.splat(1.0));
        self.scale_by_rounded(y, t)
    }

    /// `1 / a`: the estimate and one Newton step, which squares its relative error (2^-28 from
    /// `vrcp14ps`, 2^-22 from `vrcpps`).
    #[inline(always)]
    fn recip(self, a: Self::V) -> Self::V {
        let r = self.recip_estimate(a);
        let e = self.fnma(a, r, self.splat(1.0));
        self.fma(r, e, r)
    }

    #[inline(always)]
    fn sigmoid(self, x: Self::V) -> Self::V {
        self.recip(self.add(self.splat(1.0), self.exp(self.sub(self.splat(0.0), x))))
    }

    /// [`super::math::tanh`]: the odd polynomial below |x| = 0.3, `1 - 2 / (e^2x + 1)` above.
    #[inline(always)]
    fn tanh(self, x: Self::V) -> Self::V {
        let x2 = self.mul(x, x);
        let mut p = self.splat(62.0 / 2835.0);
        p = self.fma(p, x2, self.splat(-17.0 / 315.0));
        p = self.fma(p, x2, self.splat(2.0 / 15.0));
        p = self.fma(p, x2, self.splat(-1.0 / 3.0));
        let small = self.fma(self.mul(x, x2), p, x);
        let e = self.exp(self.add(x, x));
        let large = self.fnma(self.splat(2.0), self.recip(self.add(e, self.splat(1.0))), self.splat(1.0));
        self.select_small(x, 0.3, small, large)
    }
}

#[derive(Clone, Copy)]
struct K512(V4);

impl Lanes for K512 {
    type V = __m512;
    type Chunk = [f32; 16];
    const LANES: usize = 16;
    #[inline(always)]
    fn chunks(s: &[f32]) -> &[[f32; 16]] {
        s.as_chunks::<16>().0
    }
    #[inline(always)]
    fn chunks_mut(s: &mut [f32]) -> &mut [[f32; 16]] {
        s.as_chunks_mut::<16>().0
    }
    #[inline(always)]
    fn load(a: &[f32; 16]) -> __m512 {
        pulp::cast(*a)
    }
    #[inline(always)]
    fn store(a: &mut [f32; 16], v: __m512) {
        *a = pulp::cast(v);
    }
    #[inline(always)]
    fn splat(self, v: f32) -> __m512 {
        self.0.avx512f._mm512_set1_ps(v)
    }
    #[inline(always)]
    fn add(self, a: __m512, b: __m512) -> __m512 {
        self.0.avx512f._mm512_add_ps(a, b)
    }
    #[inline(always)]
    fn sub(self, a: __m512, b: __m512) -> __m512 {
        self.0.avx512f._mm512_sub_ps(a, b)
    }
    #[inline(always)]
    fn mul(self, a: __m512, b: __m512) -> __m512 {
        self.0.avx512f._mm512_mul_ps(a, b)
    }
    #[inline(always)]
    fn fma(self, a: __m512, b: __m512, c: __m512) -> __m512 {
        self.0.avx512f._mm512_fmadd_ps(a, b, c)
    }
    #[inline(always)]
    fn fnma(self, a: __m512, b: __m512, c: __m512) -> __m512 {
        self.0.avx512f._mm512_fnmadd_ps(a, b, c)
    }
    #[inline(always)]
    fn clamp(self, x: __m512, lo: f32, hi: f32) -> __m512 {
        let f = self.0.avx512f;
        f._mm512_max_ps(f._mm512_min_ps(x, self.splat(hi)), self.splat(lo))
    }
    #[inline(always)]
    fn scale_by_rounded(self, y: __m512, t: __m512) -> __m512 {
        let f = self.0.avx512f;
        let bits = f._mm512_castps_si512(t);
        let e = f._mm512_add_epi32(f._mm512_sub_epi32(bits, f._mm512_set1_epi32(ROUND_BITS)), f._mm512_set1_epi32(127));
        self.mul(y, f._mm512_castsi512_ps(f._mm512_slli_epi32::<23>(e)))
    }
    #[inline(always)]
    fn recip_estimate(self, a: __m512) -> __m512 {
        self.0.avx512f._mm512_rcp14_ps(a)
    }
    #[inline(always)]
    fn select_small(self, x: __m512, bound: f32, small: __m512, large: __m512) -> __m512 {
        let f = self.0.avx512f;
        let is_small = f._mm512_cmp_ps_mask::<_CMP_LT_OQ>(f._mm512_abs_ps(x), self.splat(bound));
        f._mm512_mask_blend_ps(is_small, large, small)
    }
}

#[derive(Clone, Copy)]
struct K256(V3);

impl Lanes for K256 {
    type V = __m256;
    type Chunk = [f32; 8];
    const LANES: usize = 8;
    #[inline(always)]
    fn chunks(s: &[f32]) -> &[[f32; 8]] {
        s.as_chunks::<8>().0
    }
    #[inline(always)]
    fn chunks_mut(s: &mut [f32]) -> &mut [[f32; 8]] {
        s.as_chunks_mut::<8>().0
    }
    #[inline(always)]
    fn load(a: &[f32; 8]) -> __m256 {
        pulp::cast(*a)
    }
    #[inline(always)]
    fn store(a: &mut [f32; 8], v: __m256) {
        *a = pulp::cast(v);
    }
    #[inline(always)]
    fn splat(self, v: f32) -> __m256 {
        self.0.avx._mm256_set1_ps(v)
    }
    #[inline(always)]
    fn add(self, a: __m256, b: __m256) -> __m256 {
        self.0.avx._mm256_add_ps(a, b)
    }
    #[inline(always)]
    fn sub(self, a: __m256, b: __m256) -> __m256 {
        self.0.avx._mm256_sub_ps(a, b)
    }
    #[inline(always)]
    fn mul(self, a: __m256, b: __m256) -> __m256 {
        self.0.avx._mm256_mul_ps(a, b)
    }
    #[inline(always)]
    fn fma(self, a: __m256, b: __m256, c: __m256) -> __m256 {
        self.0.fma._mm256_fmadd_ps(a, b, c)
    }
    #[inline(always)]
    fn fnma(self, a: __m256, b: __m256, c: __m256) -> __m256 {
        self.0.fma._mm256_fnmadd_ps(a, b, c)
    }
    #[inline(always)]
    fn clamp(self, x: __m256, lo: f32, hi: f32) -> __m256 {
        let f = self.0.avx;
        f._mm256_max_ps(f._mm256_min_ps(x, self.splat(hi)), self.splat(lo))
    }
    #[inline(always)]
    fn scale_by_rounded(self, y: __m256, t: __m256) -> __m256 {
        let (f, i) = (self.0.avx, self.0.avx2);
        let bits = f._mm256_castps_si256(t);
        let e = i._mm256_add_epi32(i._mm256_sub_epi32(bits, f._mm256_set1_epi32(ROUND_BITS)), f._mm256_set1_epi32(127));
        self.mul(y, f._mm256_castsi256_ps(i._mm256_slli_epi32::<23>(e)))
    }
    #[inline(always)]
    fn recip_estimate(self, a: __m256) -> __m256 {
        self.0.avx._mm256_rcp_ps(a)
    }
    #[inline(always)]
    fn select_small(self, x: __m256, bound: f32, small: __m256, large: __m256) -> __m256 {
        let f = self.0.avx;
        let abs = f._mm256_andnot_ps(self.splat(-0.0), x);
        let is_small = f._mm256_cmp_ps::<_CMP_LT_OQ>(abs, self.splat(bound));
        f._mm256_blendv_ps(large, small, is_small)
    }
}

/// Runs the pass `op` (built with the lanes `k` of `isa`) with the instruction set's target
/// features enabled.
macro_rules! on {
    ($isa:expr, $k:ident => $op:expr) => {
        match $isa {
            Isa::Avx512(v4) => {
                let $k = K512(v4);
                pulp::Simd::vectorize(v4, $op)
            }
            Isa::Avx2(v3) => {
                let $k = K256(v3);
                pulp::Simd::vectorize(v3, $op)
            }
        }
    };
}

/// A row's four gate blocks i, f, g, o (`n` numbers each) as vectors.
#[inline(always)]
fn gate_vectors<K: Lanes>(gates: &mut [f32], n: usize) -> [&mut [K::Chunk]; 4] {
    let (gi, rest) = gates.split_at_mut(n);
    let (gf, rest) = rest.split_at_mut(n);
    let (gg, go) = rest.split_at_mut(n);
    [gi, gf, gg, go].map(|g| K::chunks_mut(g))
}

struct TanhSlice<'a, K> {
    k: K,
    xs: &'a mut [f32],
}

impl<K: Lanes> pulp::WithSimd for TanhSlice<'_, K> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let whole = self.xs.len() / K::LANES * K::LANES;
        for v in K::chunks_mut(self.xs) {
            K::store(v, self.k.tanh(K::load(v)));
        }
        super::math::tanh_slice(&mut self.xs[whole..]);
    }
}

/// `tanh` in place (any length).
pub fn tanh_slice(isa: Isa, xs: &mut [f32]) {
    on!(isa, k => TanhSlice { k, xs })
}

struct CellForward<'a, K> {
    k: K,
    gates: &'a mut [f32],
    bias: &'a [f32],
    c_prev: &'a [f32],
    c: &'a mut [f32],
    tanh_c: &'a mut [f32],
    h: &'a mut [f32],
}

impl<K: Lanes> pulp::WithSimd for CellForward<'_, K> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let k = self.k;
        let n = self.c.len();
        let [gi, gf, gg, go] = gate_vectors::<K>(self.gates, n);
        let b = |q: usize| K::chunks(&self.bias[q * n..(q + 1) * n]);
        let (bi, bf, bg, bo) = (b(0), b(1), b(2), b(3));
        let (cp, c, tc, h) =
            (K::chunks(self.c_prev), K::chunks_mut(self.c), K::chunks_mut(self.tanh_c), K::chunks_mut(self.h));
        for j in 0..c.len() {
            let i = k.sigmoid(k.add(K::load(&gi[j]), K::load(&bi[j])));
            let f = k.sigmoid(k.add(K::load(&gf[j]), K::load(&bf[j])));
            let g = k.tanh(k.add(K::load(&gg[j]), K::load(&bg[j])));
            let o = k.sigmoid(k.add(K::load(&go[j]), K::load(&bo[j])));
            K::store(&mut gi[j], i);
            K::store(&mut gf[j], f);
            K::store(&mut gg[j], g);
            K::store(&mut go[j], o);
            let cn = k.fma(f, K::load(&cp[j]), k.mul(i, g));
            let t = k.tanh(cn);
            K::store(&mut c[j], cn);
            K::store(&mut tc[j], t);
            K::store(&mut h[j], k.mul(o, t));
        }
    }
}

/// The LSTM cell on one row (see `fused::cell::cell_forward`); `false` when H is not a multiple
/// of the vector width.
pub fn cell_forward(
    isa: Isa,
    gates: &mut [f32],
    bias: &[f32],
    c_prev: &[f32],
    c: &mut [f32],
    tanh_c: &mut [f32],
    h: &mut [f32],
) -> bool {
    if !c.len().is_multiple_of(isa.width()) {
        return false;
    }
    on!(isa, k => CellForward { k, gates, bias, c_prev, c, tanh_c, h });
    true
}

struct CellStep<'a, K> {
    k: K,
    gates: &'a [f32],
    c: &'a mut [f32],
    h: &'a mut [f32],
}

impl<K: Lanes> pulp::WithSimd for CellStep<'_, K> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let k = self.k;
        let n = self.c.len();
        let g = |b: usize| K::chunks(&self.gates[b * n..(b + 1) * n]);
        let (gi, gf, gg, go) = (g(0), g(1), g(2), g(3));
        let (c, h) = (K::chunks_mut(self.c), K::chunks_mut(self.h));
        for j in 0..c.len() {
            let i = k.sigmoid(K::load(&gi[j]));
            let f = k.sigmoid(K::load(&gf[j]));
            let gv = k.tanh(K::load(&gg[j]));
            let o = k.sigmoid(K::load(&go[j]));
            let cn = k.fma(f, K::load(&c[j]), k.mul(i, gv));
            K::store(&mut c[j], cn);
            K::store(&mut h[j], k.mul(o, k.tanh(cn)));
        }
    }
}

/// The inference cell on one row (see `fused::cell::cell_step`; the pre-activations are left as they
/// are); `false` when H is not a multiple of the vector width.
pub fn cell_step(isa: Isa, gates: &[f32], c: &mut [f32], h: &mut [f32]) -> bool {
    if !c.len().is_multiple_of(isa.width()) {
        return false;
    }
    on!(isa, k => CellStep { k, gates, c, h });
    true
}

struct CellBackward<'a, K> {
    k: K,
    gates: &'a mut [f32],
    c_prev: &'a [f32],
    tanh_c: &'a [f32],
    dh: &'a [f32],
    dc: &'a mut [f32],
}

impl<K: Lanes> pulp::WithSimd for CellBackward<'_, K> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let k = self.k;
        let n = self.dc.len();
        let [gi, gf, gg, go] = gate_vectors::<K>(self.gates, n);
        let (cp, tc, dh, dc) =
            (K::chunks(self.c_prev), K::chunks(self.tanh_c), K::chunks(self.dh), K::chunks_mut(self.dc));
        let one = k.splat(1.0);
        for j in 0..dc.len() {
            // All four activations are read before their slots take the gradients.
            let (i, f, gv, o) = (K::load(&gi[j]), K::load(&gf[j]), K::load(&gg[j]), K::load(&go[j]));
            let (t, dhv) = (K::load(&tc[j]), K::load(&dh[j]));
            // Total gradient of this step's cell state.
            let dcv = k.fma(k.mul(dhv, o), k.fnma(t, t, one), K::load(&dc[j]));
            K::store(&mut go[j], k.mul(k.mul(dhv, t), k.mul(o, k.sub(one, o))));
            K::store(&mut gi[j], k.mul(k.mul(dcv, gv), k.mul(i, k.sub(one, i))));
            K::store(&mut gg[j], k.mul(k.mul(dcv, i), k.fnma(gv, gv, one)));
            K::store(&mut gf[j], k.mul(k.mul(dcv, K::load(&cp[j])), k.mul(f, k.sub(one, f))));
            K::store(&mut dc[j], k.mul(dcv, f));
        }
    }
}

/// The backward of the cell on one row, in place (see `fused::cell::cell_backward`); `false` when H
/// is not a multiple of the vector width.
pub fn cell_backward(isa: Isa, gates: &mut [f32], c_prev: &[f32], tanh_c: &[f32], dh: &[f32], dc: &mut [f32]) -> bool {
    if !dc.len().is_multiple_of(isa.width()) {
        return false;
    }
    on!(isa, k => CellBackward { k, gates, c_prev, tanh_c, dh, dc });
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each instruction set this CPU has (AVX-512 and AVX2 on the machines here with AVX-512,
    /// AVX2 alone on the others) against f64: tanh to 1e-6 relative, sigmoid to 1e-6 relative.
    #[test]
    fn vector_activations_match_the_scalar_ones() {
        let isas = Isa::all();
        assert!(!isas.is_empty() || !std::is_x86_feature_detected!("avx2"), "AVX2 detected, but no Isa");
        for isa in isas {
            // 4096 + 5: the tail past the last whole vector takes the portable pass.
            let xs: Vec<f32> = (0..4101).map(|i| (i as f32 - 2048.0) * 0.013).collect();
            let mut t = xs.clone();
            tanh_slice(isa, &mut t);
            for (x, v) in xs.iter().zip(&t) {
                let want = (*x as f64).tanh();
                let err = ((*v as f64) - want).abs();
                assert!(err <= 1e-6 * want.abs().max(1e-3), "{isa:?}: tanh({x}) = {v}, want {want}");
            }
            // Sigmoid through the cell: with c_prev = 0, f and g drop out of c = i * g; check i directly.
            let n = 16;
            let mut gates: Vec<f32> = (0..4 * n).map(|j| (j as f32 - 32.0) * 0.7).collect();
            let pre = gates.clone();
            let (cp, mut c, mut tc, mut h) = (vec![0.5f32; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
            assert!(cell_forward(isa, &mut gates, &[0.25; 64], &cp, &mut c, &mut tc, &mut h));
            // The bias (0.25 here) is added before the activation.
            for (a, x) in gates[..2 * n].iter().zip(&pre) {
                let want = 1.0 / (1.0 + (-(*x as f64 + 0.25)).exp());
                assert!(((*a as f64) - want).abs() <= 1e-6 * want, "{isa:?}: sigmoid({x}) = {a}, want {want}");
            }
            // A width that is no whole number of vectors is left to the portable pass.
            // Sized from the vector width, so the check holds for 8 and 16 lanes alike.
            let w = isa.width() + 2;
            let (mut g, b, cp) = (vec![0.1f32; 4 * w], vec![0.0f32; 4 * w], vec![0.5f32; w]);
            let (mut c, mut tc, mut h, mut dc) = (vec![0.0f32; w], vec![0.0f32; w], vec![0.0f32; w], vec![0.0f32; w]);
            assert!(!cell_forward(isa, &mut g, &b, &cp, &mut c, &mut tc, &mut h), "{isa:?}: forward of width {w}");
            assert!(!cell_step(isa, &g, &mut c, &mut h), "{isa:?}: step of width {w}");
            assert!(!cell_backward(isa, &mut g, &cp, &tc, &h, &mut dc), "{isa:?}: backward of width {w}");
            assert!(g.iter().all(|v| *v == 0.1) && c.iter().all(|v| *v == 0.0), "{isa:?}: a refused pass wrote");
        }
    }

    /// The cell's forward, inference step and backward on each instruction set against the
    /// portable passes of `fused::cell` (division-exact) on the same row: to 1e-6 relative.
    #[test]
    fn vector_cell_passes_match_the_portable_ones() {
        let n = 32;
        let row = |seed: u32, len: usize, scale: f32| -> Vec<f32> {
            (0..len)
                .map(|j| ((j as u32).wrapping_mul(2_654_435_761) ^ seed) % 1000)
                .map(|u| u as f32 / 500.0 - 1.0)
                .map(|v| v * scale)
                .collect()
        };
        let close = |what: &str, isa: Isa, got: &[f32], want: &[f32]| {
            for (j, (g, w)) in got.iter().zip(want).enumerate() {
                assert!((g - w).abs() <= 1e-6 * w.abs().max(1.0), "{isa:?}: {what}[{j}] = {g}, want {w}");
            }
        };
        for isa in Isa::all() {
            let (pre, bias, cp) = (row(1, 4 * n, 4.0), row(2, 4 * n, 0.5), row(3, n, 2.0));
            let (mut gv, mut c, mut tc, mut h) = (pre.clone(), vec![0.0; n], vec![0.0; n], vec![0.0; n]);
            let (mut gp, mut c2, mut tc2, mut h2) = (pre.clone(), vec![0.0; n], vec![0.0; n], vec![0.0; n]);
            assert!(cell_forward(isa, &mut gv, &bias, &cp, &mut c, &mut tc, &mut h));
            super::super::cell::cell_forward(&mut gp, &bias, &cp, &mut c2, &mut tc2, &mut h2);
            for (what, a, b) in [("activations", &gv, &gp), ("c", &c, &c2), ("tanh c", &tc, &tc2), ("h", &h, &h2)] {
                close(what, isa, a, b);
            }
            let (dh, dc0) = (row(4, n, 1.0), row(5, n, 1.0));
            let (mut gb, mut dc) = (gv.clone(), dc0.clone());
            let (mut gb2, mut dc2) = (gp.clone(), dc0);
            assert!(cell_backward(isa, &mut gb, &cp, &tc, &dh, &mut dc));
            super::super::cell::cell_backward(&mut gb2, &cp, &tc2, &dh, &mut dc2);
            close("gate gradients", isa, &gb, &gb2);
            close("dc", isa, &dc, &dc2);
            let (mut cs, mut hs, mut cs2, mut hs2) = (cp.clone(), vec![0.0; n], cp.clone(), vec![0.0; n]);
            let mut g2 = pre.clone();
            assert!(cell_step(isa, &pre, &mut cs, &mut hs));
            super::super::cell::cell_step(&mut g2, &mut cs2, &mut hs2);
            close("step c", isa, &cs, &cs2);
            close("step h", isa, &hs, &hs2);
        }
    }
}
