//! AVX-512 versions of the LSTM cell passes, written with explicit vector operations.
//!
//! Why: the portable passes (`fused::math`, vectorised by the compiler) spend most of their time
//! in the five divisions per unit and step (`1 / (1 + e^-x)` and `1 - 2 / (e^2x + 1)`): a
//! 16-lane division issues once every few cycles, against two FMAs a cycle. Here the reciprocal
//! is `vrcp14ps` (14 bits) refined by one Newton step (about 2^-28 relative error, below f32's
//! precision), and the cell's gates, state and output are computed in one pass over a row instead
//! of seven. Everything is safe code: the operations are pulp's wrappers, which take the `V4`
//! token that proves the CPU has AVX-512.
//!
//! Each function returns `false` (and does nothing) when the hidden width is not a multiple
//! of 16; the portable pass is used then.

use core::arch::x86_64::{__m512, _CMP_LT_OQ};
use pulp::x86::V4;

const LOG2E: f32 = std::f32::consts::LOG2_E;
const ROUND: f32 = 12_582_912.0;
const ROUND_BITS: i32 = 0x4B40_0000;

#[derive(Clone, Copy)]
struct K(V4);

impl K {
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
    /// `a * b + c`.
    #[inline(always)]
    fn fma(self, a: __m512, b: __m512, c: __m512) -> __m512 {
        self.0.avx512f._mm512_fmadd_ps(a, b, c)
    }
    /// `c - a * b`.
    #[inline(always)]
    fn fnma(self, a: __m512, b: __m512, c: __m512) -> __m512 {
        self.0.avx512f._mm512_fnmadd_ps(a, b, c)
    }

    /// `e^x`, the same reduction and polynomial as [`super::math::exp`].
    #[inline(always)]
    fn exp(self, x: __m512) -> __m512 {
        let f = self.0.avx512f;
        let x = f._mm512_max_ps(f._mm512_min_ps(x, self.splat(88.0)), self.splat(-87.0));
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
        let bits = f._mm512_castps_si512(t);
        let e = f._mm512_add_epi32(f._mm512_sub_epi32(bits, f._mm512_set1_epi32(ROUND_BITS)), f._mm512_set1_epi32(127));
        self.mul(y, f._mm512_castsi512_ps(f._mm512_slli_epi32::<23>(e)))
    }

    /// `1 / a` to about 2^-28: `vrcp14ps` and one Newton step.
    #[inline(always)]
    fn recip(self, a: __m512) -> __m512 {
        let r = self.0.avx512f._mm512_rcp14_ps(a);
        let e = self.fnma(a, r, self.splat(1.0));
        self.fma(r, e, r)
    }

    #[inline(always)]
    fn sigmoid(self, x: __m512) -> __m512 {
        self.recip(self.add(self.splat(1.0), self.exp(self.sub(self.splat(0.0), x))))
    }

    /// [`super::math::tanh`]: the odd polynomial below |x| = 0.3, `1 - 2 / (e^2x + 1)` above.
    #[inline(always)]
    fn tanh(self, x: __m512) -> __m512 {
        let f = self.0.avx512f;
        let x2 = self.mul(x, x);
        let mut p = self.splat(62.0 / 2835.0);
        p = self.fma(p, x2, self.splat(-17.0 / 315.0));
        p = self.fma(p, x2, self.splat(2.0 / 15.0));
        p = self.fma(p, x2, self.splat(-1.0 / 3.0));
        let small = self.fma(self.mul(x, x2), p, x);
        let e = self.exp(self.add(x, x));
        let large = self.fnma(self.splat(2.0), self.recip(self.add(e, self.splat(1.0))), self.splat(1.0));
        let is_small = f._mm512_cmp_ps_mask::<_CMP_LT_OQ>(f._mm512_abs_ps(x), self.splat(0.3));
        f._mm512_mask_blend_ps(is_small, large, small)
    }
}

/// A row's four gate blocks i, f, g, o (`n` numbers each) as 16-lane vectors.
#[inline(always)]
fn gate_vectors(gates: &mut [f32], n: usize) -> [&mut [[f32; 16]]; 4] {
    let (gi, rest) = gates.split_at_mut(n);
    let (gf, rest) = rest.split_at_mut(n);
    let (gg, go) = rest.split_at_mut(n);
    [gi, gf, gg, go].map(|g| g.as_chunks_mut::<16>().0)
}

