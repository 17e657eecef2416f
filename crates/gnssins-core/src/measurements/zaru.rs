//! Zero angular rate update: at rest the body turns with the earth only, so the mean
//! compensated gyro rate over a window should equal `c_bn omega_ie_n`
//! (Groves 2013, Ch. 15, ZARU).
//!
//! `z = omega_meas - c_bn_est omega_ie_n`. With `c_bn_est = c_bn (I + [eps x])` and a
//! remaining drift `d`: `z = d + c_bn [omega_ie_n x] eps`, so
//! `H = [0, 0, c_bn [omega_ie_n x], ..., I at the gyro-drift block]`.

use super::{Aiding, Context, Linearization};
use crate::attitude::{dcm_from_quat, skew};
use crate::earth::omega_ie_n;
use crate::error_model::BlockKind;
use crate::error_model::ATT;
use crate::filter::FilterConfig;
use crate::kalman::Linearized;
use crate::mechanization::NavState;
use nalgebra::{Matrix3, SMatrix, Vector3};

/// Linearized zero angular rate update from the mean compensated rate `omega_ib_b`
/// (rad/s) with standard deviation `sd_radps` per axis; `gyro_drift_offset` is the first
/// index of the gyro-drift block, if the layout has one.
pub fn linearize<const N: usize>(
    state: &NavState,
    omega_ib_b: &Vector3<f64>,
    sd_radps: Vector3<f64>,
    gyro_drift_offset: Option<usize>,
) -> Linearized<3, N> {
    let c_bn = dcm_from_quat(&state.q_nb).transpose();
    let w_ie = omega_ie_n(state.lat);
    let mut h = SMatrix::<f64, 3, N>::zeros();
    h.fixed_view_mut::<3, 3>(0, ATT).copy_from(&(c_bn * skew(&w_ie)));
    if let Some(o) = gyro_drift_offset {
        h.fixed_view_mut::<3, 3>(0, o).copy_from(&Matrix3::identity());
    }
    Linearized {
        z: omega_ib_b - c_bn * w_ie,
        h,
        r: Matrix3::from_diagonal(&sd_radps.component_mul(&sd_radps)),
    }
}

/// Zero angular rate updates in the static intervals (with the zero-velocity updates, at
/// the same epochs, after them) as an aiding source: the mean rate over the window since
/// the previous zero update, none at the first epoch of a static interval.
#[derive(Debug, Clone)]
pub struct Source<'a> {
    cfg: &'a FilterConfig,
    first: Vec<bool>,
}

impl<'a> Source<'a> {
    /// The source of the static intervals and the settings of `cfg` (none unless
    /// `cfg.zaru`).
    pub fn new(cfg: &'a FilterConfig) -> Self {
        Self { cfg, first: Vec::new() }
    }
}

impl<const N: usize> Aiding<N> for Source<'_> {
    fn name(&self) -> &'static str {
        "zaru"
    }
    fn epochs(&mut self, t0: f64, t1: f64) -> Vec<f64> {
        if !self.cfg.zaru {
            return Vec::new();
        }
        let e = super::zupt::zero_epochs(self.cfg, t0, t1);
        self.first = e.iter().map(|&(_, f)| f).collect();
        e.into_iter().map(|(t, _)| t).collect()
    }
    fn linearize(&mut self, epoch: usize, ctx: &Context<'_>) -> Option<Linearization<N>> {
        let w = &ctx.window;
        if self.first[epoch] || !(w.dt > 0.0) {
            return None;
        }
        // The window's mean rate carries the angle random walk over the window: for MEMS
        // gyros far more than `zaru_sd_radps`.
        let sd = self
            .cfg
            .noise
            .angle_random_walk
            .map(|n| self.cfg.zaru_sd_radps.hypot(n / w.dt.sqrt()));
        let rate = w.dtheta_b / w.dt;
        let drift = ctx.layout.offset(BlockKind::GyroDrift);
        Some(Linearization::Three(linearize::<N>(ctx.state, &rate, sd, drift)))
    }
    fn follows(&self) -> Option<&'static str> {
        Some("zupt")
    }
    fn wants_window(&self) -> bool {
        true
    }
}
