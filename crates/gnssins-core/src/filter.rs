//! A pass of the loosely coupled error-state Kalman filter, forward or backward in time:
//! schedules the IMU samples and the measurements in time order, closed loop.
//!
//! * Every IMU sample is compensated with the current IMU error estimates
//!   ([`ImuCorrection`]) and mechanized ([`crate::mechanization`]).
//! * The covariance is propagated after every IMU sample that contains a slot boundary
//!   of `covariance_interval_s` counted from the first epoch (the same samples forward
//!   and backward) and up to every measurement, with `F` evaluated at the current state and
//!   the mean compensated specific force and rate since the last propagation
//!   ([`crate::error_model`]).
//! * A measurement is applied at its own time: the IMU sample whose interval contains it
//!   is split there (increments shared in proportion to time), so there is no error from
//!   the offset between a GNSS epoch and the nearest IMU sample.
//! * After every accepted update the estimated errors are fed back into the nominal state
//!   and into the IMU compensation, and the error estimate is reset to zero.
//! * Backward, the samples are mechanized in reverse ([`step_backward`]) and the
//!   covariance propagated in reverse time (see [`run_pass`]).

use crate::attitude::dcm_from_quat;
use crate::blocks::ImuCorrection;
use crate::error_model::{BlockKind, CoreNoise, Nominal, StateLayout, ATT, CORE_DIM, POS, VEL};
use crate::imu::ImuSample;
use crate::kalman::{Kalman, Linearized, LinearizedAny, UpdateOutcome};
use crate::measurements::nhc::NhcConfig;
pub use crate::measurements::Inputs;
use crate::measurements::{sources, Aiding, Context, GnssPosition, GnssVelocity, Linearization, Window};
use crate::mechanization::{compensate, step_backward, step_forward, Direction, NavState};
use crate::CoreError;
use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};

/// Largest supported number of error states (9 core + nine 3-state blocks, or their
/// equivalent: a multi-constellation tight run with the carrier phase and the GLONASS
/// satellites' broadcast errors): the largest of [`crate::error_model::CAPACITIES`]. The
/// solution at every epoch carries this many sigmas: each further capacity makes every
/// run's copies larger (27 to 36 changed a 1 h flight's filter time by under 0.1 s and
/// its peak memory from 0.61 to 0.64 GB, `bench/bench_flights.py`).
pub const MAX_STATES: usize = 36;
/// Pieces of a sample shorter than this (s) are not mechanized separately.
const MIN_PIECE_S: f64 = 1e-9;
/// Time constant of the low-pass of the vehicle's acceleration that the constraints'
/// slip and suspension pitch use (s): it lags the acceleration by this much and cuts the
/// accelerometers' vibration noise by about `sqrt(2 tau / dt)`.
pub const NHC_ACCEL_SMOOTHING_S: f64 = 0.05;

/// Settings of the filter pass (SI units).
#[derive(Debug, Clone, PartialEq)]
pub struct FilterConfig {
    /// White noise of the IMU.
    pub noise: CoreNoise,
    /// IMU centre to antenna phase centre, body frame (m).
    pub lever_arm_b: Vector3<f64>,
    /// Interval of the covariance propagation (s).
    pub covariance_interval_s: f64,
    /// Gate on the normalized innovation `sqrt(nu^T S^-1 nu)` of every measurement.
    pub gate: f64,
    /// After this many GNSS position epochs rejected in a row the next one is applied
    /// whatever its innovation (0: never), so that a filter whose own sigma has become too
    /// small cannot reject its way into free-inertial divergence.
    pub max_rejected_run: usize,
    /// Zero-velocity update: standard deviation (m/s) and interval (s).
    pub zupt_sd_mps: f64,
    /// Interval between zero updates in a static period (s).
    pub zupt_interval_s: f64,
    /// Whether to apply zero angular rate updates with the zero-velocity updates.
    pub zaru: bool,
    /// Standard deviation of a zero angular rate update (rad/s).
    pub zaru_sd_radps: f64,
    /// Static periods (GPS s) in which the zero updates apply.
    pub static_intervals: Vec<(f64, f64)>,
    /// Non-holonomic constraint updates of a ground vehicle (None: off).
    pub nhc: Option<NhcConfig>,
    /// Keep every `decimation`-th IMU epoch in the output (and the last).
    pub decimation: usize,
}

impl FilterConfig {
    /// The default settings (those of `gnssins process`, docs/configuration.md) for an
    /// IMU with the given white noise and an antenna at `lever_arm_b`.
    pub fn with_defaults(noise: CoreNoise, lever_arm_b: Vector3<f64>) -> Self {
        Self {
            noise,
            lever_arm_b,
            covariance_interval_s: 0.02,
            gate: 5.0,
            max_rejected_run: 25,
            zupt_sd_mps: 0.002,
            zupt_interval_s: 0.2,
            zaru: true,
            zaru_sd_radps: 1e-5,
            static_intervals: Vec::new(),
            nhc: None,
            decimation: 1,
        }
    }
}

/// Initial standard deviations of the core error states.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitialUncertainty {
    /// Position, north/east/down (m).
    pub position_m: Vector3<f64>,
    /// Velocity, north/east/down (m/s).
    pub velocity_mps: Vector3<f64>,
    /// Attitude error about north/east/down (rad): the part not explained by
    /// `alignment_coupling`.
    pub attitude_rad: Vector3<f64>,
    /// A static alignment's attitude error as a function of the IMU biases
    /// (`eps = A_a b_a + A_g d_g`, see [`crate::alignment::alignment_coupling`]); used where
    /// the layout has the bias blocks, so the filter knows that levelling and
    /// gyrocompassing errors are the biases seen through gravity and earth rate.
    pub alignment_coupling: Option<(Matrix3<f64>, Matrix3<f64>)>,
    /// A gyro drift measured before the pass (estimate and sigma per axis, rad/s): the pass
    /// compensates it from the start and, where the layout has the drift block, starts
    /// that block's sigma there instead of at the turn-on value.
    pub gyro_drift: Option<(Vector3<f64>, Vector3<f64>)>,
    /// The body-to-NED rotation through which the initial position was taken from a GNSS
    /// antenna position and the configured lever arm: where the layout has the lever-arm
    /// block, the initial position error then contains `c_nb dl` (`dl` the lever-arm
    /// state), so position and lever arm start correlated (`P_rl = c_nb P_l`).
    pub position_from_antenna: Option<Matrix3<f64>>,
}

/// One measurement epoch as the filter saw it (or one component of it, for a source
/// gated per component); its components are in the [`Innovations`] that holds it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InnovationRecord {
    /// GPS time (s).
    pub time: f64,
    /// The source: its index in [`crate::measurements::sources`] (the name in
    /// [`Innovations::names`]).
    pub source: u16,
    /// Number of components.
    pub dim: u16,
    /// The source's number for the component (a satellite's, say), 0 for none.
    pub label: u32,
    /// Where the components start in [`Innovations::values`] and [`Innovations::sd`].
    pub start: usize,
    /// Normalized innovation `sqrt(nu^T S^-1 nu)`.
    pub normalized: f64,
    /// `ln det S` of the innovation covariance (for the log-likelihood).
    pub log_det_s: f64,
    /// The record's exact terms of its epoch's log-likelihood: `normalized` and
    /// `log_det_s` themselves, or for a component of an epoch gated per component, those
    /// of its innovation given the epoch's components before it
    /// ([`crate::kalman::UpdateOutcomeAny::sequential`]).
    pub sequential: (f64, f64),
    /// Whether it was applied (false: rejected by the gate).
    pub accepted: bool,
    /// Applied although above the gate, after `max_rejected_run` rejections in a row.
    pub forced: bool,
}