#[inline(always)]
fn load(a: &[f32; 16]) -> __m512 {
    pulp::cast(*a)
}

#[inline(always)]
fn store(a: &mut [f32; 16], v: __m512) {
    *a = pulp::cast(v);
}

/// Whether `n` numbers split into whole 16-lane vectors.
#[inline(always)]
fn fits(n: usize) -> bool {
    n.is_multiple_of(16)
}

struct TanhSlice<'a> {
    k: K,
    xs: &'a mut [f32],
}

impl pulp::WithSimd for TanhSlice<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let (body, tail) = self.xs.as_chunks_mut::<16>();
        for v in body {
            store(v, self.k.tanh(load(v)));
        }
        super::math::tanh_slice(tail);
    }
}

/// `tanh` in place (any length).
pub fn tanh_slice(v4: V4, xs: &mut [f32]) {
    pulp::Simd::vectorize(v4, TanhSlice { k: K(v4), xs });
}

struct CellForward<'a> {
    k: K,
    gates: &'a mut [f32],
    bias: &'a [f32],
    c_prev: &'a [f32],
    c: &'a mut [f32],
    tanh_c: &'a mut [f32],
    h: &'a mut [f32],
}

impl pulp::WithSimd for CellForward<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let k = self.k;
        let n = self.c.len();
        let [gi, gf, gg, go] = gate_vectors(self.gates, n);
        let b = |q: usize| self.bias[q * n..(q + 1) * n].as_chunks::<16>().0;
        let (bi, bf, bg, bo) = (b(0), b(1), b(2), b(3));
        let (cp, c, tc, h) = (
            self.c_prev.as_chunks::<16>().0,
            self.c.as_chunks_mut::<16>().0,
            self.tanh_c.as_chunks_mut::<16>().0,
            self.h.as_chunks_mut::<16>().0,
        );
        for j in 0..n / 16 {
            let i = k.sigmoid(k.add(load(&gi[j]), load(&bi[j])));
            let f = k.sigmoid(k.add(load(&gf[j]), load(&bf[j])));
            let g = k.tanh(k.add(load(&gg[j]), load(&bg[j])));
            let o = k.sigmoid(k.add(load(&go[j]), load(&bo[j])));
            store(&mut gi[j], i);
            store(&mut gf[j], f);
            store(&mut gg[j], g);
            store(&mut go[j], o);
            let cn = k.fma(f, load(&cp[j]), k.mul(i, g));
            let t = k.tanh(cn);
            store(&mut c[j], cn);
            store(&mut tc[j], t);
            store(&mut h[j], k.mul(o, t));
        }
    }
}

/// The LSTM cell on one row (see `fused::cell::cell_forward`); `false` when H is not a multiple of 16.
pub fn cell_forward(
    v4: V4,
    gates: &mut [f32],
    bias: &[f32],
    c_prev: &[f32],
    c: &mut [f32],
    tanh_c: &mut [f32],
    h: &mut [f32],
) -> bool {
    if !fits(c.len()) {
        return false;
    }
    pulp::Simd::vectorize(v4, CellForward { k: K(v4), gates, bias, c_prev, c, tanh_c, h });
    true
}

struct CellStep<'a> {
    k: K,
    gates: &'a [f32],
    c: &'a mut [f32],
    h: &'a mut [f32],
}

impl pulp::WithSimd for CellStep<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let k = self.k;
        let n = self.c.len();
        let g = |b: usize| self.gates[b * n..(b + 1) * n].as_chunks::<16>().0;
        let (gi, gf, gg, go) = (g(0), g(1), g(2), g(3));
        let (c, h) = (self.c.as_chunks_mut::<16>().0, self.h.as_chunks_mut::<16>().0);
        for j in 0..n / 16 {
            let i = k.sigmoid(load(&gi[j]));
            let f = k.sigmoid(load(&gf[j]));
            let gv = k.tanh(load(&gg[j]));
            let o = k.sigmoid(load(&go[j]));
            let cn = k.fma(f, load(&c[j]), k.mul(i, gv));
            store(&mut c[j], cn);
            store(&mut h[j], k.mul(o, k.tanh(cn)));
        }
    }
}

