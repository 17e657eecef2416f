//! The smoothed solution: the optimal combination of the forward and the reverse filter
//! (two-filter smoother, Fraser & Potter 1969; Gelb 1974, Ch. 5; Groves 2013, Ch. 3).
//!
//! At an IMU epoch `t` the forward pass has used the measurements up to `t`, the reverse
//! pass those after `t` (measurements never sit on IMU epochs: they are applied between
//! samples), so their errors `x_f`, `x_b` are independent with covariances `P_f`, `P_b`.
//! Their minimum-variance combination is
//!
//! `x_s = x_f - K (x_f - x_b)`, `K = P_f (P_f + P_b)^-1`, `P_s = (I - K) P_f`,
//!
//! and `x_f - x_b` is known without the truth: it is the difference of the two estimates
//! in error-state coordinates, `[est_f - est_b (position, velocity, attitude), b_b - b_f
//! (IMU errors)]`. The smoothed estimate is the forward one corrected by `K (x_f - x_b)`,
//! exactly like a filter feedback. `P_f` and `P_b` are the covariances the two passes carry
//! at the epoch; `K` is recomputed whenever one of them changes.
//!
//! Memory: the forward pass ([`ForwardStore`]) keeps its navigation state at every IMU
//! epoch and its covariance (upper triangle) and IMU error estimates once per change;
//! the reverse pass then combines epoch by epoch as it goes ([`Combiner`]), so neither
//! the reverse nor the smoothed solution is ever held at the full rate — the smoothed
//! one streams to a [`SolutionSink`] (the SBET writer) and is kept only decimated.
//!
//! The forward-minus-reverse separation has the covariance `P_f + P_b`, and
//! `P_s = P_f P_b / (P_f + P_b) <= (P_f + P_b) / 4` for every scalar component, with
//! equality when both passes are equally good: the smoothed error is at most half the
//! separation (in the RMS sense).

use crate::blocks::ImuCorrection;
use crate::error_model::{correct_nav_scaled, nav_error_scaled, BlockKind, LocalScale, StateLayout, ATT};
use crate::filter::{euler_sd, Decimated, Epoch, EpochView, PassSink, SolutionSample, SolutionSink, MAX_STATES};
use crate::mechanization::NavState;
use crate::CoreError;
use nalgebra::{SMatrix, SVector, Vector3};

fn correction_field(c: &ImuCorrection, kind: BlockKind) -> Vector3<f64> {
    match kind {
        BlockKind::AccelBias => c.accel_bias,
        BlockKind::GyroDrift => c.gyro_drift,
        BlockKind::AccelScale => c.accel_scale,
        BlockKind::GyroScale => c.gyro_scale,
        BlockKind::LeverArm => c.lever_arm,
    }
}

/// The forward pass as the smoother needs it: the navigation state at every IMU epoch,
/// and per change of the covariance its upper triangle and the IMU error estimates.
#[derive(Debug, Clone)]
pub struct ForwardStore<const N: usize> {
    states: Vec<NavState>,
    /// Per epoch: index of the covariance (and correction) it carries.
    cov_index: Vec<u32>,
    /// Upper triangles of `P`, row by row, `N (N + 1) / 2` values each.
    covariances: Vec<f64>,
    corrections: Vec<ImuCorrection>,
    last_version: Option<u64>,
    /// The forward solution, decimated.
    pub output: Decimated,
}

impl<const N: usize> ForwardStore<N> {
    const TRIANGLE: usize = N * (N + 1) / 2;

    /// For a record of `n` IMU epochs and about `changes` changes of the covariance
    /// (room is reserved, so that growing never holds two copies); `output` keeps every
    /// `decimation`-th epoch.
    pub fn new(n: usize, changes: usize, decimation: usize) -> Self {
        Self {
            states: Vec::with_capacity(n),
            cov_index: Vec::with_capacity(n),
            covariances: Vec::with_capacity(changes * Self::TRIANGLE),
            corrections: Vec::with_capacity(changes),
            last_version: None,
            output: Decimated::new(n, decimation),
        }
    }

    /// Number of epochs stored.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether no epoch is stored.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// Number of distinct covariances stored.
    pub fn covariance_count(&self) -> usize {
        self.corrections.len()
    }