/// The innovation record of a pass: every measurement epoch, accepted or not, in time
/// order, each with any number of components.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Innovations {
    /// Names of the sources, by [`InnovationRecord::source`].
    pub names: Vec<&'static str>,
    /// The epochs.
    pub records: Vec<InnovationRecord>,
    /// Innovations (predicted minus measured) of all records, one after the other.
    pub values: Vec<f64>,
    /// Standard deviation of each innovation component (`sqrt(S_ii)`), as `values`.
    pub sd: Vec<f64>,
}

impl Innovations {
    /// The innovation components of `r`.
    pub fn innovation(&self, r: &InnovationRecord) -> &[f64] {
        &self.values[r.start..r.start + r.dim as usize]
    }

    /// The standard deviations of the components of `r`.
    pub fn innovation_sd(&self, r: &InnovationRecord) -> &[f64] {
        &self.sd[r.start..r.start + r.dim as usize]
    }

    /// The name of the source of `r`.
    pub fn name(&self, r: &InnovationRecord) -> &'static str {
        self.names[r.source as usize]
    }

    /// Number of records.
    pub fn len(&self) -> usize {
        self.records.len()
    }

    /// Whether there is none.
    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }

    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        time: f64,
        source: usize,
        label: u32,
        nu: &[f64],
        var: &[f64],
        normalized: f64,
        log_det_s: f64,
        sequential: (f64, f64),
        accepted: bool,
        forced: bool,
    ) {
        let start = self.values.len();
        self.values.extend_from_slice(nu);
        self.sd.extend(var.iter().map(|v| v.max(0.0).sqrt()));
        self.records.push(InnovationRecord {
            time,
            source: source as u16,
            dim: nu.len() as u16,
            label,
            start,
            normalized,
            log_det_s,
            sequential,
            accepted,
            forced,
        });
    }
}

/// The solution at one output epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Epoch {
    /// Navigation state (feedback applied).
    pub state: NavState,
    /// Standard deviation of every error state (first `n_states` used).
    pub sd: [f64; MAX_STATES],
    /// Standard deviations of roll, pitch, heading (rad).
    pub sd_euler: Vector3<f64>,
    /// IMU error estimates in use.
    pub correction: ImuCorrection,
}

/// Output of a filter pass.
#[derive(Debug, Clone, Default)]
pub struct FilterOutput {
    /// Number of error states.
    pub n_states: usize,
    /// Solution at the output epochs.
    pub epochs: Vec<Epoch>,
    /// Every measurement epoch, accepted or not.
    pub innovations: Innovations,
}

/// What a pass shows its [`PassSink`] at an IMU epoch, after everything up to that
/// epoch (forward) or down to it (backward) has been processed.
#[derive(Debug, Clone, Copy)]
pub struct EpochView<'a, const N: usize> {
    /// Index of the IMU epoch.
    pub index: usize,
    /// Navigation state (feedback applied).
    pub state: &'a NavState,
    /// IMU error estimates in use.
    pub correction: &'a ImuCorrection,
    /// Error covariance.
    pub p: &'a SMatrix<f64, N, N>,
    /// Changes whenever `p` (and with it `correction`) changes.
    pub p_version: u64,
    /// The raw IMU sample of this epoch (the one ending at it; the first sample for the
    /// first epoch) and its interval (s).
    pub sample: &'a ImuSample,
    /// Interval of `sample` (s).
    pub dt: f64,
}

impl<const N: usize> EpochView<'_, N> {
    /// The compensated specific force and angular rate of the epoch's sample, body frame.
    pub fn body_rates(&self, correction: &ImuCorrection) -> (Vector3<f64>, Vector3<f64>) {
        let c = correction.apply(self.sample, self.dt);
        (c.dv_b / self.dt, c.dtheta_b / self.dt)
    }
}

/// Receives the solution of a pass at every IMU epoch, in processing order (increasing
/// index forward, decreasing backward).
pub trait PassSink<const N: usize> {
    /// One epoch.
    ///
    /// # Errors
    /// Whatever the sink cannot do (it ends the pass).
    fn epoch(&mut self, view: &EpochView<'_, N>) -> Result<(), CoreError>;
}

/// Standard deviations of the error states and of the Euler angles, computed once per
/// change of the covariance.
#[derive(Debug, Clone)]
pub struct SdCache {
    key: Option<u64>,
    sd: [f64; MAX_STATES],
    sd_euler: Vector3<f64>,
}

impl Default for SdCache {
    fn default() -> Self {
        Self {
            key: None,
            sd: [f64::NAN; MAX_STATES],
            sd_euler: Vector3::zeros(),
        }
    }
}

impl SdCache {
    /// The sigmas of `p` at attitude `q_nb`, recomputed only when `key` changes (between
    /// covariance changes the attitude moves by at most one propagation interval).
    pub fn get<const N: usize>(
        &mut self,
        key: u64,
        p: &SMatrix<f64, N, N>,
        q_nb: &UnitQuaternion<f64>,
    ) -> (&[f64; MAX_STATES], &Vector3<f64>) {
        if self.key != Some(key) {
            self.key = Some(key);
            self.sd = [f64::NAN; MAX_STATES];
            for (i, v) in self.sd.iter_mut().enumerate().take(N) {
                *v = p[(i, i)].max(0.0).sqrt();
            }
            self.sd_euler = euler_sd(q_nb, &p.fixed_view::<3, 3>(ATT, ATT).into_owned());
        }
        (&self.sd, &self.sd_euler)
    }
}

/// Keeps every `decimation`-th epoch (counted from the first IMU epoch) and the last, in
/// time order once [`Decimated::into_epochs`] is called.
#[derive(Debug, Clone)]
pub struct Decimated {
    decimation: usize,
    last: usize,
    epochs: Vec<Epoch>,
    cache: SdCache,
}

impl Decimated {
    /// For a record of `n` IMU epochs.
    pub fn new(n: usize, decimation: usize) -> Self {
        let decimation = decimation.max(1);
        Self {
            decimation,
            last: n.saturating_sub(1),
            epochs: Vec::with_capacity(n / decimation + 2),
            cache: SdCache::default(),
        }
    }

    /// Whether epoch `index` is kept.
    pub fn keeps(&self, index: usize) -> bool {
        index % self.decimation == 0 || index == self.last
    }

    /// Keeps `epoch` (at IMU epoch `index`) if it is one of the kept ones.
    pub fn push(&mut self, index: usize, epoch: Epoch) {
        if self.keeps(index) {
            self.epochs.push(epoch);
        }
    }

