//! Kalman filter predict and update on fixed-size matrices: Joseph-form covariance
//! update (for an update of any size its equal for the optimal gain, a downdate
//! `P - W W^T`), Cholesky solves, innovation gating.
//!
//! Measurement convention: `z = H x + v`, `v ~ N(0, R)`, with `x` the error state
//! (estimate minus truth). The innovation is `nu = z - H x`, its covariance
//! `S = H P H^T + R`. An epoch is rejected when the normalized innovation
//! `sqrt(nu^T S^-1 nu)` exceeds the gate (Groves 2013, Ch. 17, innovation-based outlier
//! detection); the filter is then left untouched.

use nalgebra::{Const, DMatrix, DVector, Dyn, OMatrix, SMatrix, SVector};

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

/// A linearized measurement of any number of components (known at run time) on an
/// `N`-state error vector: the form of a measurement whose size changes from epoch to
/// epoch (one row per tracked satellite). The fixed-size [`Linearized`] is the fast path of
/// the sources of 1 to 3 components.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearizedAny<const N: usize> {
    /// Measured minus predicted.
    pub z: DVector<f64>,
    /// Sensitivity of `z` to the error state (one row per component).
    pub h: OMatrix<f64, Dyn, Const<N>>,
    /// Measurement noise covariance.
    pub r: DMatrix<f64>,
    /// How the gate applies: to the whole epoch, or to each component on its own.
    pub gating: Gating,
    /// A number per component for the innovation record (a satellite's, say); empty for
    /// none.
    pub labels: Vec<u32>,
    /// Components the source itself refuses before any gate (a carrier phase across a
    /// cycle slip): recorded with their innovation, never applied. Per-component gating
    /// only (a jointly gated epoch is one measurement); empty for none.
    pub refused: Vec<bool>,
}

/// How the innovation gate applies to a measurement of several components.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gating {
    /// The whole epoch on `sqrt(nu^T S^-1 nu)`: accepted or rejected together.
    Joint,
    /// Each component on `|nu_i| / sqrt(S_ii)`: a bad component is left out and the
    /// others are applied together.
    PerComponent,
}

/// What an update of any size did: per component and for the applied part.
#[derive(Debug, Clone, PartialEq)]
pub struct UpdateOutcomeAny {
    /// Innovation `nu`.
    pub innovation: DVector<f64>,
    /// Diagonal of its covariance `S`.
    pub innovation_var: DVector<f64>,
    /// Whether each component was applied.
    pub accepted: Vec<bool>,
    /// `sqrt(nu^T S^-1 nu)` of the whole epoch (joint gating) or `|nu_i| / sqrt(S_ii)` of
    /// each component (per-component gating): one value, or one per component.
    pub normalized: Vec<f64>,
    /// `ln det S` of the whole epoch, or `ln S_ii` per component, as `normalized`.
    pub log_det_s: Vec<f64>,
    /// The epoch's exact likelihood terms, as `normalized`: for a jointly gated epoch its
    /// `normalized` and `log_det_s`; per component, each component's innovation given
    /// the ones before it (`S = L L^T`: `|(L^-1 nu)_i|` and `ln L_ii^2`), whose sums are
    /// `nu^T S^-1 nu` and `ln det S` of the whole epoch (the marginal values, with the
    /// components correlated through the state, are not). NaN when `S` is not positive
    /// definite.
    pub sequential: Vec<(f64, f64)>,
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

impl<const N: usize> Kalman<N> {
    /// Adds state `i` (an unused one: its row and column zero) with estimate 0 and
    /// standard deviation `sd`, uncorrelated with the others: a satellite's ambiguity when
    /// it rises, say.
    pub fn add_state(&mut self, i: usize, sd: f64) {
        self.remove_state(i);
        self.p[(i, i)] = sd * sd;
    }

    /// Removes state `i`: its estimate, row and column become zero, and the other states'
    /// covariance is that of their marginal distribution (unchanged). The state then takes
    /// no part in propagation or updates until it is added again.
    pub fn remove_state(&mut self, i: usize) {
        self.x[i] = 0.0;
        self.p.row_mut(i).fill(0.0);
        self.p.column_mut(i).fill(0.0);
    }