    fn covariance(&self, i: usize) -> SMatrix<f64, N, N> {
        let v = &self.covariances[i * Self::TRIANGLE..(i + 1) * Self::TRIANGLE];
        let mut p = SMatrix::<f64, N, N>::zeros();
        let mut k = 0;
        for r in 0..N {
            for c in r..N {
                p[(r, c)] = v[k];
                p[(c, r)] = v[k];
                k += 1;
            }
        }
        p
    }
}

impl<const N: usize> PassSink<N> for ForwardStore<N> {
    fn epoch(&mut self, v: &EpochView<'_, N>) -> Result<(), CoreError> {
        if v.index != self.states.len() {
            return Err(CoreError::InvalidParameter {
                name: "smoother",
                reason: "the forward store takes the epochs of a forward pass in order".into(),
            });
        }
        if self.last_version != Some(v.p_version) {
            self.last_version = Some(v.p_version);
            for r in 0..N {
                for c in r..N {
                    self.covariances.push(v.p[(r, c)]);
                }
            }
            self.corrections.push(*v.correction);
        }
        let i = u32::try_from(self.corrections.len() - 1).map_err(|_| CoreError::InvalidParameter {
            name: "smoother",
            reason: "too many covariance changes for one record".into(),
        })?;
        self.states.push(*v.state);
        self.cov_index.push(i);
        PassSink::<N>::epoch(&mut self.output, v)
    }
}

/// The combination for one pair of covariances, in factored form: with `S = P_f + P_b =
/// L L^T` and `W = L^-1 P_f`, the gain applied to `d` is `K d = P_f S^-1 d = W^T (L^-1 d)`
/// and `P_s = P_f - P_f S^-1 P_f = P_f - W^T W` (only its diagonal and attitude block are
/// needed): a Cholesky factorization and one triangular solve per change of either
/// covariance, two triangular-sized products per epoch.
struct Gain<const N: usize> {
    forward_index: u32,
    reverse_version: u64,
    l: SMatrix<f64, N, N>,
    w: SMatrix<f64, N, N>,
    /// Position scale at the forward state where the gain was computed.
    scale: LocalScale,
    sd: [f64; MAX_STATES],
    /// Euler-angle sigmas at the attitude of the epoch where the gain was computed (at
    /// most one covariance interval away), as the filter's own output does.
    sd_euler: Vector3<f64>,
}

impl<const N: usize> Gain<N> {
    /// `K d`.
    fn apply(&self, d: &SVector<f64, N>) -> SVector<f64, N> {
        let mut y = *d;
        self.l.solve_lower_triangular_unchecked_mut(&mut y);
        self.w.tr_mul(&y)
    }
}

/// The reverse pass's sink: keeps the reverse solution decimated and combines it with
/// the [`ForwardStore`] at every epoch into the smoothed solution (kept decimated, and
/// every epoch to an optional [`SolutionSink`]).
pub struct Combiner<'a, 's, const N: usize> {
    layout: &'a StateLayout,
    forward: &'a ForwardStore<N>,
    gain: Option<Gain<N>>,
    /// The reverse solution, decimated.
    pub reverse: Decimated,
    /// The smoothed solution, decimated.
    pub smoothed: Decimated,
    solution: Option<&'s mut dyn SolutionSink>,
    /// Index of the next epoch expected (the reverse pass runs from the last down).
    next: Option<usize>,
}