    /// The kept epochs in time order.
    pub fn into_epochs(mut self) -> Vec<Epoch> {
        if self.epochs.len() > 1 && self.epochs[0].state.time > self.epochs[1].state.time {
            self.epochs.reverse();
        }
        self.epochs
    }
}

impl<const N: usize> PassSink<N> for Decimated {
    fn epoch(&mut self, v: &EpochView<'_, N>) -> Result<(), CoreError> {
        if self.keeps(v.index) {
            let (sd, sd_euler) = self.cache.get(v.p_version, v.p, &v.state.q_nb);
            let e = Epoch {
                state: *v.state,
                sd: *sd,
                sd_euler: *sd_euler,
                correction: *v.correction,
            };
            self.epochs.push(e);
        }
        Ok(())
    }
}

/// The final solution at one IMU epoch, for products written at the full IMU rate
/// (SBET and its error file).
#[derive(Debug, Clone, Copy)]
pub struct SolutionSample<'a> {
    /// Index of the IMU epoch.
    pub index: usize,
    /// Navigation state.
    pub state: &'a NavState,
    /// Compensated specific force of the epoch's IMU sample, body frame (m/s^2).
    pub specific_force_b: Vector3<f64>,
    /// Compensated angular rate of the epoch's IMU sample, body frame (rad/s).
    pub angular_rate_b: Vector3<f64>,
    /// Standard deviations of the error states (first `n_states` used).
    pub sd: &'a [f64; MAX_STATES],
    /// Standard deviations of roll, pitch, heading (rad).
    pub sd_euler: &'a Vector3<f64>,
}

/// Receives the final solution at every epoch of its part of the record exactly once, in
/// increasing or decreasing index order (see [`SplitSolution`]).
pub trait SolutionSink {
    /// One epoch.
    ///
    /// # Errors
    /// [`CoreError::Output`] when the product cannot be written (ends the run).
    fn sample(&mut self, s: &SolutionSample<'_>) -> Result<(), CoreError>;

    /// Whether the sample at `index` needs its Euler-angle sigmas (others may carry NaN
    /// there); by default every sample.
    fn wants_sigmas(&self, _index: usize) -> bool {
        true
    }

    /// After the last sample of the part (e.g. to write what is buffered).
    ///
    /// # Errors
    /// [`CoreError::Output`] when the product cannot be completed.
    fn finish(&mut self) -> Result<(), CoreError> {
        Ok(())
    }
}

/// A product of the final solution at every IMU epoch, which the core hands over in two
/// parts that may be written at the same time from two threads.
pub trait SplitSolution {
    /// Sinks for the `n` epochs split at `m`: the first receives epochs `m - 1` down to
    /// `0` (decreasing), the second epochs `m` up to `n - 1` (increasing). A forward
    /// solution is split at 0, the smoothed solution of passes run one after the other
    /// at `n`.
    ///
    /// # Errors
    /// [`CoreError::Output`] when the product cannot be prepared.
    fn split(&mut self, m: usize) -> Result<[Box<dyn SolutionSink + Send>; 2], CoreError>;
}

/// Told how far a pass has come, about every 1 % of the record; an error ends the run
/// (e.g. the user interrupted it).
pub trait Progress {
    /// `done` of `total` IMU epochs of the pass in `direction` are processed.
    ///
    /// # Errors
    /// Whatever should stop the run.
    fn advance(&mut self, direction: Direction, done: usize, total: usize) -> Result<(), CoreError>;
}

/// A sink that reports progress and passes every epoch on.
pub struct Progressed<'a, S> {
    inner: &'a mut S,
    progress: &'a mut dyn Progress,
    direction: Direction,
    total: usize,
    step: usize,
    count: usize,
}

impl<'a, S> Progressed<'a, S> {
    /// Wraps `inner` for a pass of `total` epochs in `direction`.
    pub fn new(inner: &'a mut S, progress: &'a mut dyn Progress, direction: Direction, total: usize) -> Self {
        Self {
            inner,
            progress,
            direction,
            total,
            step: (total / 100).max(1),
            count: 0,
        }
    }
}

impl<const N: usize, S: PassSink<N>> PassSink<N> for Progressed<'_, S> {
    fn epoch(&mut self, v: &EpochView<'_, N>) -> Result<(), CoreError> {
        self.inner.epoch(v)?;
        self.count += 1;
        if self.count % self.step == 0 || self.count == self.total {
            self.progress.advance(self.direction, self.count, self.total)?;
        }
        Ok(())
    }
}

/// A forward solution: the decimated output, and every epoch to a [`SolutionSink`].
pub struct WithSolution<'s> {
    /// The decimated output.
    pub decimated: Decimated,
    solution: &'s mut dyn SolutionSink,
    cache: SdCache,
}

impl<'s> WithSolution<'s> {
    /// Decimated output as [`Decimated::new`], every epoch to `solution`.
    pub fn new(n: usize, decimation: usize, solution: &'s mut dyn SolutionSink) -> Self {
        Self {
            decimated: Decimated::new(n, decimation),
            solution,
            cache: SdCache::default(),
        }
    }
}

impl<const N: usize> PassSink<N> for WithSolution<'_> {
    fn epoch(&mut self, v: &EpochView<'_, N>) -> Result<(), CoreError> {
        let (sd, sd_euler) = self.cache.get(v.p_version, v.p, &v.state.q_nb);
        let (f_b, w_b) = v.body_rates(v.correction);
        self.solution.sample(&SolutionSample {
            index: v.index,
            state: v.state,
            specific_force_b: f_b,
            angular_rate_b: w_b,
            sd,
            sd_euler,
        })?;
        let epoch = Epoch {
            state: *v.state,
            sd: *sd,
            sd_euler: *sd_euler,
            correction: *v.correction,
        };
        self.decimated.push(v.index, epoch);
        Ok(())
    }
}

/// The epochs of all `sources` within `(t0, t1]` in time order, as (time, source, epoch
/// of the source); at equal times in the order of the sources. A backward pass takes them
/// from the end: there an epoch that [`Aiding::follows`] another at its time is put
/// before it, so that it is still applied after it.
fn schedule<const N: usize>(
    sources: &mut [Box<dyn Aiding<N> + '_>],
    direction: Direction,
    t0: f64,
    t1: f64,
) -> Vec<(f64, u16, u32)> {
    let mut ev: Vec<(f64, u16, u32)> = Vec::new();
    for (k, src) in sources.iter_mut().enumerate() {
        let times = src.epochs(t0, t1);
        ev.reserve(times.len());
        ev.extend(
            times
                .into_iter()
                .enumerate()
                .filter(|(_, t)| *t > t0 && *t <= t1)
                .map(|(i, t)| (t, k as u16, i as u32)),
        );
    }
    // Stable: at equal times in the order of the sources.
    ev.sort_by(|a, b| a.0.total_cmp(&b.0));
    if direction == Direction::Backward {
        let leader: Vec<Option<u16>> = sources
            .iter()
            .map(|s| {
                let name = s.follows()?;
                sources.iter().position(|o| o.name() == name).map(|i| i as u16)
            })
            .collect();
        let mut i = 0;
        while i + 1 < ev.len() {
            let (a, b) = (ev[i], ev[i + 1]);
            if a.0 == b.0 && leader[b.1 as usize] == Some(a.1) {
                ev.swap(i, i + 1);
                i += 2;
            } else {
                i += 1;
            }
        }
    }
    ev
}

/// Checks the GNSS input: increasing time, positive sigma, finite values.
pub fn validate_gnss(gnss: &[GnssPosition]) -> Result<(), CoreError> {
    for (i, g) in gnss.iter().enumerate() {
        let all = [g.time, g.lat, g.lon, g.height, g.sd_neu.x, g.sd_neu.y, g.sd_neu.z];
        if all.iter().any(|x| !x.is_finite()) {
            return Err(CoreError::NonFinite {
                name: "gnss",
                index: i,
                field: "epoch",
            });
        }
        if !(g.sd_neu.min() > 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "gnss",
                reason: format!("epoch {i} (t = {} s): standard deviation must be positive", g.time),
            });
        }
        if !g.cov_ne_ed_dn.iter().all(|c| c.is_finite()) || g.covariance_ned().cholesky().is_none() {
            return Err(CoreError::InvalidParameter {
                name: "gnss",
                reason: format!(
                    "epoch {i} (t = {} s): the covariance (sigmas and correlations) is not positive definite",
                    g.time
                ),
            });
        }
        if i > 0 && !(g.time > gnss[i - 1].time) {
            return Err(CoreError::NonIncreasingTime {
                name: "gnss",
                index: i,
                previous: gnss[i - 1].time,
                current: g.time,
            });
        }
    }
    Ok(())
}