    /// Stochastic cloning (Roumeliotis and Burdick 2002): states `at..at + rows.len()`
    /// become the linear combinations `rows` of the others (`x_j = g_j x`), with their
    /// full covariance: `P_jk = g_j P g_k^T`, `P_j. = g_j P`. The rows must not reach the
    /// states they replace. A copy made now keeps, as the pass goes on, what the filter
    /// knows of that combination now, and how it relates to the states to come: what a
    /// measurement of a difference between two epochs needs.
    pub fn copy_into(&mut self, at: usize, rows: &[SMatrix<f64, 1, N>]) {
        let gp: Vec<SMatrix<f64, 1, N>> = rows.iter().map(|g| g * self.p).collect();
        for (j, g) in rows.iter().enumerate() {
            debug_assert!(
                (0..rows.len()).all(|i| g[at + i] == 0.0),
                "a copy reaches its own states"
            );
            self.x[at + j] = (g * self.x)[0];
            self.p.row_mut(at + j).copy_from(&gp[j]);
            self.p.column_mut(at + j).copy_from(&gp[j].transpose());
        }
        for (j, m) in gp.iter().enumerate() {
            for (i, g) in rows.iter().enumerate() {
                self.p[(at + j, at + i)] = (m * g.transpose())[0];
            }
        }
    }
}

impl<const N: usize> Kalman<N> {
    /// Measurement update of any size with gate `gate` ([`Gating`]): `S` is factored by
    /// Cholesky; a non-positive-definite `S` (of the whole epoch, or of the accepted
    /// components) rejects it. Costs an allocation per update: for measurements at GNSS
    /// rates, not for the IMU loop.
    pub fn update_any(&mut self, m: &LinearizedAny<N>, gate: f64) -> UpdateOutcomeAny {
        let dim = m.z.len();
        let nu = &m.z - &m.h * self.x;
        let ph_t = self.p * m.h.transpose();
        let s = &m.h * &ph_t + &m.r;
        let s = (&s + s.transpose()) * 0.5;
        let var = s.diagonal();
        let mut out = UpdateOutcomeAny {
            innovation: nu.clone(),
            innovation_var: var.clone(),
            accepted: vec![false; dim],
            normalized: Vec::new(),
            log_det_s: Vec::new(),
            sequential: Vec::new(),
        };
        // The whole epoch's factor, of a per-component epoch (its sequential terms, and the
        // gain's when every component is kept).
        let mut full = None;
        let keep: Vec<usize> = match m.gating {
            Gating::Joint => {
                debug_assert!(
                    m.refused.iter().all(|r| !r),
                    "a jointly gated epoch refuses no component"
                );
                let Some(chol) = s.clone().cholesky() else {
                    out.normalized.push(f64::INFINITY);
                    out.log_det_s.push(f64::NAN);
                    out.sequential.push((f64::INFINITY, f64::NAN));
                    return out;
                };
                let d = nu.dot(&chol.solve(&nu)).max(0.0).sqrt();
                let log_det = 2.0 * chol.l_dirty().diagonal().iter().map(|d| d.ln()).sum::<f64>();
                out.normalized.push(d);
                out.log_det_s.push(log_det);
                out.sequential.push((d, log_det));
                if !(d <= gate) {
                    return out;
                }
                (0..dim).collect()
            }
            Gating::PerComponent => {
                let mut keep = Vec::with_capacity(dim);
                for i in 0..dim {
                    let d = if var[i] > 0.0 {
                        nu[i].abs() / var[i].sqrt()
                    } else {
                        f64::INFINITY
                    };
                    out.normalized.push(d);
                    out.log_det_s.push(if var[i] > 0.0 { var[i].ln() } else { f64::NAN });
                    if d <= gate && !m.refused.get(i).copied().unwrap_or(false) {
                        keep.push(i);
                    }
                }
                match s.clone().cholesky() {
                    Some(chol) => {
                        let l = chol.l_dirty();
                        let w = l.solve_lower_triangular(&nu).unwrap_or_else(|| nu.clone() * f64::NAN);
                        out.sequential
                            .extend((0..dim).map(|i| (w[i].abs(), 2.0 * l[(i, i)].ln())));
                        full = Some(chol);
                    }
                    None => out.sequential.extend((0..dim).map(|_| (f64::INFINITY, f64::NAN))),
                }
                keep
            }
        };
        if keep.is_empty() {
            return out;
        }
        // The kept components: their rows of nu, H, R, S, and their columns of P H^T (no
        // copy when all are kept).
        let all = keep.len() == dim;
        let nu_k = if all { nu } else { nu.select_rows(&keep) };
        let s_k = if all {
            s
        } else {
            s.select_rows(&keep).select_columns(&keep)
        };
        let ph_t = if all { ph_t } else { ph_t.select_columns(&keep) };
        let factor = match (all, full) {
            (true, Some(chol)) => Some(chol),
            _ => s_k.cholesky(),
        };
        let Some(chol) = factor else {
            return out;
        };
        // With the gain K = P H^T S^-1 the Joseph form is P - K S K^T = P - W W^T,
        // W = P H^T L^-T (S = L L^T): a downdate of rank m (the components kept), N^2 m
        // products instead of the Joseph form's 2 N^3, symmetric as it is formed; and
        // K nu = W (L^-1 nu).
        let l = chol.l();
        let (Some(wt), Some(v)) = (
            l.solve_lower_triangular(&ph_t.transpose()),
            l.solve_lower_triangular(&nu_k),
        ) else {
            return out;
        };
        self.x += wt.transpose() * v;
        for j in 0..N {
            let cj = wt.column(j);
            for i in 0..=j {
                let d = self.p[(i, j)] - wt.column(i).dot(&cj);
                self.p[(i, j)] = d;
                self.p[(j, i)] = d;
            }
        }
        for i in keep {
            out.accepted[i] = true;
        }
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

    fn any_from<const M: usize, const N: usize>(m: &Linearized<M, N>, gating: Gating) -> LinearizedAny<N> {
        LinearizedAny {
            z: DVector::from_column_slice(m.z.as_slice()),
            h: OMatrix::<f64, Dyn, Const<N>>::from_fn(M, |r, c| m.h[(r, c)]),
            r: DMatrix::from_fn(M, M, |r, c| m.r[(r, c)]),
            gating,
            labels: Vec::new(),
            refused: Vec::new(),
        }
    }

    /// The fixed-size update of `m` and the one of any size with `gating`, each from `p0`
    /// without a gate: the filters after them and their outcomes.
    fn both(
        p0: SMatrix<f64, 3, 3>,
        m: &Linearized<2, 3>,
        gating: Gating,
    ) -> (Kalman<3>, UpdateOutcome<2>, Kalman<3>, UpdateOutcomeAny) {
        let mut a = Kalman::<3> {
            x: SVector::zeros(),
            p: p0,
        };
        let mut b = a;
        let fixed = a.update(m, f64::INFINITY);
        let any = b.update_any(&any_from(m, gating), f64::INFINITY);
        (a, fixed, b, any)
    }

    #[test]
    fn an_update_of_any_size_is_the_fixed_size_update() {
        let p0 = SMatrix::<f64, 3, 3>::new(4.0, 0.5, 0.1, 0.5, 2.0, -0.3, 0.1, -0.3, 1.0);
        let m = Linearized::<2, 3> {
            z: SVector::from([0.7, -1.2]),
            h: SMatrix::from_row_slice(&[1.0, 0.0, 0.5, 0.0, 1.0, -0.2]),
            r: SMatrix::from_row_slice(&[0.5, 0.1, 0.1, 0.8]),
        };
        let (a, fixed, b, any) = both(p0, &m, Gating::Joint);
        assert!(fixed.accepted && any.accepted == vec![true, true]);
        assert!((a.x - b.x).norm() < 1e-14 && (a.p - b.p).norm() < 1e-14);
        assert!((fixed.normalized - any.normalized[0]).abs() < 1e-14);
        assert!((fixed.log_det_s - any.log_det_s[0]).abs() < 1e-14);
    }

    #[test]
    fn per_component_terms_sum_to_the_epoch_s_likelihood() {
        // Two measurements correlated through a shared state (a clock): their marginal
        // terms do not sum to the epoch's likelihood, the sequential ones do, and the
        // update is the joint one.
        let p0 = SMatrix::<f64, 3, 3>::new(4.0, 0.5, 0.1, 0.5, 2.0, -0.3, 0.1, -0.3, 9.0);
        let m = Linearized::<2, 3> {
            z: SVector::from([0.7, -1.2]),
            h: SMatrix::from_row_slice(&[1.0, 0.0, 1.0, 0.0, 1.0, 1.0]),
            r: SMatrix::from_row_slice(&[0.5, 0.0, 0.0, 0.8]),
        };
        let (a, joint, b, per) = both(p0, &m, Gating::PerComponent);
        let sq: f64 = per.sequential.iter().map(|(d, _)| d * d).sum();
        let logdet: f64 = per.sequential.iter().map(|(_, l)| l).sum();
        assert!((sq - joint.normalized.powi(2)).abs() < 1e-12, "{sq}");
        assert!((logdet - joint.log_det_s).abs() < 1e-12, "{logdet}");
        let marginal: f64 = per.normalized.iter().map(|d| d * d).sum();
        assert!((marginal - sq).abs() > 0.05, "{marginal} {sq}");
        // The first component's term is its marginal one.
        assert!((per.sequential[0].0 - per.normalized[0]).abs() < 1e-12);
        assert!((a.x - b.x).norm() < 1e-14 && (a.p - b.p).norm() < 1e-12);
    }

    #[test]
    fn per_component_gating_leaves_out_the_bad_component_only() {
        let p0 = SMatrix::<f64, 2, 2>::from_diagonal_element(1.0);
        // Two independent states measured directly; the second measurement 20 sigma off.
        let m = Linearized::<2, 2> {
            z: SVector::from([0.5, 20.0 * 2f64.sqrt()]),
            h: SMatrix::identity(),
            r: SMatrix::identity(),
        };
        let mut k = Kalman::<2> {
            x: SVector::zeros(),
            p: p0,
        };
        let out = k.update_any(&any_from(&m, Gating::PerComponent), 5.0);
        assert_eq!(out.accepted, vec![true, false]);
        assert!((out.normalized[1] - 20.0).abs() < 1e-12);
        // The first applied alone: the weighted mean 0.25, variance 0.5; the second untouched.
        assert!((k.x[0] - 0.25).abs() < 1e-15 && k.x[1] == 0.0);
        assert!((k.p[(0, 0)] - 0.5).abs() < 1e-15 && k.p[(1, 1)] == 1.0);
        // Jointly gated the same epoch is rejected as a whole.
        let mut j = Kalman::<2> {
            x: SVector::zeros(),
            p: p0,
        };
        let out = j.update_any(&any_from(&m, Gating::Joint), 5.0);
        assert_eq!(out.accepted, vec![false, false]);
        assert_eq!(j.x, SVector::<f64, 2>::zeros());
    }

    #[test]
    fn a_copy_measured_against_its_original_later_sees_only_what_happened_between() {
        // A random walk (state 0) copied into state 1, then walked on by a variance 1 and
        // measured as the difference (noise 1): the difference is the walk alone,
        // S = 1 + 1; the walk's posterior variance 0.5, the state's 4 + 0.5.
        let mut k = Kalman::<2>::new(&SVector::from([2.0, 0.0]));
        k.copy_into(1, &[SMatrix::from_row_slice(&[1.0, 0.0])]);
        assert_eq!(k.p, SMatrix::<f64, 2, 2>::repeat(4.0));
        k.predict(
            &SMatrix::identity(),
            &SMatrix::from_diagonal(&SVector::from([1.0, 0.0])),
        );
        let m = Linearized::<1, 2> {
            z: SVector::from([0.3]),
            h: SMatrix::from_row_slice(&[1.0, -1.0]),
            r: SMatrix::from([[1.0]]),
        };
        let out = k.update(&m, f64::INFINITY);
        assert!((out.innovation_var[0] - 2.0).abs() < 1e-12);
        assert!((k.p[(0, 0)] - 4.5).abs() < 1e-12 && (k.p[(1, 1)] - 4.0).abs() < 1e-12);
        // A combination: state 2 = state 0 + 2 state 1, its variance and covariances.
        let mut c = Kalman::<3>::new(&SVector::from([1.0, 2.0, 0.0]));
        c.x = SVector::from([0.5, 0.25, 0.0]);
        c.copy_into(2, &[SMatrix::from_row_slice(&[1.0, 2.0, 0.0])]);
        assert!((c.x[2] - 1.0).abs() < 1e-15);
        assert!((c.p[(2, 2)] - 17.0).abs() < 1e-12 && c.p[(0, 2)] == 1.0 && c.p[(2, 1)] == 8.0);
    }

    #[test]
    fn a_state_added_is_estimated_and_a_state_removed_leaves_the_others_alone() {
        // State 1 unused at first: an update of state 0 leaves it at zero.
        let mut k = Kalman::<2>::new(&SVector::from([1.0, 0.0]));
        let m0 = Linearized::<1, 2> {
            z: SVector::from([0.5]),
            h: SMatrix::from_row_slice(&[1.0, 1.0]),
            r: SMatrix::from([[1.0]]),
        };
        k.update(&m0, f64::INFINITY);
        assert!(k.x[1] == 0.0 && k.p.row(1).iter().all(|v| *v == 0.0) && (k.x[0] - 0.25).abs() < 1e-15);
        // Added with sd 2, it shares the next update with state 0 as its variance says.
        k.add_state(1, 2.0);
        assert_eq!(k.p[(1, 1)], 4.0);
        let p00 = k.p[(0, 0)];
        k.update(&m0, f64::INFINITY);
        let s = p00 + 4.0 + 1.0;
        let nu = 0.5 - 0.25;
        assert!((k.x[1] - 4.0 / s * nu).abs() < 1e-15);
        assert!(k.p[(0, 1)] < 0.0);
        // Removed: state 0 keeps its marginal variance.
        let keep = k.p[(0, 0)];
        k.remove_state(1);
        assert!(k.x[1] == 0.0 && k.p[(0, 1)] == 0.0 && k.p[(1, 1)] == 0.0 && k.p[(0, 0)] == keep);
    }
}
