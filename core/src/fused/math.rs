//! Branch-free `exp`, `sigmoid` and `tanh` that the compiler vectorises (the libm calls do not
//! vectorise, and they took about a third of a hand-written LSTM's time: the figure is in
//! BENCHMARKS.md).
//! Accurate to a few f32 ulps: relative error below 1e-6 against f64 on the whole range.

const LOG2E: f32 = std::f32::consts::LOG2_E;
/// 1.5 * 2^23: adding it rounds to an integer and leaves that integer in the low mantissa bits.
const ROUND: f32 = 12_582_912.0;
const ROUND_BITS: u32 = 0x4B40_0000;

/// `e^x` for `x` clamped to [-87, 88] (Cephes' `expf` polynomial after range reduction).
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    let x = x.clamp(-87.0, 88.0);
    let t = x * LOG2E + ROUND;
    let n = t - ROUND;
    let r = x - n * 0.693_359_4 - n * -2.121_944_4e-4;
    let mut p = 1.987_569_1e-4f32;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 0.5;
    let y = p * r * r + r + 1.0;
    // 2^n built in the exponent field: n + 127, where the bits of `t` hold n offset by ROUND.
    let scale = f32::from_bits(t.to_bits().wrapping_sub(ROUND_BITS).wrapping_add(127) << 23);
    y * scale
}

/// `1 / (1 + e^-x)`.
#[inline(always)]
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp(-x))
}

/// `tanh(x)`: an odd Taylor polynomial near 0 (where `1 - 2 / (e^2x + 1)` loses digits),
/// that formula elsewhere.
#[inline(always)]
pub fn tanh(x: f32) -> f32 {
    let x2 = x * x;
    let mut p = 62.0f32 / 2835.0;
    p = p * x2 - 17.0 / 315.0;
    p = p * x2 + 2.0 / 15.0;
    p = p * x2 - 1.0 / 3.0;
    let small = x + x * x2 * p;
    let large = 1.0 - 2.0 / (exp(2.0 * x) + 1.0);
    if x.abs() < 0.3 { small } else { large }
}

/// `sigmoid` in place.
#[inline(always)]
pub fn sigmoid_slice(xs: &mut [f32]) {
    for x in xs {
        *x = sigmoid(*x);
    }
}

/// `tanh` in place.
#[inline(always)]
pub fn tanh_slice(xs: &mut [f32]) {
    for x in xs {
        *x = tanh(*x);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f32, b: f64) -> f64 {
        ((a as f64 - b) / b.abs().max(1e-30)).abs()
    }

    #[test]
    fn accurate_against_f64() {
        let mut worst = [0.0f64; 3];
        let mut x = -30.0f64;
        while x < 30.0 {
            let xf = x as f32;
            let xd = xf as f64;
            worst[0] = worst[0].max(rel(exp(xf), xd.exp()));
            worst[1] = worst[1].max(rel(sigmoid(xf), 1.0 / (1.0 + (-xd).exp())));
            if xd != 0.0 {
                worst[2] = worst[2].max(rel(tanh(xf), xd.tanh()));
            }
            x += 0.000_731;
        }
        assert!(worst.iter().all(|w| *w < 1e-6), "worst relative errors {worst:?}");
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!(tanh(50.0), 1.0);
        assert_eq!(tanh(-50.0), -1.0);
        assert!(sigmoid(-200.0).max(0.0) < 1e-37);
        assert!(exp(-200.0) >= 0.0 && exp(200.0).is_finite());
    }
}