/// Standard deviations of roll, pitch, heading from the attitude-error covariance
/// `p_att` (n frame): `d(euler) = -E^-1 c_bn eps`, with `E` mapping Euler rates to body
/// rates (NaN at pitch +-90 deg).
pub fn euler_sd(q_nb: &UnitQuaternion<f64>, p_att: &Matrix3<f64>) -> Vector3<f64> {
    let e = crate::attitude::euler_from_quat(q_nb);
    let (sr, cr) = e.x.sin_cos();
    let (sp, cp) = e.y.sin_cos();
    let m = Matrix3::new(1.0, 0.0, -sp, 0.0, cr, sr * cp, 0.0, -sr, cr * cp);
    match m.try_inverse() {
        Some(mi) => {
            let j = -mi * dcm_from_quat(q_nb).transpose();
            (j * p_att * j.transpose()).diagonal().map(|v| v.max(0.0).sqrt())
        }
        None => Vector3::repeat(f64::NAN),
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Accumulator {
    dt: f64,
    dv_b: Vector3<f64>,
    dtheta_b: Vector3<f64>,
}

impl Accumulator {
    fn add(&mut self, s: &ImuSample, dt: f64) {
        self.dt += dt;
        self.dv_b += s.dv_b;
        self.dtheta_b += s.dtheta_b;
    }
}

struct Pass<'a, const N: usize> {
    direction: Direction,
    layout: &'a StateLayout,
    cfg: &'a FilterConfig,
    kf: Kalman<N>,
    corr: ImuCorrection,
    state: NavState,
    older: Option<NavState>,
    prev: ImuSample,
    cov: Accumulator,
    /// The IMU increments since each source's previous epoch, for the sources in
    /// `window_sources`.
    windows: Vec<Window>,
    window_sources: Vec<usize>,
    /// The vehicle's acceleration (for a source that wants it): the mechanized velocity
    /// change per sample (so without the updates' jumps), low-passed over
    /// [`NHC_ACCEL_SMOOTHING_S`].
    accel_n: Vector3<f64>,
    wants_acceleration: bool,
    rejected_run: usize,
    /// Counts the changes of `P` (and of `corr`, which changes only with it).
    p_version: u64,
    /// The sources' states coming and going, in the order the pass meets them, the next
    /// one, and which states are absent now (with their number).
    transitions: Vec<Transition>,
    next_transition: usize,
    absent: Vec<bool>,
    absent_count: usize,
    /// The zero pattern of the pass's `F` and `Q_c` while no state comes or goes
    /// ([`crate::error_model::Structure`]), found at the first propagation after a change.
    structure: Option<crate::error_model::Structure>,
    /// The sources' epochs handled at the current time that still settle
    /// ([`Aiding::settle`]).
    unsettled: Vec<(usize, usize)>,
}

/// A source's state added (with its prior sd) or removed at a span's edge
/// ([`Aiding::state_spans`]), in the order of a pass.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Transition {
    time: f64,
    /// Index in the state vector, and the state's slot in [`ImuCorrection::extra`].
    index: usize,
    slot: Option<usize>,
    /// `Some(sd)`: added; `None`: removed.
    add: Option<f64>,
}

impl Transition {
    /// Whether the pass, at time `t`, has reached it: a state exists at the times within
    /// its span, `start <= t <= end`, in both directions (added at the first such time
    /// the pass meets, removed at the first beyond).
    fn due(&self, t: f64, direction: Direction) -> bool {
        match (direction, self.add) {
            (Direction::Forward, Some(_)) => t >= self.time,
            (Direction::Forward, None) => t > self.time,
            (Direction::Backward, Some(_)) => t <= self.time,
            (Direction::Backward, None) => t < self.time,
        }
    }
}

