//! Aiding measurements, one file each. Every source of aiding is one type that holds its
//! own data, gives its epochs, and linearizes itself at each of them into `(z, H, R)` of
//! any dimension (see [`crate::kalman`]) for the error state of a
//! [`StateLayout`]; the filter takes the list [`sources`] builds and merges their epochs in
//! time. A new aiding source is a new file and one line in [`sources`], not an edit of the
//! filter.
//!
//! `z` is always *predicted minus measured*, so that `z = H x + v` with `x` the error
//! state (estimate minus truth).

pub mod baro;
pub mod carrier;
pub mod gnss_position;
pub mod gnss_velocity;
pub mod heading;
pub mod nhc;
pub mod ranging;
pub mod zaru;
pub mod zupt;

pub use gnss_position::GnssPosition;
pub use gnss_velocity::GnssVelocity;
pub use heading::Heading;

use crate::blocks::ImuCorrection;
use crate::error_model::StateLayout;
use crate::filter::FilterConfig;
use crate::kalman::{Linearized, LinearizedAny};
use crate::mechanization::NavState;
use crate::CoreError;
use nalgebra::Vector3;

/// A time span over which one state of a source's own block exists
/// ([`Aiding::state_spans`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateSpan {
    /// The block ([`crate::error_model::BlockKind::Aiding`]).
    pub block: crate::error_model::BlockKind,
    /// The state's index within the block.
    pub state: usize,
    /// First and last time of the span (s), `start <= end`; the spans of one state do not
    /// touch.
    pub start: f64,
    /// Last time (s).
    pub end: f64,
    /// The state's standard deviation when it is added (the prior of a fresh ambiguity).
    pub sd: f64,
}

/// The measurement data of a pass, each in increasing time.
#[derive(Debug, Clone, Copy, Default)]
pub struct Inputs<'a> {
    /// GNSS positions.
    pub gnss: &'a [GnssPosition],
    /// GNSS velocities.
    pub gnss_vel: &'a [GnssVelocity],
    /// Dual-antenna headings.
    pub heading: &'a [Heading],
    /// Barometric heights.
    pub baro: baro::Input<'a>,
    /// The satellites' pseudoranges and range rates (tight coupling).
    pub ranges: ranging::Input<'a>,
}

/// The registered aiding sources of a pass, in the order in which epochs at the same time
/// are applied; a source's index in this list is its kind number in the innovation record.
pub fn sources<'a, const N: usize>(cfg: &'a FilterConfig, input: &Inputs<'a>) -> Vec<Box<dyn Aiding<N> + 'a>> {
    vec![
        Box::new(Listed::new(input.gnss)),
        Box::new(Listed::new(input.gnss_vel)),
        Box::new(Listed::new(input.heading)),
        Box::new(zupt::Source::new(cfg)),
        Box::new(zaru::Source::new(cfg)),
        Box::new(nhc::Source::new(cfg)),
        Box::new(baro::Source::new(input.baro)),
        Box::new(ranging::Source::pseudoranges(input.ranges)),
        Box::new(ranging::Source::range_rates(input.ranges)),
        Box::new(carrier::Source::new(input.ranges)),
    ]
}

/// Names of the registered sources, in the order of [`sources`].
pub fn source_names() -> Vec<&'static str> {
    let cfg = FilterConfig::with_defaults(crate::error_model::CoreNoise::isotropic(0.0, 0.0), Vector3::zeros());
    let names = sources::<{ crate::error_model::CORE_DIM }>(&cfg, &Inputs::default())
        .iter()
        .map(|s| s.name())
        .collect();
    names
}

/// A measurement with a time of its own.
pub trait Timed {
    /// GPS time (s).
    fn time(&self) -> f64;
}

/// A source that is a list of measurements in increasing time (GNSS positions,
/// velocities, headings): its epochs are theirs.
#[derive(Debug, Clone, Copy)]
pub struct Listed<'a, T> {
    /// The measurements.
    pub epochs: &'a [T],
}

impl<'a, T: Timed> Listed<'a, T> {
    /// The source of `epochs` (increasing time).
    pub fn new(epochs: &'a [T]) -> Self {
        Self { epochs }
    }

    /// Their times.
    pub fn times(&self) -> Vec<f64> {
        self.epochs.iter().map(Timed::time).collect()
    }
}

/// IMU increments summed over a window of time.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Window {
    /// Length (s).
    pub dt: f64,
    /// Compensated velocity increment, body frame (m/s).
    pub dv_b: Vector3<f64>,
    /// Compensated angle increment, body frame (rad).
    pub dtheta_b: Vector3<f64>,
}

impl Window {
    /// Adds a compensated sample (or piece) of interval `dt`.
    #[inline]
    pub fn add(&mut self, dv_b: &Vector3<f64>, dtheta_b: &Vector3<f64>, dt: f64) {
        self.dt += dt;
        self.dv_b += dv_b;
        self.dtheta_b += dtheta_b;
    }
}

