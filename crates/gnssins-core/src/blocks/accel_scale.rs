//! Accelerometer scale-factor block: `f_meas = (1 + s) f`, `s` a Gauss-Markov process
//! (a random constant with `beta = 0`).

use super::{ErrorBlock, GaussMarkov, ImuCorrection};
use crate::error_model::{BlockKind, Nominal, VEL};
use nalgebra::{Matrix3, SMatrix, Vector3};

/// Accelerometer scale-factor errors (dimensionless), per body axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelScale(pub GaussMarkov);

impl ErrorBlock for AccelScale {
    fn name(&self) -> &'static str {
        "accel_scale"
    }
    fn kind(&self) -> BlockKind {
        BlockKind::AccelScale
    }
    fn coupling(&self, nom: &Nominal) -> SMatrix<f64, 9, 3> {
        // d(dv)/dt += c_nb diag(f_b) s.
        let mut c = SMatrix::<f64, 9, 3>::zeros();
        c.fixed_view_mut::<3, 3>(VEL, 0)
            .copy_from(&(nom.c_nb * Matrix3::from_diagonal(&nom.f_b)));
        c
    }
    fn model(&self) -> &GaussMarkov {
        &self.0
    }
    fn feed_back(&self, dx: &Vector3<f64>, corr: &mut ImuCorrection) {
        // (1 + s_true) = (1 + s_est)(1 + ds) to first order.
        corr.accel_scale += dx;
    }
}
