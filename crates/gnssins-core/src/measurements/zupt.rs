//! Zero-velocity update: at rest the true velocity is zero, so the predicted velocity is
//! the measurement `z = v_n` with `H = [0, I, 0, ...]` (Groves 2013, Ch. 15, ZVU).

use super::{Aiding, Context, Linearization};
use crate::error_model::VEL;
use crate::filter::FilterConfig;
use crate::kalman::Linearized;
use crate::mechanization::NavState;
use nalgebra::{Matrix3, SMatrix};

/// Linearized zero-velocity update with standard deviation `sd_mps` per axis.
pub fn linearize<const N: usize>(state: &NavState, sd_mps: f64) -> Linearized<3, N> {
    let mut h = SMatrix::<f64, 3, N>::zeros();
    h.fixed_view_mut::<3, 3>(0, VEL).copy_from(&Matrix3::identity());
    Linearized {
        z: state.v_n,
        h,
        r: Matrix3::from_diagonal_element(sd_mps * sd_mps),
    }
}

/// The zero updates' epochs within the record `t0 .. t1`: every `zupt_interval_s` of each
/// static interval counted from its start, each with whether it is the first of its
/// interval. Only the grid points within the record are made (a rest reaching far
/// beyond it costs nothing), the first of them at or after `t0`.
pub fn zero_epochs(cfg: &FilterConfig, t0: f64, t1: f64) -> Vec<(f64, bool)> {
    let mut out = Vec::new();
    for &(a, b) in &cfg.static_intervals {
        let dt = cfg.zupt_interval_s;
        let mut t = if a < t0 { a + ((t0 - a) / dt).floor() * dt } else { a };
        let mut first = t == a;
        while t <= b.min(t1) {
            out.push((t, first));
            first = false;
            t += dt;
        }
    }
    out
}

/// Zero-velocity updates in the static intervals as an aiding source. Gated like GNSS:
/// a wrongly detected static period cannot stop the solution.
#[derive(Debug, Clone)]
pub struct Source<'a> {
    cfg: &'a FilterConfig,
}

impl<'a> Source<'a> {
    /// The source of the static intervals and the settings of `cfg`.
    pub fn new(cfg: &'a FilterConfig) -> Self {
        Self { cfg }
    }
}

impl<const N: usize> Aiding<N> for Source<'_> {
    fn name(&self) -> &'static str {
        "zupt"
    }
    fn epochs(&mut self, t0: f64, t1: f64) -> Vec<f64> {
        zero_epochs(self.cfg, t0, t1).into_iter().map(|(t, _)| t).collect()
    }
    fn linearize(&mut self, _epoch: usize, ctx: &Context<'_>) -> Option<Linearization<N>> {
        Some(Linearization::Three(linearize::<N>(ctx.state, self.cfg.zupt_sd_mps)))
    }
}
