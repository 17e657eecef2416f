//! Kalman filter predict and update on fixed-size matrices: Joseph-form covariance
//! update, Cholesky solves, innovation gating.
//!
//! Measurement convention: `z = H x + v`, `v ~ N(0, R)`, with `x` the error state
//! (estimate minus truth). The innovation is `nu = z - H x`, its covariance
//! `S = H P H^T + R`. An epoch is rejected when the normalized innovation
//! `sqrt(nu^T S^-1 nu)` exceeds the gate (Groves 2013, Ch. 17, innovation-based outlier
//! detection); the filter is then left untouched.

use nalgebra::{SMatrix, SVector};

/// A linearized measurement with `M` components on an `N`-state error vector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linearized<const M: usize, const N: usize> {
    /// Measured minus predicted (m, m/s, rad/s ...).
    pub z: SVector<f64, M>,
    /// Sensitivity of `z` to the error state.
    pub h: SMatrix<f64, M, N>,
    /// Measurement noise covariance.
    pub r: SMatrix<f64, M, M>,
}

/// What an update did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateOutcome<const M: usize> {
    /// Innovation `nu`.
    pub innovation: SVector<f64, M>,
    /// Diagonal of its covariance `S`.
    pub innovation_var: SVector<f64, M>,
    /// `sqrt(nu^T S^-1 nu)`.
    pub normalized: f64,
    /// `ln det S`: with `normalized` the epoch's term of the innovation log-likelihood,
    /// `-(M ln 2 pi + ln det S + nu^T S^-1 nu) / 2` (prediction-error decomposition,
    /// Harvey 1989, eq. 3.4.7). NaN when `S` is not positive definite.
    pub log_det_s: f64,
    /// Whether the update was applied.
    pub accepted: bool,
}

/// Error-state estimate and covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kalman<const N: usize> {
    /// Error-state estimate.
    pub x: SVector<f64, N>,
    /// Its covariance.
    pub p: SMatrix<f64, N, N>,
}

impl<const N: usize> Kalman<N> {
    /// A filter with zero estimate and diagonal covariance `sd^2`.
    pub fn new(sd: &SVector<f64, N>) -> Self {
        Self {
            x: SVector::zeros(),
            p: SMatrix::from_diagonal(&sd.component_mul(sd)),
        }
    }

    /// Time update: `x = Phi x`, `P = Phi P Phi^T + Q_d`, symmetrized.
    #[inline]
    pub fn predict(&mut self, phi: &SMatrix<f64, N, N>, qd: &SMatrix<f64, N, N>) {
        self.x = phi * self.x;
        self.p = phi * self.p * phi.transpose() + qd;
        self.symmetrize();
    }

    fn symmetrize(&mut self) {
        self.p = (self.p + self.p.transpose()) * 0.5;
    }

    /// Measurement update with gate `gate` on the normalized innovation (`f64::INFINITY`
    /// accepts everything). `S` is factored by Cholesky; a non-positive-definite `S`
    /// rejects the epoch.
    pub fn update<const M: usize>(&mut self, m: &Linearized<M, N>, gate: f64) -> UpdateOutcome<M> {
        let nu = m.z - m.h * self.x;
        let ph_t = self.p * m.h.transpose();
        let s = m.h * ph_t + m.r;
        let s = (s + s.transpose()) * 0.5;
        let mut out = UpdateOutcome {
            innovation: nu,
            innovation_var: s.diagonal(),
            normalized: f64::INFINITY,
            log_det_s: f64::NAN,
            accepted: false,
        };
        let Some(chol) = s.cholesky() else {
            return out;
        };
        out.normalized = nu.dot(&chol.solve(&nu)).max(0.0).sqrt();
        out.log_det_s = 2.0 * chol.l_dirty().diagonal().iter().map(|d| d.ln()).sum::<f64>();
        if !(out.normalized <= gate) {
            return out;
        }
        // K = P H^T S^-1, from S K^T = H P.
        let k = chol.solve(&ph_t.transpose()).transpose();
        self.x += k * nu;
        let i_kh = SMatrix::<f64, N, N>::identity() - k * m.h;
        self.p = i_kh * self.p * i_kh.transpose() + k * m.r * k.transpose();
        self.symmetrize();
        out.accepted = true;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector2};

    #[test]
    fn scalar_update_is_the_weighted_mean() {
        let mut k = Kalman::<1>::new(&SVector::from([2.0]));
        let m = Linearized::<1, 1> {
            z: SVector::from([1.0]),
            h: SMatrix::from([[1.0]]),
            r: SMatrix::from([[4.0]]),
        };
        let out = k.update(&m, f64::INFINITY);
        assert!(out.accepted);
        // Prior 0 +- 2, measurement 1 +- 2: mean 0.5, variance 2.
        assert!((k.x[0] - 0.5).abs() < 1e-15 && (k.p[(0, 0)] - 2.0).abs() < 1e-15);
        assert!((out.normalized - 1.0 / 8f64.sqrt()).abs() < 1e-15);
        // S = P + R = 4 + 4.
        assert!((out.log_det_s - 8f64.ln()).abs() < 1e-14);
    }

    #[test]
    fn joseph_update_keeps_p_symmetric_positive_definite() {
        let mut k = Kalman::<2> {
            x: Vector2::zeros(),
            p: Matrix2::new(4.0, 1.9, 1.9, 1.0),
        };
        for i in 0..100 {
            let m = Linearized::<1, 2> {
                z: SVector::from([0.1 * i as f64]),
                h: SMatrix::from_row_slice(&[1.0, 0.5]),
                r: SMatrix::from([[1e-12]]),
            };
            k.update(&m, f64::INFINITY);
            assert_eq!(k.p, k.p.transpose());
            assert!(k.p.cholesky().is_some() || k.p.determinant().abs() < 1e-20);
            assert!(k.p[(0, 0)] >= 0.0 && k.p[(1, 1)] >= 0.0);
        }
    }

    #[test]
    fn gate_rejects_outliers_and_leaves_the_filter_alone() {
        let mut k = Kalman::<1>::new(&SVector::from([0.1]));
        let before = k;
        let m = Linearized::<1, 1> {
            z: SVector::from([10.0]),
            h: SMatrix::from([[1.0]]),
            r: SMatrix::from([[0.01]]),
        };
        let out = k.update(&m, 5.0);
        assert!(!out.accepted && out.normalized > 5.0);
        assert_eq!(k, before);
    }

    #[test]
    fn predict_propagates_covariance() {
        let mut k = Kalman::<2>::new(&Vector2::new(1.0, 0.0));
        let phi = Matrix2::new(1.0, 1.0, 0.0, 1.0);
        k.predict(&phi, &Matrix2::zeros());
        k.predict(&Matrix2::new(1.0, 0.0, 1.0, 1.0), &Matrix2::identity());
        assert!((k.p - Matrix2::new(2.0, 1.0, 1.0, 2.0)).norm() < 1e-15);
    }
}
