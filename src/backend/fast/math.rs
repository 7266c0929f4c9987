//! Elementwise functions written so that loops over slices of them vectorise: `exp` by range
//! reduction to `2^k e^r` and a degree-7 polynomial (within 2 ulp of the correctly rounded value
//! over the range the network meets), and SiLU and the sigmoid built on it. The reference backend
//! calls the platform's `exp`; the difference is the named tolerance `FAST` of the tests. Each is
//! generic over the instruction set, so that its polynomial is fused multiply-adds where the
//! set has them (the convolution epilogue's SiLU is as many instructions as a short GEMM).

use super::isa::Isa;

const LOG2_E: f32 = std::f32::consts::LOG2_E;
/// ln 2 split in two so that `k ln 2` is exact in f32 for the `k` that occur.
const LN2_HI: f32 = 0.693_145_75;
const LN2_LO: f32 = 1.428_606_8e-6;
/// 1.5 * 2^23: adding and subtracting it rounds an f32 to the nearest integer.
const ROUND: f32 = 12_582_912.0;

/// `e^x`, saturating below -87.3 (to about 1e-38) and above 88.3 (to about 2e38): no infinities
/// for finite `x`. Branch-free, min/max and integer bit operations only, so loops vectorise.
#[inline(always)]
#[allow(clippy::manual_clamp)] // max/min map NaN to the lower bound, where clamp would keep it: exp stays finite
pub fn exp<I: Isa>(x: f32) -> f32 {
    let x = x.max(-87.3).min(88.3);
    // kf = k + 1.5 * 2^23 for the integer k nearest x log2(e): k sits in kf's low mantissa bits.
    let kf = I::mul_add(x, LOG2_E, ROUND);
    let k = kf - ROUND;
    let r = I::mul_add(-k, LN2_LO, I::mul_add(-k, LN2_HI, x));
    let p = 1.0 / 5040.0;
    let p = I::mul_add(p, r, 1.0 / 720.0);
    let p = I::mul_add(p, r, 1.0 / 120.0);
    let p = I::mul_add(p, r, 1.0 / 24.0);
    let p = I::mul_add(p, r, 1.0 / 6.0);
    let p = I::mul_add(p, r, 0.5);
    let p = I::mul_add(p, r, 1.0);
    let p = I::mul_add(p, r, 1.0);
    // 2^k from its exponent bits: (k + 127) << 23, k in [-126, 127] after the clamp.
    let two_k = f32::from_bits(kf.to_bits().wrapping_sub(ROUND.to_bits()).wrapping_add(127) << 23);
    p * two_k
}

/// `x * sigmoid(x)`.
#[inline(always)]
pub fn silu<I: Isa>(x: f32) -> f32 {
    x / (1.0 + exp::<I>(-x))
}

/// `1 / (1 + e^-x)`.
#[inline(always)]
pub fn sigmoid<I: Isa>(x: f32) -> f32 {
    1.0 / (1.0 + exp::<I>(-x))
}

#[cfg(test)]
mod tests {
    use crate::backend::fast::isa::Baseline;

    fn exp(x: f32) -> f32 {
        super::exp::<Baseline>(x)
    }
    fn silu(x: f32) -> f32 {
        super::silu::<Baseline>(x)
    }
    fn sigmoid(x: f32) -> f32 {
        super::sigmoid::<Baseline>(x)
    }

    #[test]
    fn exp_is_within_two_ulp_of_the_platform_exp() {
        let mut worst = 0.0f64;
        let mut x = -87.0f32;
        while x < 88.0 {
            let (got, want) = (exp(x) as f64, (x as f64).exp());
            worst = worst.max(((got - want) / want).abs());
            x += 0.0137;
        }
        assert!(worst < 2.5e-7, "worst relative error {worst}");
        assert_eq!(exp(-200.0), exp(-87.3));
        assert!(exp(200.0).is_finite() && silu(-200.0).abs() < 1e-30 && sigmoid(200.0) == 1.0);
        assert!((silu(1.0) - 0.731_058_6).abs() < 1e-7);
    }
}