/// The sources' state spans as the transitions of a pass in `direction` (each state's
/// add and remove in the order met; at one time the additions first), and the states
/// with spans (absent outside them); refuses a span of a block the layout lacks, beyond
/// its block, not in time order, touching another of its state, or without a positive sd.
fn transitions<const N: usize>(
    sources: &[Box<dyn Aiding<N> + '_>],
    layout: &StateLayout,
    direction: Direction,
) -> Result<(Vec<Transition>, Vec<usize>), CoreError> {
    let mut spans: Vec<(usize, Option<usize>, f64, f64, f64)> = Vec::new();
    for s in sources {
        for sp in s.state_spans() {
            let bad = |reason: String| CoreError::InvalidParameter { name: s.name(), reason };
            let (o, b) = layout
                .blocks()
                .find(|(_, b)| b.kind() == sp.block)
                .ok_or_else(|| bad(format!("a state span of {:?}, a block the layout lacks", sp.block)))?;
            if sp.state >= b.dim() {
                return Err(bad(format!(
                    "state {} of the {}-state block {}",
                    sp.state,
                    b.dim(),
                    b.name()
                )));
            }
            if !(sp.start.is_finite() && sp.end.is_finite() && sp.start <= sp.end && sp.sd.is_finite() && sp.sd > 0.0) {
                return Err(bad(format!(
                    "state span {} .. {} s with sd {}: finite times in order and a positive sd",
                    sp.start, sp.end, sp.sd
                )));
            }
            let slot = layout.extra_slot(sp.block).map(|e| e + sp.state);
            spans.push((o + sp.state, slot, sp.start, sp.end, sp.sd));
        }
    }
    spans.sort_by(|a, b| a.0.cmp(&b.0).then(a.2.total_cmp(&b.2)));
    if let Some(w) = spans.windows(2).find(|w| w[0].0 == w[1].0 && !(w[0].3 < w[1].2)) {
        return Err(CoreError::InvalidParameter {
            name: "state_spans",
            reason: format!(
                "state {}: the spans {} .. {} and {} .. {} s overlap or touch",
                w[0].0, w[0].2, w[0].3, w[1].2, w[1].3
            ),
        });
    }
    let mut out = Vec::with_capacity(2 * spans.len());
    for &(index, slot, start, end, sd) in &spans {
        let (first, last) = match direction {
            Direction::Forward => (start, end),
            Direction::Backward => (end, start),
        };
        out.push(Transition {
            time: first,
            index,
            slot,
            add: Some(sd),
        });
        out.push(Transition {
            time: last,
            index,
            slot,
            add: None,
        });
    }
    out.sort_by(|a, b| {
        let t = a.time.total_cmp(&b.time);
        let t = if direction == Direction::Forward {
            t
        } else {
            t.reverse()
        };
        t.then(b.add.is_some().cmp(&a.add.is_some()))
    });
    let mut with_spans: Vec<usize> = spans.iter().map(|s| s.0).collect();
    with_spans.dedup();
    Ok((out, with_spans))
}

impl<const N: usize> Pass<'_, N> {
    /// Mechanizes one (piece of a) compensated sample covering `(start, piece.time]`:
    /// forward from `start` to `piece.time`, backward from `piece.time` to `start`. The
    /// coning and sculling correction uses `self.prev`, the compensated sample (or piece)
    /// before it in time.
    fn advance(&mut self, start: f64, piece: ImuSample) {
        let prev = ImuSample {
            time: start,
            ..self.prev
        };
        let inc = compensate(&prev, &piece);
        let mut next = match self.direction {
            Direction::Forward => step_forward(&self.state, self.older.as_ref(), &inc),
            Direction::Backward => step_backward(&self.state, self.older.as_ref(), &inc),
        };
        next.time = match self.direction {
            Direction::Forward => piece.time,
            Direction::Backward => start,
        };
        if self.wants_acceleration {
            let dt = next.time - self.state.time;
            if dt != 0.0 {
                let w = (dt.abs() / NHC_ACCEL_SMOOTHING_S).min(1.0);
                self.accel_n += ((next.v_n - self.state.v_n) / dt - self.accel_n) * w;
            }
        }
        self.older = Some(self.state);
        self.state = next;
        self.cov.add(&piece, inc.dt);
        for &k in &self.window_sources {
            self.windows[k].add(&piece.dv_b, &piece.dtheta_b, inc.dt);
        }
        if self.direction == Direction::Forward {
            self.prev = piece;
        }
    }

    /// Compensates and mechanizes the part `(start, end]` of the raw sample `raw` (interval
    /// `dt`), its increments shared in proportion to time.
    fn advance_part(&mut self, raw: &ImuSample, dt: f64, start: f64, end: f64) {
        let share = (end - start) / dt;
        let part = ImuSample {
            time: end,
            dtheta_b: raw.dtheta_b * share,
            dv_b: raw.dv_b * share,
        };
        let compensated = self.corr.apply(&part, end - start);
        self.advance(start, compensated);
    }

    /// Applies epoch `epoch` of source `k` at the current state. `raw` is the IMU sample
    /// being processed, `dt` its interval (for the angular rate a velocity update needs).
    #[allow(clippy::too_many_arguments)]
    fn handle(
        &mut self,
        sources: &mut [Box<dyn Aiding<N> + '_>],
        k: usize,
        epoch: usize,
        raw: &ImuSample,
        dt: f64,
        log: &mut Innovations,
    ) {
        let src = &mut sources[k];
        let m = src.linearize(epoch, &self.context(k, raw, dt));
        if src.wants_window() {
            self.windows[k] = Window::default();
        }
        if src.wants_settle() {
            self.unsettled.push((k, epoch));
        }
        let counts = src.counts_rejections();
        let accepted = match &m {
            None => return,
            Some(Linearization::One(m)) => self.update(m, k, log),
            Some(Linearization::Two(m)) => self.update(m, k, log),
            Some(Linearization::Three(m)) => self.update(m, k, log),
            Some(Linearization::Any(m)) => self.update_any(m, k, log),
        };
        if counts {
            if accepted {
                self.rejected_run = 0;
            } else {
                self.rejected_run += 1;
            }
        }
    }

    /// What source `k` sees at the current state ([`Context`]).
    fn context(&self, k: usize, raw: &ImuSample, dt: f64) -> Context<'_> {
        Context {
            state: &self.state,
            layout: self.layout,
            correction: &self.corr,
            lever_arm_b: self.cfg.lever_arm_b + self.corr.lever_arm,
            omega_ib_b: self.corr.apply(raw, dt).dtheta_b / dt,
            accel_n: self.accel_n,
            window: self.windows[k],
        }
    }

    /// After the last update at a time: the sources handled there that want it settle
    /// ([`Aiding::settle`]), their copies of the error state made.
    fn settle(&mut self, sources: &mut [Box<dyn Aiding<N> + '_>], raw: &ImuSample, dt: f64) {
        while let Some((k, epoch)) = self.unsettled.pop() {
            let snapshots = sources[k].settle(epoch, &self.context(k, raw, dt));
            for s in snapshots {
                let (Some(o), Some(slot)) = (self.layout.offset(s.block), self.layout.extra_slot(s.block)) else {
                    continue;
                };
                self.kf.copy_into(o, &s.rows);
                self.corr.extra[slot..slot + s.rows.len()].fill(0.0);
                self.p_version += 1;
            }
        }
    }

    fn propagate(&mut self) {
        let a = self.cov;
        if a.dt <= 0.0 {
            return;
        }
        let nom = Nominal {
            state: self.state,
            c_nb: dcm_from_quat(&self.state.q_nb),
            f_b: a.dv_b / a.dt,
            omega_ib_b: a.dtheta_b / a.dt,
        };
        let (mut f, mut q) = self.layout.dynamics::<N>(&nom, &self.cfg.noise);
        if self.absent_count > 0 {
            // An absent state has no dynamics and no noise.
            for i in (0..N).filter(|&i| self.absent[i]) {
                f.row_mut(i).fill(0.0);
                f.column_mut(i).fill(0.0);
                q.row_mut(i).fill(0.0);
                q.column_mut(i).fill(0.0);
            }
        }
        if self.direction == Direction::Backward {
            // In reverse time the kinematic error dynamics change sign; the blocks keep
            // theirs (a stationary Gauss-Markov process is the same backward in time).
            let mut kinematic = f.fixed_rows_mut::<9>(0);
            kinematic *= -1.0;
            // So do the couplings between a block's states (a clock's bias integrating
            // its drift), not their own decay.
            for i in CORE_DIM..N {
                for j in CORE_DIM..N {
                    if i != j {
                        f[(i, j)] = -f[(i, j)];
                    }
                }
            }
        }
        let structure = *self
            .structure
            .get_or_insert_with(|| crate::error_model::Structure::of(&f, &q));
        crate::error_model::propagate_as(&mut self.kf, &f, &q, a.dt, &structure);
        let signed_dt = match self.direction {
            Direction::Forward => a.dt,
            Direction::Backward => -a.dt,
        };
        self.layout.advance_estimates(&mut self.corr, signed_dt);
        self.cov = Accumulator::default();
        self.p_version += 1;
    }

    /// Adds and removes the sources' states whose span edges the pass has reached at
    /// time `t` ([`Transition::due`]); the covariance is propagated first under the
    /// states as they were.
    fn transitions_due(&mut self, t: f64) {
        while let Some(tr) = self.transitions.get(self.next_transition).copied() {
            if !tr.due(t, self.direction) {
                break;
            }
            self.next_transition += 1;
            self.propagate();
            self.set_presence(tr.index, tr.slot, tr.add);
        }
    }

    /// Adds state `index` with sd `add`, or removes it (`None`); its estimate restarts
    /// at zero.
    fn set_presence(&mut self, index: usize, slot: Option<usize>, add: Option<f64>) {
        match add {
            Some(sd) => self.kf.add_state(index, sd),
            None => self.kf.remove_state(index),
        }
        if let Some(s) = slot {
            self.corr.extra[s] = 0.0;
        }
        let absent = add.is_none();
        if self.absent[index] != absent {
            self.absent[index] = absent;
            self.structure = None;
            if absent {
                self.absent_count += 1;
            } else {
                self.absent_count -= 1;
            }
        }
        self.p_version += 1;
    }

    /// The gate of the next update: infinite (forced) after `max_rejected_run`
    /// rejections in a row.
    fn gate(&self) -> (f64, bool) {
        let gate = self.cfg.gate;
        let forced =
            gate.is_finite() && self.cfg.max_rejected_run > 0 && self.rejected_run >= self.cfg.max_rejected_run;
        (if forced { f64::INFINITY } else { gate }, forced)
    }

    fn update<const M: usize>(&mut self, m: &Linearized<M, N>, source: usize, log: &mut Innovations) -> bool {
        let (gate, forced) = self.gate();
        let o: UpdateOutcome<M> = self.kf.update(m, gate);
        log.push(
            self.state.time,
            source,
            0,
            o.innovation.as_slice(),
            o.innovation_var.as_slice(),
            o.normalized,
            o.log_det_s,
            (o.normalized, o.log_det_s),
            o.accepted,
            forced && o.normalized > self.cfg.gate,
        );
        if o.accepted {
            self.feed_back();
            self.p_version += 1;
        }
        o.accepted
    }

    /// An update of any size: one record for a jointly gated epoch, one per component
    /// (with its label) for one gated per component. True if anything was applied.
    fn update_any(&mut self, m: &LinearizedAny<N>, source: usize, log: &mut Innovations) -> bool {
        let (gate, forced) = self.gate();
        let o = self.kf.update_any(m, gate);
        let any = o.accepted.iter().any(|a| *a);
        let nu = o.innovation.as_slice();
        let var = o.innovation_var.as_slice();
        if m.gating == crate::kalman::Gating::Joint {
            let d = o.normalized[0];
            log.push(
                self.state.time,
                source,
                m.labels.first().copied().unwrap_or(0),
                nu,
                var,
                d,
                o.log_det_s[0],
                o.sequential[0],
                any,
                forced && d > self.cfg.gate,
            );
        } else {
            for i in 0..nu.len() {
                let d = o.normalized[i];
                log.push(
                    self.state.time,
                    source,
                    m.labels.get(i).copied().unwrap_or(0),
                    &nu[i..=i],
                    &var[i..=i],
                    d,
                    o.log_det_s[i],
                    o.sequential[i],
                    o.accepted[i],
                    forced && d > self.cfg.gate,
                );
            }
        }
        if any {
            self.feed_back();
            self.p_version += 1;
        }
        any
    }

    /// Closed loop: corrects the nominal state and the IMU compensation, resets `x`.
    fn feed_back(&mut self) {
        let x = self.kf.x;
        crate::error_model::correct_nav(&mut self.state, &x.fixed_rows::<9>(0).into_owned());
        self.layout.feed_back_imu(&x, &mut self.corr);
        self.kf.x = SVector::zeros();
        // The extrapolation base would otherwise see the correction as motion.
        self.older = None;
    }

    /// Shows the sink IMU epoch `index` (raw sample `sample`, interval `dt`).
    fn show<S: PassSink<N>>(&self, sink: &mut S, index: usize, sample: &ImuSample, dt: f64) -> Result<(), CoreError> {
        sink.epoch(&EpochView {
            index,
            state: &self.state,
            correction: &self.corr,
            p: &self.kf.p,
            p_version: self.p_version,
            sample,
            dt,
        })
    }
}

/// Runs the filter over `imu` from `initial`, forward (from the first IMU epoch) or
/// backward in time (from the last). The output epochs are in time order for both, at
/// the same IMU epochs (every `decimation`-th and the last).
///
/// # Errors
/// Bad IMU records, bad GNSS epochs (see [`validate_gnss`]), an unsupported layout size,
/// or invalid settings.
#[allow(clippy::too_many_arguments)]
pub fn run_pass(
    direction: Direction,
    layout: &StateLayout,
    cfg: &FilterConfig,
    imu: &[ImuSample],
    gnss: &[GnssPosition],
    gnss_vel: &[GnssVelocity],
    initial: &NavState,
    init_sd: &InitialUncertainty,
) -> Result<FilterOutput, CoreError> {
    let input = Inputs {
        gnss,
        gnss_vel,
        ..Inputs::default()
    };
    with_states!(
        layout.capacity(),
        decimated_pass(direction, layout, cfg, imu, &input, initial, init_sd)
    )
}

fn decimated_pass<const N: usize>(
    direction: Direction,
    layout: &StateLayout,
    cfg: &FilterConfig,
    imu: &[ImuSample],
    input: &Inputs<'_>,
    initial: &NavState,
    init_sd: &InitialUncertainty,
) -> Result<FilterOutput, CoreError> {
    let mut sink = Decimated::new(imu.len(), cfg.decimation);
    let innovations = run::<N, _>(direction, layout, cfg, imu, input, initial, init_sd, &mut sink)?;
    Ok(FilterOutput {
        n_states: layout.dim(),
        epochs: sink.into_epochs(),
        innovations,
    })
}

fn check_config(cfg: &FilterConfig) -> Result<(), CoreError> {
    let bad = |name: &'static str, reason: &str| {
        Err(CoreError::InvalidParameter {
            name,
            reason: reason.into(),
        })
    };
    if !(cfg.covariance_interval_s > 0.0) {
        return bad("covariance_interval_s", "must be positive");
    }
    if !(cfg.gate > 0.0) {
        return bad("innovation_gate", "must be positive");
    }
    if !(cfg.zupt_sd_mps > 0.0 && cfg.zupt_interval_s > 0.0 && cfg.zaru_sd_radps > 0.0) {
        return bad("zero updates", "sd and interval must be positive");
    }
    if cfg.decimation == 0 {
        return bad("decimation", "must be at least 1");
    }
    if let Some(n) = &cfg.nhc {
        if !(n.sd_mps.min() > 0.0 && n.angle_sd_rad.min() >= 0.0 && n.interval_s > 0.0 && n.min_speed_mps >= 0.0) {
            return bad(
                "nhc",
                "sd and interval must be positive, the angle sd and the speed not negative",
            );
        }
    }
    if !(cfg.noise.velocity_random_walk.min() >= 0.0 && cfg.noise.angle_random_walk.min() >= 0.0) {
        return bad("noise", "random walks must not be negative");
    }
    if cfg.lever_arm_b.iter().any(|x| !x.is_finite()) {
        return bad("lever_arm", "must be finite");
    }
    if cfg
        .static_intervals
        .iter()
        .any(|&(a, b)| !(a.is_finite() && b.is_finite() && b >= a))
    {
        return bad(
            "static_intervals",
            "every interval must be finite, its end not before its start",
        );
    }
    Ok(())
}