/// The inference cell on one row (see `fused::cell::cell_step`; the pre-activations are left as they
/// are); `false` when H is not a multiple of 16.
pub fn cell_step(v4: V4, gates: &[f32], c: &mut [f32], h: &mut [f32]) -> bool {
    if !fits(c.len()) {
        return false;
    }
    pulp::Simd::vectorize(v4, CellStep { k: K(v4), gates, c, h });
    true
}

struct CellBackward<'a> {
    k: K,
    gates: &'a mut [f32],
    c_prev: &'a [f32],
    tanh_c: &'a [f32],
    dh: &'a [f32],
    dc: &'a mut [f32],
}

impl pulp::WithSimd for CellBackward<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let k = self.k;
        let n = self.dc.len();
        let [gi, gf, gg, go] = gate_vectors(self.gates, n);
        let (cp, tc, dh, dc) = (
            self.c_prev.as_chunks::<16>().0,
            self.tanh_c.as_chunks::<16>().0,
            self.dh.as_chunks::<16>().0,
            self.dc.as_chunks_mut::<16>().0,
        );
        let one = k.splat(1.0);
        for j in 0..n / 16 {
            // All four activations are read before their slots take the gradients.
            let (i, f, gv, o) = (load(&gi[j]), load(&gf[j]), load(&gg[j]), load(&go[j]));
            let (t, dhv) = (load(&tc[j]), load(&dh[j]));
            // Total gradient of this step's cell state.
            let dcv = k.fma(k.mul(dhv, o), k.fnma(t, t, one), load(&dc[j]));
            store(&mut go[j], k.mul(k.mul(dhv, t), k.mul(o, k.sub(one, o))));
            store(&mut gi[j], k.mul(k.mul(dcv, gv), k.mul(i, k.sub(one, i))));
            store(&mut gg[j], k.mul(k.mul(dcv, i), k.fnma(gv, gv, one)));
            store(&mut gf[j], k.mul(k.mul(dcv, load(&cp[j])), k.mul(f, k.sub(one, f))));
            store(&mut dc[j], k.mul(dcv, f));
        }
    }
}

/// The backward of the cell on one row, in place (see `fused::cell::cell_backward`); `false` when H
/// is not a multiple of 16.
pub fn cell_backward(v4: V4, gates: &mut [f32], c_prev: &[f32], tanh_c: &[f32], dh: &[f32], dc: &mut [f32]) -> bool {
    if !fits(dc.len()) {
        return false;
    }
    pulp::Simd::vectorize(v4, CellBackward { k: K(v4), gates, c_prev, tanh_c, dh, dc });
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vector_activations_match_the_scalar_ones() {
        let Some(v4) = V4::try_new() else { return };
        let xs: Vec<f32> = (0..4096).map(|i| (i as f32 - 2048.0) * 0.013).collect();
        let mut t = xs.clone();
        tanh_slice(v4, &mut t);
        for (x, v) in xs.iter().zip(&t) {
            let want = (*x as f64).tanh();
            assert!(((*v as f64) - want).abs() <= 1e-6 * want.abs().max(1e-3), "tanh({x}) = {v}, want {want}");
        }
        // Sigmoid through the cell: with c_prev = 0, f and g drop out of c = i * g; check i directly.
        let n = 16;
        let mut gates: Vec<f32> = (0..4 * n).map(|j| (j as f32 - 32.0) * 0.7).collect();
        let pre = gates.clone();
        let (cp, mut c, mut tc, mut h) = (vec![0.5f32; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        assert!(cell_forward(v4, &mut gates, &[0.25; 64], &cp, &mut c, &mut tc, &mut h));
        // The bias (0.25 here) is added before the activation.
        for (a, x) in gates[..2 * n].iter().zip(&pre) {
            let want = 1.0 / (1.0 + (-(*x as f64 + 0.25)).exp());
            assert!(((*a as f64) - want).abs() <= 1e-6 * want, "sigmoid({x}) = {a}, want {want}");
        }
        assert!(!cell_forward(v4, &mut gates[..40], &[0.0; 40], &cp[..10], &mut c[..10], &mut tc[..10], &mut h[..10]));
    }
}
