//! Heading from a dual-antenna GNSS receiver (the azimuth of the antenna baseline, turned
//! into the body's heading by the configured baseline yaw before it gets here).
//!
//! With `psi = atan2(c_21, c_11)` of `c_nb` and `c_est = (I - [eps x]) c_true`:
//! `d c_11 = eps_3 c_21 - eps_2 c_31`, `d c_21 = -eps_3 c_11 + eps_1 c_31`, so
//! `d psi = (eps_1 c_11 c_31 + eps_2 c_21 c_31 - eps_3 (c_11^2 + c_21^2)) / (c_11^2 + c_21^2)`
//! (-eps_D when level). `z` is wrapped to (-pi, pi].

use super::{Aiding, Context, Linearization, Listed, Timed};
use crate::attitude::dcm_from_quat;
use crate::error_model::ATT;
use crate::kalman::Linearized;
use crate::mechanization::NavState;
use nalgebra::{SMatrix, SVector};

/// One heading epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Heading {
    /// GPS time (s).
    pub time: f64,
    /// Heading of the body (rad, from north, clockwise).
    pub heading: f64,
    /// Standard deviation (rad).
    pub sd: f64,
}

/// Predicted minus measured heading, wrapped to (-pi, pi].
fn wrapped(d: f64) -> f64 {
    let r = d.rem_euclid(std::f64::consts::TAU);
    if r > std::f64::consts::PI {
        r - std::f64::consts::TAU
    } else {
        r
    }
}

/// Linearized model of `epoch` at `state`.
pub fn linearize<const N: usize>(state: &NavState, epoch: &Heading) -> Linearized<1, N> {
    let c = dcm_from_quat(&state.q_nb);
    let (c11, c21, c31) = (c[(0, 0)], c[(1, 0)], c[(2, 0)]);
    let q = c11 * c11 + c21 * c21;
    let mut h = SMatrix::<f64, 1, N>::zeros();
    h[(0, ATT)] = c11 * c31 / q;
    h[(0, ATT + 1)] = c21 * c31 / q;
    h[(0, ATT + 2)] = -1.0;
    Linearized {
        z: SVector::<f64, 1>::new(wrapped(c21.atan2(c11) - epoch.heading)),
        h,
        r: SMatrix::<f64, 1, 1>::new(epoch.sd * epoch.sd),
    }
}

impl Timed for Heading {
    fn time(&self) -> f64 {
        self.time
    }
}

/// The dual-antenna headings of a pass as an aiding source.
impl<const N: usize> Aiding<N> for Listed<'_, Heading> {
    fn name(&self) -> &'static str {
        "heading"
    }
    fn epochs(&mut self, _t0: f64, _t1: f64) -> Vec<f64> {
        self.times()
    }
    fn linearize(&mut self, epoch: usize, ctx: &Context<'_>) -> Option<Linearization<N>> {
        Some(Linearization::One(linearize::<N>(ctx.state, &self.epochs[epoch])))
    }
}