impl<'a, 's, const N: usize> Combiner<'a, 's, N> {
    /// Combines with `forward` (a whole forward pass over the same `n` epochs).
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] when the store does not hold `n` epochs or the layout
    /// has a different size.
    pub fn new(
        layout: &'a StateLayout,
        forward: &'a ForwardStore<N>,
        n: usize,
        decimation: usize,
        solution: Option<&'s mut dyn SolutionSink>,
    ) -> Result<Self, CoreError> {
        if forward.len() != n || layout.dim() != N || n == 0 {
            return Err(CoreError::InvalidParameter {
                name: "smoother",
                reason: "the forward pass does not cover the record".into(),
            });
        }
        Ok(Self {
            layout,
            forward,
            gain: None,
            reverse: Decimated::new(n, decimation),
            smoothed: Decimated::new(n, decimation),
            solution,
            next: Some(n - 1),
        })
    }

    /// Whether every epoch has been combined.
    pub fn is_complete(&self) -> bool {
        self.next.is_none()
    }

    fn gain(&mut self, i_f: u32, v: &EpochView<'_, N>, fwd_state: &NavState) -> Result<&Gain<N>, CoreError> {
        let stale = self
            .gain
            .as_ref()
            .is_none_or(|g| g.forward_index != i_f || g.reverse_version != v.p_version);
        if stale {
            let p_f = self.forward.covariance(i_f as usize);
            let s = p_f + v.p;
            let Some(chol) = ((s + s.transpose()) * 0.5).cholesky() else {
                return Err(CoreError::InvalidParameter {
                    name: "smoother",
                    reason: format!(
                        "forward plus reverse covariance is not positive definite at {} s",
                        v.state.time
                    ),
                });
            };
            let l = chol.l();
            let mut w = p_f;
            l.solve_lower_triangular_unchecked_mut(&mut w);
            let mut sd = [f64::NAN; MAX_STATES];
            for (i, x) in sd.iter_mut().enumerate().take(N) {
                *x = (p_f[(i, i)] - w.column(i).norm_squared()).max(0.0).sqrt();
            }
            let w_att = w.fixed_columns::<3>(ATT);
            let p_att = p_f.fixed_view::<3, 3>(ATT, ATT) - w_att.tr_mul(&w_att);
            self.gain = Some(Gain {
                forward_index: i_f,
                reverse_version: v.p_version,
                l,
                w,
                scale: LocalScale::at(fwd_state),
                sd,
                sd_euler: euler_sd(&fwd_state.q_nb, &p_att),
            });
        }
        Ok(self.gain.as_ref().expect("gain computed above"))
    }
}

impl<const N: usize> PassSink<N> for Combiner<'_, '_, N> {
    fn epoch(&mut self, v: &EpochView<'_, N>) -> Result<(), CoreError> {
        let k = v.index;
        if self.next != Some(k) {
            return Err(CoreError::InvalidParameter {
                name: "smoother",
                reason: "the combiner takes the epochs of a reverse pass in order".into(),
            });
        }
        self.next = k.checked_sub(1);
        PassSink::<N>::epoch(&mut self.reverse, v)?;
        if !self.smoothed.keeps(k) && self.solution.is_none() {
            return Ok(());
        }
        let forward = self.forward;
        let ef = &forward.states[k];
        let i_f = forward.cov_index[k];
        let corr_f = forward.corrections[i_f as usize];
        let layout = self.layout;
        let (scale, sd, sd_euler) = {
            let g = self.gain(i_f, v, ef)?;
            (g.scale, g.sd, g.sd_euler)
        };
        // x_f - x_b in the filter's error coordinates.
        let mut d = SVector::<f64, N>::zeros();
        d.fixed_rows_mut::<9>(0)
            .copy_from(&nav_error_scaled(ef, v.state, &scale));
        for (o, b) in layout.blocks() {
            let diff = correction_field(v.correction, b.kind()) - correction_field(&corr_f, b.kind());
            d.fixed_rows_mut::<3>(o).copy_from(&diff);
        }
        let c = self.gain.as_ref().expect("gain computed above").apply(&d);
        let mut state = *ef;
        correct_nav_scaled(&mut state, &c.fixed_rows::<9>(0).into_owned(), &scale);
        let mut correction = corr_f;
        layout.feed_back_imu(&c, &mut correction);
        let epoch = Epoch {
            state,
            sd,
            sd_euler,
            correction,
        };
        if let Some(sink) = self.solution.as_deref_mut() {
            let (f_b, w_b) = v.body_rates(&correction);
            sink.sample(&SolutionSample {
                index: k,
                state: &epoch.state,
                specific_force_b: f_b,
                angular_rate_b: w_b,
                sd: &epoch.sd,
                sd_euler: &epoch.sd_euler,
            })?;
        }
        self.smoothed.push(k, epoch);
        Ok(())
    }
}
