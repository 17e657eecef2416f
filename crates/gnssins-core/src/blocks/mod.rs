//! Error blocks of the error state: the IMU errors and the antenna lever arm (one file per
//! block, 3 states each in the body frame), and the states of aiding sources (a
//! barometer's bias: [`crate::measurements::baro`]), 1 to [`MAX_BLOCK_DIM`] states each.
//! A block says how its states drive the core errors (`coupling`), how they evolve
//! (`dynamics`, `noise_psd`), how uncertain they start (`initial_sd`) and how an estimate
//! is fed back into the compensation of the raw increments (`feed_back`).

mod accel_bias;
mod accel_scale;
mod gyro_drift;
mod gyro_scale;
mod lever_arm;

pub use accel_bias::AccelBias;
pub use accel_scale::AccelScale;
pub use gyro_drift::GyroDrift;
pub use gyro_scale::GyroScale;
pub use lever_arm::LeverArm;

use crate::error_model::{BlockKind, Nominal};
use crate::imu::ImuSample;
use nalgebra::{Matrix3, SMatrix, Vector3};

/// Most states of one block.
pub const MAX_BLOCK_DIM: usize = 3;

/// One block of error states: its vectors and matrices are of the size of the largest
/// block, [`MAX_BLOCK_DIM`], of which the block's first [`ErrorBlock::dim`] rows and
/// columns are used.
pub trait ErrorBlock: Send + Sync {
    /// Name used for the state names and in reports.
    fn name(&self) -> &'static str;
    /// Which error this is.
    fn kind(&self) -> BlockKind;
    /// Number of states, 1 to [`MAX_BLOCK_DIM`].
    fn dim(&self) -> usize {
        3
    }
    /// Names of the states: `<name>_x`, `_y`, `_z` for three, the name alone for one.
    fn state_names(&self) -> Vec<String> {
        match self.dim() {
            1 => vec![self.name().to_string()],
            3 => ["x", "y", "z"].iter().map(|a| format!("{}_{a}", self.name())).collect(),
            d => (1..=d).map(|i| format!("{}_{i}", self.name())).collect(),
        }
    }
    /// Partial derivatives of the core error rates (position, velocity, attitude) with
    /// respect to this block's states. Default: none (an aiding source's block, a lever
    /// arm: they enter through the measurements).
    fn coupling(&self, _nom: &Nominal) -> SMatrix<f64, 9, 3> {
        SMatrix::zeros()
    }
    /// The stochastic model of each of the block's states. Default: [`NO_MODEL`], for a
    /// block that gives its [`ErrorBlock::dynamics`], [`ErrorBlock::noise_psd`] and
    /// [`ErrorBlock::initial_sd`] itself (a receiver clock).
    fn model(&self) -> &GaussMarkov {
        &NO_MODEL
    }
    /// Adds an estimated error to the compensation of an IMU block. A block of an aiding
    /// source ([`BlockKind::Aiding`]) has its estimate kept by the layout in
    /// [`ImuCorrection::extra`] instead, and leaves this alone.
    fn feed_back(&self, _dx: &Vector3<f64>, _corr: &mut ImuCorrection) {}
    /// Moves the block's estimate (of an aiding source's block, its first
    /// [`ErrorBlock::dim`] values in [`ImuCorrection::extra`]) over `dt` seconds (negative
    /// in a reverse pass) as the block's deterministic part moves the truth: a clock's bias
    /// by its drift. The error state is truth minus this estimate, so the two must move
    /// alike. Default: the estimate stays (a bias).
    fn advance_estimate(&self, _est: &mut [f64], _dt: f64) {}
    /// The block's own dynamics matrix.
    fn dynamics(&self) -> Matrix3<f64> {
        self.model().dynamics()
    }
    /// Power spectral density of the white noise driving each state.
    fn noise_psd(&self) -> Vector3<f64> {
        self.model().noise_psd()
    }
    /// Standard deviation of each state at the start.
    fn initial_sd(&self) -> Vector3<f64> {
        self.model().initial_sd()
    }
    /// Whether the smoother combines the block's states of the two passes. Not for a
    /// state whose meaning depends on the direction of the pass (a copy of the state at
    /// the pass's previous epoch, earlier in the forward pass and later in the reverse):
    /// it is left out of the combination, the other states combined on their marginals.
    fn combined(&self) -> bool {
        true
    }
}

