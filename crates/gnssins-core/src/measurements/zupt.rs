//! Zero-velocity update: at rest the true velocity is zero, so the predicted velocity is
//! the measurement `z = v_n` with `H = [0, I, 0, ...]` (Groves 2013, Ch. 15, ZVU).

use crate::error_model::VEL;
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