/// What a source sees at one of its epochs: the pass's state there.
#[derive(Debug, Clone, Copy)]
pub struct Context<'a> {
    /// Navigation state at the epoch (feedback applied).
    pub state: &'a NavState,
    /// The state layout (where the blocks are).
    pub layout: &'a StateLayout,
    /// The error estimates in use (the IMU compensation, the aiding sources' states in
    /// [`ImuCorrection::extra`]).
    pub correction: &'a ImuCorrection,
    /// The configured antenna lever arm plus its current estimated correction, body frame
    /// (m).
    pub lever_arm_b: Vector3<f64>,
    /// Compensated angular rate of the IMU sample being processed, body frame (rad/s).
    pub omega_ib_b: Vector3<f64>,
    /// The vehicle's acceleration, navigation frame (m/s^2), for a source that
    /// [`Aiding::wants_acceleration`]; zero otherwise.
    pub accel_n: Vector3<f64>,
    /// The compensated IMU increments since this source's previous epoch (or the start of
    /// the pass), for a source that [`Aiding::wants_window`]; empty otherwise.
    pub window: Window,
}

/// Copies of linear combinations of the error state into the first states of one of a
/// source's blocks ([`Aiding::settle`], [`crate::kalman::Kalman::copy_into`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot<const N: usize> {
    /// The block copied into.
    pub block: crate::error_model::BlockKind,
    /// One combination per state of the block, from its first.
    pub rows: Vec<nalgebra::SMatrix<f64, 1, N>>,
}

/// A linearized measurement: the fixed-size fast path for 1 to 3 components, or any size.
#[derive(Debug, Clone, PartialEq)]
pub enum Linearization<const N: usize> {
    /// One component.
    One(Linearized<1, N>),
    /// Two components.
    Two(Linearized<2, N>),
    /// Three components.
    Three(Linearized<3, N>),
    /// Any number of components, gated jointly or per component.
    Any(LinearizedAny<N>),
}

/// A source of aiding measurements for an `N`-state filter.
pub trait Aiding<const N: usize> {
    /// The name of the measurement kind (`"gnss_position"`), in reports and files.
    fn name(&self) -> &'static str;

    /// Times of all the source's epochs (GPS s), increasing, as the pass from `t0` to `t1`
    /// uses them; the filter applies those within `(t0, t1]`.
    fn epochs(&mut self, t0: f64, t1: f64) -> Vec<f64>;

    /// Refuses bad data (non-finite values, non-positive sigmas, time not increasing),
    /// before the pass starts.
    ///
    /// # Errors
    /// [`CoreError`] naming the source and the epoch.
    fn check(&self) -> Result<(), CoreError> {
        Ok(())
    }

    /// The measurement of epoch `epoch` (an index into [`Aiding::epochs`]) at `ctx`, or
    /// `None` when it does not apply there.
    fn linearize(&mut self, epoch: usize, ctx: &Context<'_>) -> Option<Linearization<N>>;

    /// Whether this source's rejections count towards the filter's
    /// `max_rejected_run` (after which the next update is applied whatever its
    /// innovation); its acceptance resets the count.
    fn counts_rejections(&self) -> bool {
        false
    }

    /// The times over which the source's own states exist, when they come and go during
    /// the pass (a satellite's carrier-phase ambiguity from its rise to its setting or its
    /// cycle slip): a state with spans exists only at the times within one of them, in
    /// both directions alike (added with its prior sd and no correlation at the first time
    /// in a span the pass meets, removed with its row and column at the first beyond it),
    /// and takes no part in propagation or updates elsewhere. Default: none, every state
    /// lives through the whole pass.
    fn state_spans(&self) -> Vec<StateSpan> {
        Vec::new()
    }

    /// The source whose epoch at the same time this source's epoch is applied right after,
    /// in both directions (a reverse pass otherwise takes the epochs of one time in the
    /// reverse order of the sources): the zero angular rate update after the
    /// zero-velocity update.
    fn follows(&self) -> Option<&'static str> {
        None
    }

    /// Estimates of the source's own states at the start of the pass, from its data at the
    /// initial state `state` (a receiver clock's bias from the first epoch's ranges), as
    /// `(block, state index in the block, value)`; the states' sigmas are then about them.
    /// Default: none, they start at zero.
    fn initial_estimates(
        &self,
        _state: &NavState,
        _lever_arm_b: &Vector3<f64>,
        _layout: &StateLayout,
    ) -> Vec<(crate::error_model::BlockKind, usize, f64)> {
        Vec::new()
    }

    /// Whether [`Aiding::settle`] is wanted.
    fn wants_settle(&self) -> bool {
        false
    }

    /// Called once at each of the source's epochs after the last update of the pass at
    /// its time (its state `ctx` final there), whether or not the source's own
    /// measurement applied: what the source keeps of this epoch for its next (a carrier
    /// phase to difference), and the copies of the error state it wants in its own states
    /// ([`Snapshot`]), their estimates set to zero. Default: nothing.
    fn settle(&mut self, _epoch: usize, _ctx: &Context<'_>) -> Vec<Snapshot<N>> {
        Vec::new()
    }

    /// Whether [`Context::window`] is wanted.
    fn wants_window(&self) -> bool {
        false
    }

    /// Whether [`Context::accel_n`] is wanted.
    fn wants_acceleration(&self) -> bool {
        false
    }
}

#[cfg(test)]
mod span_tests;
#[cfg(test)]
mod tests;