/// A sensor error made of an unknown turn-on constant `b0` (standard deviation
/// `turn_on_sd`) and a first-order Gauss-Markov variation `g` (the paper's eq. 5:
/// `dg/dt = -beta g + w`, stationary variance `sigma^2`, so `w` has the density
/// `2 beta sigma^2`).
///
/// The block's state is what remains after compensation, `x = b0 + g - b_est`, whose exact
/// rate is `dx/dt = -beta g + w`. Without a turn-on part (`turn_on_sd = 0`) that is the
/// Gauss-Markov model itself, `dx/dt = -beta x + w`. With one, the three states keep the
/// driving noise and drop the mean reversion `-beta g` (of order `beta sigma`, 1e-12 m/s^3
/// for the paper's accelerometers): `dx/dt = w`. The pure Gauss-Markov form would instead
/// pull the whole estimated turn-on bias back to zero with the correlation time `1/beta`
/// and report a bias (and a levelling) far more certain than it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussMarkov {
    /// Inverse correlation time (1/s).
    pub beta: f64,
    /// Stationary variance of the Gauss-Markov part (unit^2).
    pub sigma2: f64,
    /// Standard deviation of the turn-on constant (unit); 0 for a pure Gauss-Markov error.
    pub turn_on_sd: f64,
}

/// The model of a block without a Gauss-Markov one ([`ErrorBlock::model`]'s default):
/// no decay, no noise, zero at the start.
pub const NO_MODEL: GaussMarkov = GaussMarkov {
    beta: 0.0,
    sigma2: 0.0,
    turn_on_sd: 0.0,
};

impl GaussMarkov {
    pub(crate) fn dynamics(&self) -> Matrix3<f64> {
        let decay = if self.turn_on_sd > 0.0 { 0.0 } else { self.beta };
        Matrix3::from_diagonal_element(-decay)
    }
    pub(crate) fn noise_psd(&self) -> Vector3<f64> {
        Vector3::repeat(2.0 * self.beta * self.sigma2)
    }
    pub(crate) fn initial_sd(&self) -> Vector3<f64> {
        Vector3::repeat((self.turn_on_sd * self.turn_on_sd + self.sigma2).sqrt())
    }
}

/// The current estimate of the IMU errors, removed from every raw sample, and of the
/// antenna lever arm's error, added to the configured lever arm.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuCorrection {
    /// Accelerometer bias (m/s^2).
    pub accel_bias: Vector3<f64>,
    /// Gyro drift (rad/s).
    pub gyro_drift: Vector3<f64>,
    /// Accelerometer scale-factor error.
    pub accel_scale: Vector3<f64>,
    /// Gyro scale-factor error.
    pub gyro_scale: Vector3<f64>,
    /// Correction to the configured antenna lever arm (m, body frame); not applied to
    /// the samples.
    pub lever_arm: Vector3<f64>,
    /// The estimates of the states of aiding sources' blocks ([`BlockKind::Aiding`]), in
    /// the order of the layout (`StateLayout::extra_slot`); zero beyond them.
    pub extra: [f64; MAX_EXTRA],
}

/// Room for the estimates of the aiding sources' states in [`ImuCorrection::extra`] (a
/// barometer's bias, a receiver clock's bias and drift, offsets between constellations,
/// the carrier phase's copies of the previous epoch, the code's correlated error, the
/// satellites' broadcast errors): small, as the compensation is copied with every epoch.
pub const MAX_EXTRA: usize = 21;

impl ImuCorrection {
    /// The compensated sample: `(raw - bias dt) / (1 + scale)`, per axis, with `dt` the
    /// sample interval.
    #[inline]
    pub fn apply(&self, raw: &ImuSample, dt: f64) -> ImuSample {
        let dtheta = (raw.dtheta_b - self.gyro_drift * dt).component_div(&(Vector3::repeat(1.0) + self.gyro_scale));
        let dv = (raw.dv_b - self.accel_bias * dt).component_div(&(Vector3::repeat(1.0) + self.accel_scale));
        ImuSample {
            time: raw.time,
            dtheta_b: dtheta,
            dv_b: dv,
        }
    }
}