/// The most updates a pass schedules (zero-velocity and non-holonomic ones): about 1 GB
/// of schedule; a setting beyond it is refused before anything is allocated.
pub const MAX_SCHEDULED_UPDATES: f64 = 5e7;

/// Refuses settings whose updates over the record `t0 .. t1` would exceed
/// [`MAX_SCHEDULED_UPDATES`], or whose interval is too short to advance the time at all.
fn check_schedule(cfg: &FilterConfig, t0: f64, t1: f64) -> Result<(), CoreError> {
    let span = |a: f64, b: f64| (b.min(t1) - a.max(t0)).max(0.0);
    let steps = |span: f64, dt: f64| if t1 + dt > t1 { span / dt + 1.0 } else { f64::INFINITY };
    let mut zero = 0.0;
    for &(a, b) in &cfg.static_intervals {
        let s = span(a, b);
        if s > 0.0 || (a >= t0 && a <= t1) {
            zero += steps(s, cfg.zupt_interval_s);
        }
    }
    let refuse = |name: &'static str, dt: f64, n: f64| {
        Err(CoreError::InvalidParameter {
            name,
            reason: format!(
                "an update every {dt:e} s would schedule {n:.3e} updates over the record \
                 (at most {MAX_SCHEDULED_UPDATES:e})"
            ),
        })
    };
    if zero > MAX_SCHEDULED_UPDATES {
        return refuse("zupt_interval_s", cfg.zupt_interval_s, zero);
    }
    if let Some(nhc) = &cfg.nhc {
        let n = steps(t1 - t0, nhc.interval_s);
        if n > MAX_SCHEDULED_UPDATES {
            return refuse("nhc_interval_s", nhc.interval_s, n);
        }
    }
    Ok(())
}

