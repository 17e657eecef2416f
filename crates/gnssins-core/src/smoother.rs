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
//! exactly like a filter feedback. `P_f` and `P_b` are the covariances of the last change
//! before (forward) and after (reverse) the epoch; `K` is recomputed whenever one of them
//! changes.
//!
//! The forward-minus-reverse separation has the covariance `P_f + P_b`, and
//! `P_s = P_f P_b / (P_f + P_b) <= (P_f + P_b) / 4` for every scalar component, with
//! equality when both passes are equally good: the smoothed error is at most half the
//! separation (in the RMS sense).

use crate::blocks::ImuCorrection;
use crate::error_model::{correct_nav, nav_error, BlockKind, StateLayout, ATT};
use crate::filter::{euler_sd, Epoch, FilterOutput, MAX_STATES};
use crate::CoreError;
use nalgebra::{SMatrix, SVector, Vector3};

fn correction_field(c: &ImuCorrection, kind: BlockKind) -> Vector3<f64> {
    match kind {
        BlockKind::AccelBias => c.accel_bias,
        BlockKind::GyroDrift => c.gyro_drift,
        BlockKind::AccelScale => c.accel_scale,
        BlockKind::GyroScale => c.gyro_scale,
    }
}

/// Combines a forward and a reverse pass (same layout, same output epochs, covariance
/// recorded) into the smoothed solution at every output epoch.
///
/// # Errors
/// [`CoreError::InvalidParameter`] when the passes do not fit together.
pub fn combine(layout: &StateLayout, fwd: &FilterOutput, bwd: &FilterOutput) -> Result<Vec<Epoch>, CoreError> {
    match layout.dim() {
        9 => combine_n::<9>(layout, fwd, bwd),
        12 => combine_n::<12>(layout, fwd, bwd),
        15 => combine_n::<15>(layout, fwd, bwd),
        18 => combine_n::<18>(layout, fwd, bwd),
        21 => combine_n::<21>(layout, fwd, bwd),
        d => Err(CoreError::InvalidParameter {
            name: "states",
            reason: format!("{d} error states are not supported"),
        }),
    }
}

/// The combination's gain and smoothed uncertainty for one pair of covariances.
struct Gain<const N: usize> {
    forward_index: usize,
    reverse_index: usize,
    k: SMatrix<f64, N, N>,
    sd: [f64; MAX_STATES],
    /// Euler-angle sigmas at the attitude of the epoch where the gain was computed (at
    /// most one covariance interval earlier), as the filter's own output does.
    sd_euler: Vector3<f64>,
}

fn combine_n<const N: usize>(
    layout: &StateLayout,
    fwd: &FilterOutput,
    bwd: &FilterOutput,
) -> Result<Vec<Epoch>, CoreError> {
    let bad = |reason: &str| {
        Err(CoreError::InvalidParameter {
            name: "smoother",
            reason: reason.into(),
        })
    };
    if fwd.n_states != N || bwd.n_states != N {
        return bad("the passes have different state layouts");
    }
    if fwd.epochs.len() != bwd.epochs.len() {
        return bad("the passes have different output epochs");
    }
    if fwd.covariance_times.is_empty() || bwd.covariance_times.is_empty() {
        return bad("the passes did not record their covariance");
    }
    let mut out = Vec::with_capacity(fwd.epochs.len());
    let (mut i_f, mut i_b) = (0usize, 0usize);
    let mut cached: Option<Gain<N>> = None;
    for (ef, eb) in fwd.epochs.iter().zip(&bwd.epochs) {
        let t = ef.state.time;
        if eb.state.time != t {
            return bad("the passes have different output epochs");
        }
        // Forward: the last covariance change at or before t; reverse: the first at or
        // after t (the one the reverse pass carried into t).
        while i_f + 1 < fwd.covariance_times.len() && fwd.covariance_times[i_f + 1] <= t {
            i_f += 1;
        }
        while i_b < bwd.covariance_times.len() - 1 && bwd.covariance_times[i_b] < t {
            i_b += 1;
        }
        if cached
            .as_ref()
            .is_none_or(|c| c.forward_index != i_f || c.reverse_index != i_b)
        {
            let p_f = fwd.covariance_at::<N>(i_f);
            let p_b = bwd.covariance_at::<N>(i_b);
            let s = p_f + p_b;
            let Some(chol) = ((s + s.transpose()) * 0.5).cholesky() else {
                return bad("forward plus reverse covariance is not positive definite");
            };
            // K = P_f S^-1 from S K^T = P_f (both symmetric).
            let k = chol.solve(&p_f).transpose();
            let p_s = p_f - k * p_f;
            let p_s = (p_s + p_s.transpose()) * 0.5;
            let mut sd = [f64::NAN; MAX_STATES];
            for (i, v) in sd.iter_mut().enumerate().take(N) {
                *v = p_s[(i, i)].max(0.0).sqrt();
            }
            let p_att = p_s.fixed_view::<3, 3>(ATT, ATT).into_owned();
            cached = Some(Gain {
                forward_index: i_f,
                reverse_index: i_b,
                k,
                sd,
                sd_euler: euler_sd(&ef.state.q_nb, &p_att),
            });
        }
        let Some(Gain { k, sd, sd_euler, .. }) = cached.as_ref() else {
            unreachable!("cache filled above")
        };
        // x_f - x_b in the filter's error coordinates.
        let mut d = SVector::<f64, N>::zeros();
        d.fixed_rows_mut::<9>(0).copy_from(&nav_error(&ef.state, &eb.state));
        for (o, b) in layout.blocks() {
            let diff = correction_field(&eb.correction, b.kind()) - correction_field(&ef.correction, b.kind());
            d.fixed_rows_mut::<3>(o).copy_from(&diff);
        }
        let c = k * d;
        let mut state = ef.state;
        correct_nav(&mut state, &c.fixed_rows::<9>(0).into_owned());
        let mut correction = ef.correction;
        layout.feed_back_imu(&c, &mut correction);
        out.push(Epoch {
            state,
            sd: *sd,
            sd_euler: *sd_euler,
            correction,
        });
    }
    Ok(out)
}
