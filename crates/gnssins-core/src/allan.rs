//! Overlapping Allan deviation of a rate series (IEEE Std 952-1997, Annex C; NIST SP 1065,
//! eq. 11): the series `y` sampled at `tau0 = 1 / rate` is integrated to the phase
//! `x_0 = 0`, `x_k = tau0 sum_{i<k} (y_i - mean y)`, and for an averaging factor `m`
//!
//! `sigma^2(m tau0) = sum_{i=0}^{n-1} (x_{i+2m} - 2 x_{i+m} + x_i)^2 / (2 n (m tau0)^2)`,
//! `n = N + 1 - 2m`,
//!
//! every start `i` used (overlapping). The mean is removed before the sum, as common
//! practice, so that the phase stays small; it does not change the deviation.

/// One point of an Allan deviation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AllanPoint {
    /// Averaging factor `m` (samples per cluster).
    pub m: usize,
    /// Cluster time `m tau0` (s).
    pub tau_s: f64,
    /// Overlapping Allan deviation (the unit of `y`).
    pub adev: f64,
    /// Number of second differences summed.
    pub n: usize,
}

/// The phase of `y` (`N + 1` values, mean removed), as in the module docs.
fn phase(y: &[f64], tau0: f64) -> Vec<f64> {
    let mean = y.iter().sum::<f64>() / y.len().max(1) as f64;
    let mut x = Vec::with_capacity(y.len() + 1);
    x.push(0.0);
    let mut acc = 0.0;
    for v in y {
        acc += v - mean;
        x.push(acc * tau0);
    }
    x
}

/// The overlapping Allan deviation of the rates `y` at `rate_hz` for each averaging factor
/// in `factors` that leaves at least two second differences (others are left out), in
/// the order given.
pub fn overlapping_allan(y: &[f64], rate_hz: f64, factors: &[usize]) -> Vec<AllanPoint> {
    let tau0 = 1.0 / rate_hz;
    let x = phase(y, tau0);
    factors
        .iter()
        .filter_map(|&m| {
            if m == 0 || x.len() <= 2 * m + 1 {
                return None;
            }
            let n = x.len() - 2 * m;
            let mut s = 0.0;
            for i in 0..n {
                let v = x[i + 2 * m] - 2.0 * x[i + m] + x[i];
                s += v * v;
            }
            let tau = m as f64 * tau0;
            Some(AllanPoint {
                m,
                tau_s: tau,
                adev: (s / (2.0 * n as f64)).sqrt() / tau,
                n,
            })
        })
        .collect()
}

/// Octave-spaced averaging factors 1, 2, 4, ... for `samples` values (up to the largest
/// power of two not above `samples + 1`).
pub fn octave_factors(samples: usize) -> Vec<usize> {
    let mut out = Vec::new();
    let mut m = 1usize;
    while m <= samples + 1 {
        out.push(m);
        m *= 2;
    }
    out
}

/// Every averaging factor 1, 2, ..., `samples` ("all tau"; the work grows with the square
/// of the record: for short records).
pub fn all_factors(samples: usize) -> Vec<usize> {
    (1..=samples).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn white_noise_gives_n_over_sqrt_tau() {
        // A deterministic white sequence (an LCG mapped to +-1) of sd 1 at 100 Hz:
        // sigma_A(tau) = sd sqrt(tau0 / tau) within the estimator's scatter.
        let mut state = 12345u64;
        let y: Vec<f64> = (0..200_000)
            .map(|_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                if state >> 63 == 1 {
                    1.0
                } else {
                    -1.0
                }
            })
            .collect();
        let pts = overlapping_allan(&y, 100.0, &[1, 10, 100]);
        for p in &pts {
            let want = (0.01 / p.tau_s).sqrt();
            assert!((p.adev / want - 1.0).abs() < 0.05, "{p:?} want {want}");
        }
    }

    #[test]
    fn a_constant_and_a_ramp_have_no_and_a_known_deviation() {
        let c = vec![3.0; 1000];
        assert!(overlapping_allan(&c, 10.0, &[1, 5])
            .iter()
            .all(|p| p.adev.abs() < 1e-12));
        // y_k = a k: every cluster mean rises by a m between neighbours, sigma = a m / sqrt 2.
        let a = 0.01;
        let r: Vec<f64> = (0..1000).map(|k| a * k as f64).collect();
        for p in overlapping_allan(&r, 10.0, &[1, 7, 50]) {
            let want = a * p.m as f64 / 2f64.sqrt();
            assert!((p.adev - want).abs() < 1e-9 * want, "{p:?} want {want}");
        }
    }

    #[test]
    fn factors_that_leave_too_few_differences_are_left_out() {
        let y = vec![1.0, 2.0, 0.5, 1.5, 1.0];
        let m: Vec<usize> = overlapping_allan(&y, 1.0, &[0, 1, 2, 3]).iter().map(|p| p.m).collect();
        assert_eq!(m, vec![1, 2]);
        assert_eq!(octave_factors(5), vec![1, 2, 4]);
        assert_eq!(all_factors(3), vec![1, 2, 3]);
    }
}
