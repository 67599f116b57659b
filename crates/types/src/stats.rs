//! Small statistics the stages share: the median, the standard normal's and χ²'s quantiles
//! (closed-form approximations accurate far beyond what a significance level needs).

/// The median of `v` (the mean of the middle two for an even count; `v` is sorted in place);
/// `None` when `v` is empty.
pub fn median(v: &mut [f64]) -> Option<f64> {
    v.sort_unstable_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(v[n / 2]),
        _ => Some(0.5 * (v[n / 2 - 1] + v[n / 2])),
    }
}

/// The median of `χ²_ν / ν` (Wilson-Hilferty: `(1 − 2/(9ν))³`).
pub fn chi2_median_ratio(dof: usize) -> f64 {
    let k = dof.max(1) as f64;
    (1.0 - 2.0 / (9.0 * k)).powi(3)
}

/// The upper `α` quantile of `χ²_ν` (Wilson-Hilferty).
pub fn chi2_quantile(dof: usize, alpha: f64) -> f64 {
    let k = dof.max(1) as f64;
    let z = normal_quantile_upper(alpha);
    let c = 2.0 / (9.0 * k);
    k * (1.0 - c + z * c.sqrt()).powi(3).max(0.0)
}

/// `z` with `P(N(0,1) > z) = α` (Acklam's rational approximation, relative error < 1.2e-9).
pub fn normal_quantile_upper(alpha: f64) -> f64 {
    let p = (1.0 - alpha).clamp(1e-300, 1.0 - 1e-16);
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let low = 0.02425;
    if p < low {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - low {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_and_chi2_quantiles_match_tables() {
        // Tables: z_{0.05} = 1.644854, z_{0.001} = 3.090232, z_{1e-6} = 4.753424;
        // χ²_{10}(0.05) = 18.307, χ²_{100}(0.001) = 149.449.
        for (a, z) in [(0.05, 1.644_854), (0.001, 3.090_232), (1e-6, 4.753_424)] {
            let got = normal_quantile_upper(a);
            assert!((got - z).abs() < 1e-5, "z({a}) = {got}, table {z}");
        }
        assert!((chi2_quantile(10, 0.05) - 18.307).abs() < 0.05);
        assert!((chi2_quantile(100, 0.001) - 149.449).abs() < 0.3);
    }
}