/// Runs one pass (see [`run_pass`]), showing `sink` every IMU epoch in processing order;
/// returns the innovation record in time order.
///
/// # Errors
/// As [`run_pass`], and whatever the sink refuses.
#[allow(clippy::too_many_arguments)]
pub fn run<const N: usize, S: PassSink<N>>(
    direction: Direction,
    layout: &StateLayout,
    cfg: &FilterConfig,
    imu: &[ImuSample],
    input: &Inputs<'_>,
    initial: &NavState,
    init_sd: &InitialUncertainty,
    sink: &mut S,
) -> Result<Innovations, CoreError> {
    run_with(direction, layout, cfg, imu, input, initial, init_sd, sink, Vec::new())
}

/// [`run`] with `extra_sources` after the registered ones ([`sources`]): a source
/// outside the registration list (tests of the filter's machinery).
///
/// # Errors
/// As [`run`].
#[allow(clippy::too_many_arguments)]
pub fn run_with<'a, const N: usize, S: PassSink<N>>(
    direction: Direction,
    layout: &StateLayout,
    cfg: &'a FilterConfig,
    imu: &[ImuSample],
    input: &Inputs<'a>,
    initial: &NavState,
    init_sd: &InitialUncertainty,
    sink: &mut S,
    extra_sources: Vec<Box<dyn Aiding<N> + 'a>>,
) -> Result<Innovations, CoreError> {
    check_config(cfg)?;
    validate_gnss(input.gnss)?;
    crate::imu::check_record(imu)?;
    let n = imu.len();
    let mut sd0 = SVector::<f64, N>::zeros();
    sd0.fixed_rows_mut::<3>(POS).copy_from(&init_sd.position_m);
    sd0.fixed_rows_mut::<3>(VEL).copy_from(&init_sd.velocity_mps);
    sd0.fixed_rows_mut::<3>(ATT).copy_from(&init_sd.attitude_rad);
    layout.initial_block_sd(&mut sd0);
    if let (Some((_, sd)), Some(o)) = (init_sd.gyro_drift, layout.offset(BlockKind::GyroDrift)) {
        sd0.fixed_rows_mut::<3>(o).copy_from(&sd);
    }
    let mut kf = Kalman::new(&sd0);
    if let Some((a_acc, a_gyr)) = init_sd.alignment_coupling {
        for (a, kind) in [(a_acc, BlockKind::AccelBias), (a_gyr, BlockKind::GyroDrift)] {
            if let Some(o) = layout.offset(kind) {
                let p_b = kf.p.fixed_view::<3, 3>(o, o).into_owned();
                let cross = a * p_b;
                let att = kf.p.fixed_view::<3, 3>(ATT, ATT) + cross * a.transpose();
                kf.p.fixed_view_mut::<3, 3>(ATT, ATT).copy_from(&att);
                kf.p.fixed_view_mut::<3, 3>(ATT, o).copy_from(&cross);
                kf.p.fixed_view_mut::<3, 3>(o, ATT).copy_from(&cross.transpose());
            }
        }
    }
    if let (Some(c_nb), Some(o)) = (init_sd.position_from_antenna, layout.offset(BlockKind::LeverArm)) {
        let cross = c_nb * kf.p.fixed_view::<3, 3>(o, o);
        let pos = kf.p.fixed_view::<3, 3>(POS, POS) + cross * c_nb.transpose();
        kf.p.fixed_view_mut::<3, 3>(POS, POS).copy_from(&pos);
        kf.p.fixed_view_mut::<3, 3>(POS, o).copy_from(&cross);
        kf.p.fixed_view_mut::<3, 3>(o, POS).copy_from(&cross.transpose());
    }
    let mut state = *initial;
    state.time = match direction {
        Direction::Forward => imu[0].time,
        Direction::Backward => imu[n - 1].time,
    };
    let corr = ImuCorrection {
        gyro_drift: init_sd.gyro_drift.map_or(Vector3::zeros(), |(d, _)| d),
        ..ImuCorrection::default()
    };
    let sample_dt = |k: usize| {
        if k == 0 {
            imu[1].time - imu[0].time
        } else {
            imu[k].time - imu[k - 1].time
        }
    };
    let mut pass = Pass::<N> {
        direction,
        layout,
        cfg,
        kf,
        corr,
        state,
        older: None,
        prev: corr.apply(&imu[0], sample_dt(0)),
        cov: Accumulator::default(),
        windows: Vec::new(),
        window_sources: Vec::new(),
        accel_n: Vector3::zeros(),
        wants_acceleration: false,
        rejected_run: 0,
        p_version: 0,
        transitions: Vec::new(),
        next_transition: 0,
        absent: vec![false; N],
        absent_count: 0,
        structure: None,
        unsettled: Vec::new(),
    };
    check_schedule(cfg, imu[0].time, imu[n - 1].time)?;
    let mut sources = sources::<N>(cfg, input);
    sources.extend(extra_sources);
    for s in &sources {
        s.check()?;
    }
    if !input.ranges.epochs.is_empty() && layout.offset(crate::measurements::ranging::CLOCK).is_none() {
        return Err(CoreError::InvalidParameter {
            name: "gnss_ranges",
            reason: "the satellites' ranges need the receiver clock's block in the states".into(),
        });
    }
    for s in &sources {
        for (kind, i, v) in s.initial_estimates(&pass.state, &cfg.lever_arm_b, layout) {
            if let Some(slot) = layout.extra_slot(kind) {
                pass.corr.extra[slot + i] = v;
            }
        }
    }
    let (changes, with_spans) = transitions(&sources, layout, direction)?;
    // A state with spans exists only within them: absent until its first.
    for &i in &with_spans {
        let slot = changes.iter().find(|t| t.index == i).and_then(|t| t.slot);
        pass.set_presence(i, slot, None);
    }
    pass.transitions = changes;
    pass.transitions_due(pass.state.time);
    let events = schedule(&mut sources, direction, imu[0].time, imu[n - 1].time);
    pass.windows = vec![Window::default(); sources.len()];
    pass.window_sources = (0..sources.len()).filter(|&k| sources[k].wants_window()).collect();
    pass.wants_acceleration = sources.iter().any(|s| s.wants_acceleration());
    // The covariance is propagated (besides at every measurement) after the samples that
    // contain a slot boundary of `covariance_interval_s` counted from the first epoch: the
    // same samples in both directions, so that a forward and a reverse pass change their
    // covariances between the same two epochs (as they do at a measurement) and the
    // smoother recomputes its gain once per change, not twice.
    let slot = |k: usize| ((imu[k].time - imu[0].time) / cfg.covariance_interval_s + 1e-9).floor();
    let owns_grid_line = |k: usize| k >= 1 && slot(k) > slot(k - 1);
    let mut innovations = Innovations {
        names: sources.iter().map(|s| s.name()).collect(),
        records: Vec::with_capacity(events.len()),
        values: Vec::with_capacity(3 * events.len()),
        sd: Vec::with_capacity(3 * events.len()),
    };
    match direction {
        Direction::Forward => {
            pass.show(sink, 0, &imu[0], sample_dt(0))?;
            let mut next_event = 0;
            for k in 1..n {
                let raw = imu[k];
                let t_prev = imu[k - 1].time;
                let dt = raw.time - t_prev;
                let mut t_done = t_prev;
                while next_event < events.len() && events[next_event].0 <= raw.time {
                    let (t_ev, k, i) = events[next_event];
                    next_event += 1;
                    if t_ev - t_done > MIN_PIECE_S {
                        pass.advance_part(&raw, dt, t_done, t_ev);
                        t_done = t_ev;
                    }
                    pass.propagate();
                    pass.transitions_due(t_ev);
                    pass.handle(&mut sources, k as usize, i as usize, &raw, dt, &mut innovations);
                    if events.get(next_event).is_none_or(|e| e.0 != t_ev) {
                        pass.settle(&mut sources, &raw, dt);
                    }
                }
                if raw.time - t_done > MIN_PIECE_S {
                    pass.advance_part(&raw, dt, t_done, raw.time);
                }
                // An event within MIN_PIECE_S of the epoch leaves no piece: pin the epoch.
                pass.state.time = raw.time;
                pass.transitions_due(raw.time);
                if owns_grid_line(k) {
                    pass.propagate();
                }
                pass.show(sink, k, &raw, dt)?;
            }
        }
        Direction::Backward => {
            pass.show(sink, n - 1, &imu[n - 1], sample_dt(n - 1))?;
            let mut next_event = events.len();
            for k in (1..n).rev() {
                let raw = imu[k];
                let t_prev = imu[k - 1].time;
                let dt = raw.time - t_prev;
                pass.prev = pass.corr.apply(&imu[k - 1], sample_dt(k - 1));
                let mut t_done = raw.time;
                while next_event > 0 && events[next_event - 1].0 > t_prev {
                    let (t_ev, k, i) = events[next_event - 1];
                    next_event -= 1;
                    if t_done - t_ev > MIN_PIECE_S {
                        pass.advance_part(&raw, dt, t_ev, t_done);
                        t_done = t_ev;
                    }
                    pass.propagate();
                    pass.transitions_due(t_ev);
                    pass.handle(&mut sources, k as usize, i as usize, &raw, dt, &mut innovations);
                    if next_event == 0 || events[next_event - 1].0 != t_ev {
                        pass.settle(&mut sources, &raw, dt);
                    }
                }
                if t_done - t_prev > MIN_PIECE_S {
                    pass.advance_part(&raw, dt, t_prev, t_done);
                }
                pass.state.time = t_prev;
                pass.transitions_due(t_prev);
                if owns_grid_line(k) {
                    pass.propagate();
                }
                pass.show(sink, k - 1, &imu[k - 1], sample_dt(k - 1))?;
            }
            innovations.records.reverse();
        }
    }
    Ok(innovations)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> FilterConfig {
        FilterConfig::with_defaults(CoreNoise::isotropic(1e-3, 1e-5), Vector3::zeros())
    }

    #[test]
    fn a_schedule_beyond_its_bound_is_refused_before_it_is_made() {
        let (t0, t1) = (345_600.0, 349_200.0);
        let mut c = cfg();
        c.static_intervals = vec![(t0, t0 + 60.0), (t1 - 60.0, t1)];
        assert!(check_schedule(&c, t0, t1).is_ok());
        // An interval that does not advance the time, or too many updates: refused.
        for dt in [1e-300, 1e-12, 1e-6] {
            c.zupt_interval_s = dt;
            let e = check_schedule(&c, t0, t1).unwrap_err();
            assert!(e.to_string().starts_with("zupt_interval_s:"), "{e}");
        }
        // A rest reaching far beyond the record counts only its part within it, and
        // schedules only there.
        c.zupt_interval_s = 0.2;
        c.static_intervals = vec![(0.0, 1e12)];
        assert!(check_schedule(&c, t0, t1).is_ok());
        let input = Inputs::default();
        let mut src = sources::<9>(&c, &input);
        let zupt = src.iter().position(|s| s.name() == "zupt").unwrap() as u16;
        let ev = schedule(&mut src, Direction::Forward, t0, t1);
        // One every 0.2 s of the hour (the last by the accumulated steps just past t1), a
        // zero-velocity and a zero angular rate update each.
        let n_zupt = ev.iter().filter(|e| e.1 == zupt).count();
        assert!((17_999..=18_000).contains(&n_zupt), "{n_zupt}");
        assert_eq!(ev.len(), 2 * n_zupt);
        assert!(ev.iter().all(|(t, _, _)| *t > t0 && *t <= t1));
        // Backward, each zero angular rate update stays after its zero-velocity update.
        let back = schedule(&mut src, Direction::Backward, t0, t1);
        assert!(back
            .chunks(2)
            .all(|p| p[0].0 == p[1].0 && p[1].1 == zupt && p[0].1 == zupt + 1));
        drop(src);
        // Not finite: refused by the configuration check.
        c.static_intervals = vec![(t0, f64::INFINITY)];
        assert!(check_config(&c).is_err());
        // NHC every 1e-6 s over an hour: refused.
        c.static_intervals.clear();
        c.nhc = Some(NhcConfig {
            sd_mps: nalgebra::Vector2::new(0.1, 0.1),
            angle_sd_rad: nalgebra::Vector2::zeros(),
            interval_s: 1e-6,
            min_speed_mps: 1.0,
            point_b: Vector3::zeros(),
            dynamics_rad_per_mps2: nalgebra::Vector2::zeros(),
        });
        let e = check_schedule(&c, t0, t1).unwrap_err();
        assert!(e.to_string().starts_with("nhc_interval_s:"), "{e}");
    }
}
