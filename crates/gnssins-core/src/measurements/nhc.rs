//! Non-holonomic constraints of a ground vehicle (Groves 2013, Sec. 13.1.2; Shin 2001):
//! a wheeled vehicle neither slips sideways nor leaves the road, so the body-frame velocity
//! has no lateral and no vertical component, `[v_b,y, v_b,z] = 0`, with `v_b = c_bn v_n`.
//!
//! With `c_est = (I - [eps x]) c_true` the predicted `v_b = c_bn (I + [eps x]) (v_n + dv)`,
//! so `H_v = c_bn`, `H_eps = -c_bn [v_n x]`, rows y and z. The constraint holds at the
//! rear axle, not at an IMU elsewhere: with `point_b` from the IMU to the constrained point
//! (body frame) the constrained velocity is `c_bn v_n + omega_ib_b x point_b` (the earth
//! rate part of `omega` neglected; its sensitivity to the gyro drift is left out of `H`).
//!
//! **Vehicle dynamics.** The body does not keep to its path exactly: under a lateral
//! acceleration the tyres slip (slip angle `beta = k_slip a_y`), under an along-track one
//! the suspension pitches the body (`theta = k_pitch a_x`, squat and dive). The expected
//! constraint values are then `v_b,y = k_slip v_b,x a_y` and `v_b,z = k_pitch v_b,x a_x`
//! (first order in the angles), with `a_b = c_bn a_n` and `a_n` the vehicle's
//! acceleration: the mechanized velocity change per sample (so without the updates'
//! jumps), low-passed over [`crate::filter::NHC_ACCEL_SMOOTHING_S`]. Left at zero, the
//! plain constraint. The expected values' dependence on the error state is left out of
//! `H` (it is second order: a coefficient of a few mrad per m/s^2 times an error).
//! Without them a car accelerating out of a turn squats, the vertical constraint reads
//! that pitch as an attitude error, and gravity leaks into the along-track velocity.
//!
//! **Noise.** Besides a velocity floor, the constraint is broken in proportion to the
//! speed: the body leaves its path by an angle at random (what the vehicle dynamics above
//! do not model), so the variance per axis is `sd^2 + (|v| angle_sd)^2`.

use super::{Aiding, Context, Linearization};
use crate::attitude::{dcm_from_quat, skew};
use crate::error_model::{ATT, VEL};
use crate::filter::FilterConfig;
use crate::kalman::Linearized;
use crate::mechanization::NavState;
use nalgebra::{Matrix2, SMatrix, Vector2, Vector3};

/// Settings of the constraint updates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NhcConfig {
    /// Standard deviation of the lateral and the vertical body velocity (m/s).
    pub sd_mps: Vector2<f64>,
    /// Standard deviation of the angle between the body's x axis and its path, sideways
    /// and vertically (rad): the part of the noise that grows with the speed.
    pub angle_sd_rad: Vector2<f64>,
    /// Interval between updates (s).
    pub interval_s: f64,
    /// Applied only at this horizontal speed or faster (m/s): at a stop the zero-velocity
    /// updates take over, and slow manoeuvres are not constrained.
    pub min_speed_mps: f64,
    /// From the IMU to the point without lateral and vertical velocity (the middle of the
    /// rear axle), body frame (m).
    pub point_b: Vector3<f64>,
    /// Tyre slip angle and suspension pitch per unit of lateral and along-track
    /// acceleration (rad per m/s^2): module docs, "Vehicle dynamics".
    pub dynamics_rad_per_mps2: Vector2<f64>,
}

/// Linearized constraint at `state`; `omega_ib_b` is the current compensated angular
/// rate (rad/s), `accel_n` the vehicle's current acceleration (navigation frame, m/s^2).
pub fn linearize<const N: usize>(
    state: &NavState,
    omega_ib_b: &Vector3<f64>,
    accel_n: &Vector3<f64>,
    cfg: &NhcConfig,
) -> Linearized<2, N> {
    let c_bn = dcm_from_quat(&state.q_nb).transpose();
    let v_b = c_bn * state.v_n + omega_ib_b.cross(&cfg.point_b);
    let a_b = c_bn * accel_n;
    let k = cfg.dynamics_rad_per_mps2;
    let expected = Vector2::new(k.x * v_b.x * a_b.y, k.y * v_b.x * a_b.x);
    let h_eps = -(c_bn * skew(&state.v_n));
    let mut h = SMatrix::<f64, 2, N>::zeros();
    for (r, row) in [1usize, 2].into_iter().enumerate() {
        for c in 0..3 {
            h[(r, VEL + c)] = c_bn[(row, c)];
            h[(r, ATT + c)] = h_eps[(row, c)];
        }
    }
    Linearized {
        z: Vector2::new(v_b.y, v_b.z) - expected,
        h,
        r: Matrix2::from_diagonal(&noise_variance(cfg, state.v_n.norm())),
    }
}

/// Variance of the lateral and vertical constraint at `speed` (m/s): module docs.
pub fn noise_variance(cfg: &NhcConfig, speed: f64) -> Vector2<f64> {
    let a = cfg.angle_sd_rad * speed;
    cfg.sd_mps.component_mul(&cfg.sd_mps) + a.component_mul(&a)
}

/// The constraints as an aiding source: every `interval_s` from the start of the pass
/// outside the static intervals, applied at `min_speed_mps` or faster.
#[derive(Debug, Clone)]
pub struct Source<'a> {
    cfg: &'a FilterConfig,
}

impl<'a> Source<'a> {
    /// The source of the settings `cfg.nhc` (none when off).
    pub fn new(cfg: &'a FilterConfig) -> Self {
        Self { cfg }
    }
}

impl<const N: usize> Aiding<N> for Source<'_> {
    fn name(&self) -> &'static str {
        "nhc"
    }
    fn epochs(&mut self, t0: f64, t1: f64) -> Vec<f64> {
        let mut out = Vec::new();
        if let Some(nhc) = &self.cfg.nhc {
            if nhc.interval_s > 0.0 {
                let still = |t: f64| self.cfg.static_intervals.iter().any(|&(a, b)| t >= a && t <= b);
                let mut k = 1.0;
                while t0 + k * nhc.interval_s <= t1 {
                    let t = t0 + k * nhc.interval_s;
                    if !still(t) {
                        out.push(t);
                    }
                    k += 1.0;
                }
            }
        }
        out
    }
    fn linearize(&mut self, _epoch: usize, ctx: &Context<'_>) -> Option<Linearization<N>> {
        let nhc = self.cfg.nhc.as_ref()?;
        if ctx.state.v_n.xy().norm() < nhc.min_speed_mps {
            return None;
        }
        Some(Linearization::Two(linearize::<N>(
            ctx.state,
            &ctx.omega_ib_b,
            &ctx.accel_n,
            nhc,
        )))
    }
    fn wants_acceleration(&self) -> bool {
        self.cfg.nhc.is_some()
    }
}
