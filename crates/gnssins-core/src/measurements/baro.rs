//! Barometric height: a barometer's pressure turned into a height by the standard
//! atmosphere reads the ellipsoidal height plus a bias that varies slowly with the weather
//! and the temperature (and holds the geoid undulation), `h_baro = h + b + v`.
//!
//! The bias is a state of its own, a block of one ([`BaroBias`], `x_b = b_true - b_est`,
//! fed back into its estimate): with GNSS it is learnt, in an outage it holds the height
//! (Groves 2013, Sec. 6.2.1: a barometric altimeter as an aid to the vertical channel,
//! which is unstable free-inertial).
//!
//! With the position error `dr_D = -(h_est - h_true)`: `z = h_est + b_est - h_baro
//! = -dr_D - x_b - v`, so `H = [0 0 -1 | ... | -1 at the bias]`. The barometer is taken to
//! be at the IMU (its lever arm of a few centimetres is below its noise).

use super::{Aiding, Context, Linearization};
use crate::blocks::{ErrorBlock, GaussMarkov};
use crate::error_model::{BlockKind, POS};
use crate::kalman::Linearized;
use crate::mechanization::NavState;
use crate::CoreError;
use nalgebra::{SMatrix, SVector};

/// The kind of the bias block.
pub const BIAS: BlockKind = BlockKind::Aiding("baro_bias");

/// One barometric height epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaroHeight {
    /// GPS time (s).
    pub time: f64,
    /// Barometric height (m, standard atmosphere).
    pub height: f64,
    /// Standard deviation of its noise (m).
    pub sd: f64,
}

/// The barometer's bias (m): a block of one state, its estimate in the layout's
/// [`crate::blocks::ImuCorrection::extra`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaroBias(pub GaussMarkov);

impl ErrorBlock for BaroBias {
    fn name(&self) -> &'static str {
        "baro_bias"
    }
    fn kind(&self) -> BlockKind {
        BIAS
    }
    fn dim(&self) -> usize {
        1
    }
    fn model(&self) -> &GaussMarkov {
        &self.0
    }
}

/// Linearized model of `epoch` at `state` with the current bias estimate `bias_est` (m);
/// `bias_offset` is the index of the bias state, if the layout has one.
pub fn linearize<const N: usize>(
    state: &NavState,
    bias_est: f64,
    epoch: &BaroHeight,
    bias_offset: Option<usize>,
) -> Linearized<1, N> {
    let mut h = SMatrix::<f64, 1, N>::zeros();
    h[(0, POS + 2)] = -1.0;
    if let Some(o) = bias_offset {
        h[(0, o)] = -1.0;
    }
    Linearized {
        z: SVector::<f64, 1>::new(state.height + bias_est - epoch.height),
        h,
        r: SMatrix::<f64, 1, 1>::new(epoch.sd * epoch.sd),
    }
}

/// The barometer of a pass: its epochs, used at most every `interval_s` (the pressure
/// noise is correlated over a fraction of a second: a 50 Hz barometer is not 50
/// independent heights a second).
#[derive(Debug, Clone, Copy, Default)]
pub struct Input<'a> {
    /// The heights, increasing time.
    pub epochs: &'a [BaroHeight],
    /// Least time between two updates (s).
    pub interval_s: f64,
}

/// The barometric heights of a pass as an aiding source.
#[derive(Debug, Clone)]
pub struct Source<'a> {
    input: Input<'a>,
    /// The epochs used, by index into `input.epochs`.
    used: Vec<usize>,
}

impl<'a> Source<'a> {
    /// The source of `input`.
    pub fn new(input: Input<'a>) -> Self {
        Self {
            input,
            used: Vec::new(),
        }
    }
}

impl<const N: usize> Aiding<N> for Source<'_> {
    fn name(&self) -> &'static str {
        "baro"
    }
    fn check(&self) -> Result<(), CoreError> {
        let e = self.input.epochs;
        if !e.is_empty() && !(self.input.interval_s >= 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "baro_interval_s",
                reason: "must not be negative".into(),
            });
        }
        for (i, b) in e.iter().enumerate() {
            if !(b.time.is_finite() && b.height.is_finite() && b.sd > 0.0 && b.sd.is_finite()) {
                return Err(CoreError::InvalidParameter {
                    name: "baro",
                    reason: format!("epoch {i} (t = {} s): needs finite values and a positive sigma", b.time),
                });
            }
            if i > 0 && !(b.time > e[i - 1].time) {
                return Err(CoreError::NonIncreasingTime {
                    name: "baro",
                    index: i,
                    previous: e[i - 1].time,
                    current: b.time,
                });
            }
        }
        Ok(())
    }
    fn epochs(&mut self, _t0: f64, _t1: f64) -> Vec<f64> {
        self.used.clear();
        let mut last = f64::NEG_INFINITY;
        for (i, b) in self.input.epochs.iter().enumerate() {
            if b.time - last >= self.input.interval_s {
                self.used.push(i);
                last = b.time;
            }
        }
        self.used.iter().map(|&i| self.input.epochs[i].time).collect()
    }
    fn linearize(&mut self, epoch: usize, ctx: &Context<'_>) -> Option<Linearization<N>> {
        let o = ctx.layout.offset(BIAS);
        let bias = ctx.layout.extra_slot(BIAS).map_or(0.0, |s| ctx.correction.extra[s]);
        let e = &self.input.epochs[self.used[epoch]];
        Some(Linearization::One(linearize::<N>(ctx.state, bias, e, o)))
    }
}
