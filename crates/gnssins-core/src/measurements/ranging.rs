//! Tight coupling: each tracked satellite's pseudorange and range rate (Doppler) as a
//! measurement of its own (Groves 2013, Sec. 14.3.3), with the receiver clock's bias and
//! drift as states ([`ReceiverClock`]) and an offset of each further constellation's
//! time against the first's ([`SystemOffsets`]).
//!
//! The satellites come prepared ([`crate::gnss::observables`]): position, velocity and
//! clock at transmission. At the pass's state, per satellite, with the antenna at `r`
//! (ECEF, from the IMU through the lever arm, [`crate::geometry`]) and its velocity `v`:
//!
//! * range `rho = |R(tau) r_s - r|`, `R(tau)` the Earth's turn during the travel time
//!   `tau = rho / c`; line of sight `e = (R r_s - r) / rho`; the antenna taken back to
//!   `r - v b / c`, where it was when the signals arrived (the epoch's time tag is the
//!   receiver clock's reading, late by the bias `b`);
//! * pseudorange `rho + b + b_sys - c dt_s + I + T`, with `b` the clock bias, `b_sys` the
//!   system's offset, `c dt_s` the satellite clock less its group delay, `I` the broadcast
//!   (Klobuchar) ionosphere at the signal's frequency and `T` the Saastamoinen
//!   troposphere ([`crate::gnss::atmosphere`]);
//! * range rate `e0 . (v_s - v) + d - c ddt_s + omega_e / c (v_sx r_y + r_sx v_y - v_sy
//!   r_x - r_sy v_x)` with `e0` the line of sight without the turn, `d` the clock drift,
//!   the last term the time derivative of the Sagnac correction (as RTKLIB's `resdop`).
//!
//! With the core error state (estimate minus truth) the predicted range misses
//! `-e_n . dr_ant`, `e_n` the line of sight in NED and `dr_ant` the antenna position's
//! error ([`super::gnss_position::jacobian`]); the range rate `-e_n . dv_ant`
//! ([`super::gnss_velocity::jacobian`]; the line of sight's own turn with the position,
//! `|v_s - v| / rho`, up to 2e-4 (m/s)/m, is neglected). The clock states are, as every
//! block's, truth minus estimate (fed back by adding): they enter with `-1`. `z` is
//! predicted minus measured, each satellite gated on its own
//! ([`crate::kalman::Gating::PerComponent`]): a bad satellite is left out, not its epoch.
//!
//! Noise: a satellite at elevation `el` has the standard deviation `sd_zenith / sin(el)`
//! for both kinds, or with [`Weighting::Cn0`] `sd_zenith 10^((C_ref - C/N0) / 20)` from its
//! signal's carrier-to-noise density (the sigma-epsilon model, Hartinger and Brunner
//! 1999: variance proportional to `10^(-C/N0 / 10)`); satellites below the elevation mask
//! are not used. A GLONASS pseudorange's sigma is 1.5 times that
//! ([`Constellation::code_sd_factor`], as in single points: the receivers' delays differ
//! by FDMA channel), and every pseudorange's takes the broadcast orbit and clock's error
//! in quadrature ([`SatRange::ephemeris_sd_m`]: 5 m for GLONASS, none for the others);
//! the Dopplers' take neither.
//!
//! That broadcast error is the satellite's, the same in each of its pseudoranges for as
//! long as its message is used: white, it would average away over the epochs and the
//! satellites as it does not. With [`Settings::broadcast_arcs`] it is a state of
//! its own instead ([`BroadcastErrors`]): per satellite and message a stretch of epochs
//! ([`BroadcastArcs`]: a new message, or a gap of more than [`ARC_GAP_S`], starts a new
//! one), over which one of up to [`BROADCAST_SLOTS`] states exists
//! ([`super::Aiding::state_spans`]; fewer where the layout has no room for more,
//! [`BroadcastArcs::of`]'s `slots`), added with the error's sigma, a first-order Gauss-Markov
//! process of that stationary sigma and the given correlation time. The
//! satellite's pseudorange is then predicted `... + s_k` (its row `-1` in the state,
//! truth minus estimate as every block's) with the code's sigma alone. The stretches take
//! the states in the order they start, each the first one free (a greedy colouring of
//! intervals, which needs no more states than stretches overlap); one that finds none
//! keeps the white sigma. The Doppler sees the error's rate (about 1 mm/s against its
//! 5 cm/s) and the carrier's difference between epochs its change over one (below 1 mm):
//! neither is modelled.
//!
//! The code's errors correlated over minutes (multipath, the ionosphere's and
//! troposphere's departures from their models, orbit and clock errors) do not average
//! away as white noise does. Where the layout has a [`RangeError`] block they are
//! modelled as the offset `beta` (NED, m) of the position the codes see from the antenna's:
//! each pseudorange predicted `... - e_n . beta`, its row `+e_n` in `beta`'s states, a
//! first-order Gauss-Markov process per axis. The carrier phase and the Doppler do not see
//! it.

use super::{gnss_position, gnss_velocity, Aiding, Context, Linearization, StateSpan};
use crate::attitude::dcm_from_quat;
use crate::blocks::{ErrorBlock, GaussMarkov};
use crate::earth::{c_en, geodetic_to_ecef};
use crate::error_model::{BlockKind, StateLayout};
use crate::geometry::{point_position, point_velocity};
use crate::gnss::atmosphere::{klobuchar, look_angles, saastamoinen, scale_to, STANDARD_HUMIDITY};
use crate::gnss::ephemeris::{sagnac_rotate, Constellation, C_LIGHT};
use crate::gnss::observables::{RangeEpoch, SatRange};
use crate::kalman::{Gating, LinearizedAny};
use crate::mechanization::NavState;
use crate::CoreError;
use nalgebra::{DMatrix, DVector, Dyn, Matrix3, OMatrix, SMatrix, Vector3};

/// The kind of the receiver clock's block.
pub const CLOCK: BlockKind = BlockKind::Aiding("rx_clock");
/// The kind of the block of the constellations' time offsets.
pub const OFFSETS: BlockKind = BlockKind::Aiding("system_offset");

/// The receiver clock: bias `b` (m, `c dt_r`) and drift `d` (m/s), `db/dt = d + w_b`,
/// `dd/dt = w_d` (Groves 2013, Sec. 14.2.7; Brown and Hwang 2012, Sec. 9.3), the white
/// noises of densities `S_b` (m^2/s) and `S_d` (m^2/s^3) ([`ReceiverClock::from_allan`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReceiverClock {
    /// Density of the bias noise (m^2/s).
    pub bias_psd: f64,
    /// Density of the drift noise (m^2/s^3).
    pub drift_psd: f64,
    /// Standard deviation of the bias at the start, about its estimate from the first
    /// epoch (m).
    pub bias_sd: f64,
    /// Of the drift (m/s).
    pub drift_sd: f64,
}

impl ReceiverClock {
    /// A clock with these densities and starting sigmas.
    pub fn new(bias_psd: f64, drift_psd: f64, bias_sd: f64, drift_sd: f64) -> Self {
        Self {
            bias_psd,
            drift_psd,
            bias_sd,
            drift_sd,
        }
    }

    /// From the Allan variance coefficients `h_0` and `h_-2` of the oscillator: `S_b =
    /// c^2 h_0 / 2`, `S_d = 2 pi^2 c^2 h_-2` (Brown and Hwang 2012, Sec. 9.3).
    pub fn from_allan(h0: f64, h_minus2: f64, bias_sd: f64, drift_sd: f64) -> Self {
        let c2 = C_LIGHT * C_LIGHT;
        Self::new(
            c2 * h0 / 2.0,
            2.0 * std::f64::consts::PI.powi(2) * c2 * h_minus2,
            bias_sd,
            drift_sd,
        )
    }

    /// A temperature-compensated crystal oscillator, the clock of most receivers
    /// (`h_0 = 2e-19`, `h_-2 = 2e-20`, Brown and Hwang 2012, Table 9.1), the bias within
    /// 30 m and the drift within 1 m/s of their first estimates.
    pub fn tcxo() -> Self {
        Self::from_allan(2e-19, 2e-20, 30.0, 1.0)
    }

    /// An oven-controlled crystal oscillator (`h_0 = 8e-20`, `h_-2 = 4e-23`, the same
    /// table), as `tcxo` otherwise.
    pub fn ocxo() -> Self {
        Self::from_allan(8e-20, 4e-23, 30.0, 1.0)
    }
}

impl ErrorBlock for ReceiverClock {
    fn name(&self) -> &'static str {
        "rx_clock"
    }
    fn kind(&self) -> BlockKind {
        CLOCK
    }
    fn dim(&self) -> usize {
        2
    }
    fn state_names(&self) -> Vec<String> {
        vec!["rx_clock_bias".into(), "rx_clock_drift".into()]
    }
    fn dynamics(&self) -> Matrix3<f64> {
        let mut f = Matrix3::zeros();
        f[(0, 1)] = 1.0;
        f
    }
    fn advance_estimate(&self, est: &mut [f64], dt: f64) {
        est[0] += est[1] * dt;
    }
    fn noise_psd(&self) -> Vector3<f64> {
        Vector3::new(self.bias_psd, self.drift_psd, 0.0)
    }
    fn initial_sd(&self) -> Vector3<f64> {
        Vector3::new(self.bias_sd, self.drift_sd, 0.0)
    }
}

/// The time offsets (m) of the further constellations used against the first (in
/// [`Settings::systems`]' order; for GLONASS also the receiver's delay of its FDMA
/// channels against the others' signals): random walks of density `psd` (m^2/s),
/// starting within `sd` of their first estimates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SystemOffsets {
    /// Number of offsets, 1 to 3.
    pub count: usize,
    /// Random-walk density (m^2/s).
    pub psd: f64,
    /// Starting sigma (m).
    pub sd: f64,
}

impl SystemOffsets {
    /// `count` offsets.
    pub fn new(count: usize, psd: f64, sd: f64) -> Self {
        Self { count, psd, sd }
    }
}

impl ErrorBlock for SystemOffsets {
    fn name(&self) -> &'static str {
        "system_offset"
    }
    fn kind(&self) -> BlockKind {
        OFFSETS
    }
    fn dim(&self) -> usize {
        self.count
    }
    fn dynamics(&self) -> Matrix3<f64> {
        Matrix3::zeros()
    }
    fn noise_psd(&self) -> Vector3<f64> {
        Vector3::repeat(self.psd)
    }
    fn initial_sd(&self) -> Vector3<f64> {
        Vector3::repeat(self.sd)
    }
}

/// The kind of the block of the code's correlated error.
pub const RANGE_ERROR: BlockKind = BlockKind::Aiding("range_error");

/// The code's correlated error as an offset of the position the pseudoranges see (NED,
/// m; module docs): per axis a first-order Gauss-Markov process of stationary sigma
/// `sd` and correlation time `1 / beta`, starting at zero within that sigma.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeError {
    /// Stationary sigma north, east, down (m).
    pub sd: Vector3<f64>,
    /// Inverse correlation time (1/s).
    pub beta: f64,
}

impl RangeError {
    /// Stationary sigmas `sd` (north, east, down, m) and correlation time `time_s` (s).
    pub fn new(sd: [f64; 3], time_s: f64) -> Self {
        Self {
            sd: Vector3::from(sd),
            beta: 1.0 / time_s,
        }
    }
}

impl ErrorBlock for RangeError {
    fn name(&self) -> &'static str {
        "range_error"
    }
    fn kind(&self) -> BlockKind {
        RANGE_ERROR
    }
    fn state_names(&self) -> Vec<String> {
        ["north", "east", "down"]
            .iter()
            .map(|a| format!("range_error_{a}"))
            .collect()
    }
    fn dynamics(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal_element(-self.beta)
    }
    fn noise_psd(&self) -> Vector3<f64> {
        self.sd.component_mul(&self.sd) * (2.0 * self.beta)
    }
    fn initial_sd(&self) -> Vector3<f64> {
        self.sd
    }
    fn advance_estimate(&self, est: &mut [f64], dt: f64) {
        decay_mean(est, self.beta, dt);
    }
}

/// The kinds of the blocks of the satellites' broadcast errors, three states each.
pub const BROADCAST: [BlockKind; 3] = [
    BlockKind::Aiding("broadcast_errors_a"),
    BlockKind::Aiding("broadcast_errors_b"),
    BlockKind::Aiding("broadcast_errors_c"),
];

/// The most satellites' broadcast errors that are states at one time.
pub const BROADCAST_SLOTS: usize = 9;

/// A satellite not seen for longer than this (s) starts a new stretch, its error a new
/// state.
pub const ARC_GAP_S: f64 = 30.0;

/// The estimate `est` of first-order Gauss-Markov states of inverse correlation time
/// `beta` moved over `dt`: it decays as the truth's mean does, in either direction of
/// time (a stationary Gauss-Markov process is the same backward).
fn decay_mean(est: &mut [f64], beta: f64, dt: f64) {
    let decay = (-beta * dt.abs()).exp();
    for v in est.iter_mut() {
        *v *= decay;
    }
}

/// Up to three of the satellites' broadcast orbit and clock errors (m, module docs), each
/// a first-order Gauss-Markov process (no turn-on part), the states of block `index` of
/// [`BROADCAST`]; they exist over the stretches of [`BroadcastArcs`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BroadcastErrors {
    /// Which of [`BROADCAST`].
    pub index: usize,
    /// Number of states, 1 to 3.
    pub dim: usize,
    /// Their stationary variance (m^2) and inverse correlation time (1/s).
    pub model: GaussMarkov,
}

impl ErrorBlock for BroadcastErrors {
    fn name(&self) -> &'static str {
        match BROADCAST[self.index] {
            BlockKind::Aiding(n) => n,
            _ => unreachable!("BROADCAST holds aiding blocks"),
        }
    }
    fn kind(&self) -> BlockKind {
        BROADCAST[self.index]
    }
    fn dim(&self) -> usize {
        self.dim
    }
    fn state_names(&self) -> Vec<String> {
        (0..self.dim)
            .map(|i| format!("broadcast_error_{}", 3 * self.index + i + 1))
            .collect()
    }
    fn model(&self) -> &GaussMarkov {
        &self.model
    }
    fn advance_estimate(&self, est: &mut [f64], dt: f64) {
        decay_mean(est, self.model.beta, dt);
    }
}

/// One satellite's stretch of epochs under one broadcast message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arc {
    /// The satellite's system.
    pub system: Constellation,
    /// Its number.
    pub prn: u8,
    /// The message's reference time ([`SatRange::ephemeris_time_s`]).
    pub ephemeris_time_s: f64,
    /// Time of its first epoch (s).
    pub start: f64,
    /// Of its last (s).
    pub end: f64,
    /// The sigma of its error (m).
    pub sd: f64,
    /// Its state, `3 * block + index in the block`, or None when every state was taken.
    pub slot: Option<usize>,
}

/// The stretches of the satellites with a broadcast error of their own in a pass's epochs
/// (module docs), and which of them each epoch's satellites belong to.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BroadcastArcs {
    /// The stretches, in the order they start.
    pub arcs: Vec<Arc>,
    /// Per epoch, where its satellites start in `of`.
    first: Vec<usize>,
    /// Per epoch and satellite, the index of its stretch (`u32::MAX`: none).
    of: Vec<u32>,
    /// The states the stretches take.
    pub slots: usize,
}

impl BroadcastArcs {
    /// The stretches of the satellites of `systems` in `epochs` whose
    /// [`SatRange::ephemeris_sd_m`] is positive, their states assigned out of at most
    /// `slots` (and [`BROADCAST_SLOTS`]).
    pub fn of(epochs: &[RangeEpoch], systems: &[Constellation], slots: usize) -> Self {
        let mut out = Self::default();
        // Per satellite seen so far: (system, number, its open stretch).
        let mut open: Vec<(Constellation, u8, usize)> = Vec::new();
        for e in epochs {
            let t = e.time.sow;
            out.first.push(out.of.len());
            for sat in &e.satellites {
                if !(sat.ephemeris_sd_m > 0.0 && systems.contains(&sat.system)) {
                    out.of.push(u32::MAX);
                    continue;
                }
                let k = open.iter().position(|o| o.0 == sat.system && o.1 == sat.prn);
                let current = k.map(|k| open[k].2).filter(|&a| {
                    let arc = &out.arcs[a];
                    arc.ephemeris_time_s == sat.ephemeris_time_s && t - arc.end <= ARC_GAP_S
                });
                let a = match current {
                    Some(a) => a,
                    None => {
                        out.arcs.push(Arc {
                            system: sat.system,
                            prn: sat.prn,
                            ephemeris_time_s: sat.ephemeris_time_s,
                            start: t,
                            end: t,
                            sd: sat.ephemeris_sd_m,
                            slot: None,
                        });
                        let a = out.arcs.len() - 1;
                        match k {
                            Some(k) => open[k].2 = a,
                            None => open.push((sat.system, sat.prn, a)),
                        }
                        a
                    }
                };
                out.arcs[a].end = t;
                out.of.push(a as u32);
            }
        }
        // The last time each state is taken until.
        let mut taken: Vec<f64> = Vec::new();
        for arc in &mut out.arcs {
            arc.slot = match taken.iter().position(|&end| end < arc.start) {
                Some(k) => Some(k),
                None if taken.len() < slots.min(BROADCAST_SLOTS) => {
                    taken.push(f64::NEG_INFINITY);
                    Some(taken.len() - 1)
                }
                None => None,
            };
            if let Some(k) = arc.slot {
                taken[k] = arc.end;
            }
        }
        out.slots = taken.len();
        out
    }

    /// The blocks that hold the stretches' states, with the correlation time `time_s`
    /// (s).
    pub fn blocks(&self, time_s: f64) -> Vec<BroadcastErrors> {
        let sd = self.arcs.iter().map(|a| a.sd).fold(0.0, f64::max);
        (0..self.slots.div_ceil(3))
            .map(|index| BroadcastErrors {
                index,
                dim: (self.slots - 3 * index).min(3),
                model: GaussMarkov {
                    beta: 1.0 / time_s,
                    sigma2: sd * sd,
                    turn_on_sd: 0.0,
                },
            })
            .collect()
    }

    /// The spans of the stretches' states.
    pub fn spans(&self) -> Vec<StateSpan> {
        self.arcs
            .iter()
            .filter_map(|a| {
                a.slot.map(|k| StateSpan {
                    block: BROADCAST[k / 3],
                    state: k % 3,
                    start: a.start,
                    end: a.end,
                    sd: a.sd,
                })
            })
            .collect()
    }

    /// The stretch of satellite `sat` (its index in the epoch) of epoch `epoch`.
    pub fn arc(&self, epoch: usize, sat: usize) -> Option<&Arc> {
        let i = *self.first.get(epoch)? + sat;
        self.of.get(i).and_then(|&a| self.arcs.get(a as usize))
    }
}

/// How a satellite's sigma follows from the zenith sigma of its kind (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Weighting {
    /// `1 / sin(el)`.
    #[default]
    Elevation,
    /// `10^((reference_dbhz - C/N0) / 20)`, and `1 / sin(el)` for a satellite without a
    /// recorded C/N0.
    Cn0 {
        /// The C/N0 (dB-Hz) at which the sigma is the zenith sigma.
        reference_dbhz: f64,
    },
}

impl Weighting {
    /// The factor on the zenith sigma of a satellite at elevation `el` (rad) with the
    /// C/N0 `cn0` (dB-Hz), if recorded.
    #[inline]
    pub fn factor(&self, el: f64, cn0: Option<f64>) -> f64 {
        match (*self, cn0) {
            (Self::Cn0 { reference_dbhz }, Some(c)) => 10f64.powf((reference_dbhz - c) / 20.0),
            _ => 1.0 / el.sin(),
        }
    }
}

/// How the ranges are used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings<'a> {
    /// The constellations used; the first's time is the receiver clock's, each further
    /// one has an offset state ([`SystemOffsets`]).
    pub systems: &'a [Constellation],
    /// Elevation mask (rad).
    pub elevation_mask: f64,
    /// The broadcast Klobuchar alpha and beta, or None: no ionospheric correction.
    pub klobuchar: Option<([f64; 4], [f64; 4])>,
    /// Whether the Saastamoinen troposphere is removed.
    pub troposphere: bool,
    /// Pseudorange standard deviation at the zenith (m).
    pub pseudorange_sd_m: f64,
    /// Range-rate standard deviation at the zenith (m/s).
    pub range_rate_sd_mps: f64,
    /// Carrier phase standard deviation at the zenith (m), or None: the carrier phases
    /// are not used ([`super::carrier`]).
    pub carrier_sd_m: Option<f64>,
    /// Whether the range rates (Dopplers) are used.
    pub range_rates: bool,
    /// How each satellite's sigma follows from the zenith sigmas.
    pub weighting: Weighting,
    /// The stretches of the epochs' satellites whose broadcast errors are states (their
    /// blocks, [`BroadcastArcs::blocks`], in the layout), or None: those errors white, in
    /// their pseudoranges' sigmas (module docs).
    pub broadcast_arcs: Option<&'a BroadcastArcs>,
}

impl Default for Settings<'_> {
    fn default() -> Self {
        Self {
            systems: &[Constellation::Gps],
            elevation_mask: 10f64.to_radians(),
            klobuchar: None,
            troposphere: true,
            pseudorange_sd_m: 0.5,
            range_rate_sd_mps: 0.05,
            carrier_sd_m: None,
            range_rates: true,
            weighting: Weighting::Elevation,
            broadcast_arcs: None,
        }
    }
}

/// The satellites' epochs of a pass, increasing in time (GPS seconds of week, the
/// filter's time), and how to use them.
#[derive(Debug, Clone, Copy, Default)]
pub struct Input<'a> {
    /// The epochs.
    pub epochs: &'a [RangeEpoch],
    /// Their use.
    pub settings: Settings<'a>,
}

impl Input<'_> {
    /// Refuses epochs out of time order and values that are not finite.
    ///
    /// # Errors
    /// [`CoreError`] naming the epoch.
    pub fn check(&self) -> Result<(), CoreError> {
        let s = &self.settings;
        let bad = |reason: String| {
            Err(CoreError::InvalidParameter {
                name: "gnss_ranges",
                reason,
            })
        };
        if self.epochs.is_empty() {
            return Ok(());
        }
        if s.systems.is_empty() || s.systems.len() > 4 {
            return bad(format!("needs 1 to 4 constellations, got {}", s.systems.len()));
        }
        if !(s.pseudorange_sd_m > 0.0 && s.range_rate_sd_mps > 0.0) {
            return bad("the pseudorange and range-rate sigmas must be positive".into());
        }
        if let Some(a) = s.broadcast_arcs {
            let sats: usize = self.epochs.iter().map(|e| e.satellites.len()).sum();
            if a.first.len() != self.epochs.len() || a.of.len() != sats {
                return bad(format!(
                    "broadcast error stretches of {} epochs and {} satellites, for {} and {sats}",
                    a.first.len(),
                    a.of.len(),
                    self.epochs.len()
                ));
            }
        }
        if !(0.0..std::f64::consts::FRAC_PI_2).contains(&s.elevation_mask) {
            return bad(format!("elevation mask {} rad is not in [0, pi/2)", s.elevation_mask));
        }
        for (i, e) in self.epochs.iter().enumerate() {
            if i > 0 && !(e.time.sow > self.epochs[i - 1].time.sow) {
                return Err(CoreError::NonIncreasingTime {
                    name: "gnss_ranges",
                    index: i,
                    previous: self.epochs[i - 1].time.sow,
                    current: e.time.sow,
                });
            }
            for sat in &e.satellites {
                let finite = sat.position.iter().chain(&sat.velocity).all(|v| v.is_finite())
                    && sat.clock_m.is_finite()
                    && sat.pseudorange.is_finite();
                if !finite {
                    return bad(format!(
                        "epoch {i} (t = {} s), satellite {}{:02}: values that are not finite",
                        e.time.sow,
                        sat.system.letter(),
                        sat.prn
                    ));
                }
            }
        }
        Ok(())
    }
}

/// A satellite's number in the innovation record: its system letter's code times 256
/// plus its number (`G05` is `71 * 256 + 5`).
pub fn label(system: Constellation, prn: u8) -> u32 {
    u32::from(system.letter()) * 256 + u32::from(prn)
}

/// Azimuth and elevation (rad) of every satellite of `epochs` seen from `lat`, `lon`,
/// `height` (rad, rad, m): per epoch and satellite `[time, label, azimuth, elevation]`,
/// for a sky plot (the antenna's own motion over a flight, kilometres against 20 000,
/// turns the directions by a few hundredths of a degree).
pub fn sky(epochs: &[RangeEpoch], lat: f64, lon: f64, height: f64) -> Vec<[f64; 4]> {
    let r = geodetic_to_ecef(lat, lon, height);
    let mut out = Vec::with_capacity(epochs.iter().map(|e| e.satellites.len()).sum());
    for e in epochs {
        for sat in &e.satellites {
            let (az, el) = look_angles(&r, lat, lon, &Vector3::from(sat.position));
            out.push([e.time.sow, f64::from(label(sat.system, sat.prn)), az, el]);
        }
    }
    out
}

/// The antenna at a pass's state: position (ECEF), velocity (ECEF), the local frame and
/// the two error Jacobians.
pub(crate) struct Antenna<const N: usize> {
    r: Vector3<f64>,
    v: Vector3<f64>,
    lat: f64,
    lon: f64,
    height: f64,
    /// ECEF to NED.
    pub(crate) c_ne: Matrix3<f64>,
    /// The antenna position's error (NED) in terms of the error state.
    pub(crate) h_pos: SMatrix<f64, 3, N>,
    h_vel: SMatrix<f64, 3, N>,
}

impl<const N: usize> Antenna<N> {
    pub(crate) fn at(ctx: &Context<'_>) -> Self {
        Self::located(ctx, true)
    }

    /// Where it is, without the Jacobians (left zero): at any `N`, whatever the layout's
    /// blocks (a lever-arm block lies beyond the core states).
    fn located(ctx: &Context<'_>, jacobians: bool) -> Self {
        let s = ctx.state;
        let c_nb = dcm_from_quat(&s.q_nb);
        let lever = ctx.layout.offset(BlockKind::LeverArm);
        let (lat, lon, height) = point_position(s.lat, s.lon, s.height, &c_nb, &ctx.lever_arm_b);
        let pv = point_velocity(s.lat, s.height, &s.v_n, &c_nb, &ctx.omega_ib_b, &ctx.lever_arm_b);
        let c_en_imu = c_en(s.lat, s.lon);
        Self {
            r: geodetic_to_ecef(lat, lon, height),
            v: c_en_imu * pv.v_n,
            lat,
            lon,
            height,
            c_ne: c_en_imu.transpose(),
            h_pos: if jacobians {
                gnss_position::jacobian(&c_nb, &pv.l_n, lever)
            } else {
                SMatrix::zeros()
            },
            h_vel: if jacobians {
                gnss_velocity::jacobian(&pv, &c_nb, &ctx.omega_ib_b, lever)
            } else {
                SMatrix::zeros()
            },
        }
    }

    /// The antenna when the signals arrived: the epoch's time tag is the receiver
    /// clock's, `bias_m / c` late.
    pub(crate) fn at_arrival(mut self, bias_m: f64) -> Self {
        self.r -= self.v * (bias_m / C_LIGHT);
        self
    }
}

/// One satellite seen from the antenna.
pub(crate) struct Seen {
    /// Line of sight, ECEF, antenna to satellite.
    pub(crate) e: Vector3<f64>,
    /// Geometric range (m), with the Earth's turn.
    pub(crate) rho: f64,
    /// Range rate without clocks (m/s).
    rate: f64,
    /// Elevation (rad).
    pub(crate) el: f64,
    /// The ionosphere's group delay (m): the code's delay, the carrier's advance.
    pub(crate) iono: f64,
    /// The troposphere's delay (m).
    pub(crate) tropo: f64,
}

/// Satellite `sat` seen from the antenna `a` at `sow`; the atmosphere's delays only
/// `with_delays` (zero otherwise: a range rate does not need them).
pub(crate) fn see<const N: usize>(
    a: &Antenna<N>,
    sat: &SatRange,
    sow: f64,
    s: &Settings<'_>,
    with_delays: bool,
) -> Seen {
    let rs = Vector3::from(sat.position);
    let vs = Vector3::from(sat.velocity);
    let w = sat.system.omega_e();
    let mut rho = (rs - a.r).norm();
    let mut p = rs;
    for _ in 0..2 {
        p = Vector3::from(sagnac_rotate(&sat.position, rho / C_LIGHT, w));
        rho = (p - a.r).norm();
    }
    let e = (p - a.r) / rho;
    let e0 = (rs - a.r).normalize();
    let rate = e0.dot(&(vs - a.v)) + w / C_LIGHT * (vs.y * a.r.x + rs.y * a.v.x - vs.x * a.r.y - rs.x * a.v.y);
    let (az, el) = look_angles(&a.r, a.lat, a.lon, &p);
    let iono = s.klobuchar.filter(|_| with_delays).map_or(0.0, |(al, be)| {
        scale_to(klobuchar(&al, &be, a.lat, a.lon, az, el, sow), sat.frequency)
    });
    let tropo = if with_delays && s.troposphere && el > 0.0 {
        saastamoinen(a.lat, a.height, el, STANDARD_HUMIDITY)
    } else {
        0.0
    };
    Seen {
        e,
        rho,
        rate,
        el,
        iono,
        tropo,
    }
}

/// The clock terms of a satellite's system: the bias (or drift) estimate plus the
/// system's offset, and the offset's state index.
fn system_offset(ctx: &Context<'_>, systems: &[Constellation], sys: Constellation) -> Option<(f64, Option<usize>)> {
    let j = systems.iter().position(|c| *c == sys)?;
    if j == 0 {
        return Some((0.0, None));
    }
    let slot = ctx.layout.extra_slot(OFFSETS)?;
    let o = ctx.layout.offset(OFFSETS)?;
    let dim = ctx
        .layout
        .blocks()
        .find(|(_, b)| b.kind() == OFFSETS)
        .map_or(0, |(_, b)| b.dim());
    (j <= dim).then(|| (ctx.correction.extra[slot + j - 1], Some(o + j - 1)))
}

/// Which of a satellite's two measurements.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Pseudorange,
    RangeRate,
}

/// The satellites' pseudoranges (`Kind::Pseudorange`) or range rates of a pass as an
/// aiding source.
#[derive(Debug, Clone)]
pub struct Source<'a> {
    input: Input<'a>,
    kind: Kind,
    /// The satellites' stretches with a broadcast error state (pseudoranges only).
    arcs: Option<&'a BroadcastArcs>,
}

impl<'a> Source<'a> {
    /// The pseudoranges of `input`.
    pub fn pseudoranges(input: Input<'a>) -> Self {
        Self {
            input,
            kind: Kind::Pseudorange,
            arcs: input.settings.broadcast_arcs,
        }
    }

    /// The range rates (Dopplers) of `input`.
    pub fn range_rates(input: Input<'a>) -> Self {
        Self {
            input,
            kind: Kind::RangeRate,
            arcs: None,
        }
    }
}

impl<const N: usize> Aiding<N> for Source<'_> {
    fn name(&self) -> &'static str {
        match self.kind {
            Kind::Pseudorange => "gnss_pseudorange",
            Kind::RangeRate => "gnss_range_rate",
        }
    }
    fn check(&self) -> Result<(), CoreError> {
        self.input.check()
    }
    fn epochs(&mut self, _t0: f64, _t1: f64) -> Vec<f64> {
        if self.kind == Kind::RangeRate && !self.input.settings.range_rates {
            return Vec::new();
        }
        self.input.epochs.iter().map(|e| e.time.sow).collect()
    }
    fn follows(&self) -> Option<&'static str> {
        (self.kind == Kind::RangeRate).then_some("gnss_pseudorange")
    }
    fn linearize(&mut self, epoch: usize, ctx: &Context<'_>) -> Option<Linearization<N>> {
        let clock = ctx.layout.offset(CLOCK)?;
        let slot = ctx.layout.extra_slot(CLOCK)?;
        let e = &self.input.epochs[epoch];
        let s = &self.input.settings;
        let a = Antenna::<N>::at(ctx).at_arrival(ctx.correction.extra[slot]);
        // The code's correlated error: its states and estimate (pseudoranges only).
        let beta = match self.kind {
            Kind::Pseudorange => ctx.layout.offset(RANGE_ERROR).zip(ctx.layout.extra_slot(RANGE_ERROR)),
            Kind::RangeRate => None,
        }
        .map(|(o, s)| {
            (
                o,
                Vector3::new(
                    ctx.correction.extra[s],
                    ctx.correction.extra[s + 1],
                    ctx.correction.extra[s + 2],
                ),
            )
        });
        let (col, est, jac, sd0) = match self.kind {
            Kind::Pseudorange => (clock, ctx.correction.extra[slot], &a.h_pos, s.pseudorange_sd_m),
            Kind::RangeRate => (clock + 1, ctx.correction.extra[slot + 1], &a.h_vel, s.range_rate_sd_mps),
        };
        let mut rows: Vec<(f64, SMatrix<f64, 1, N>, f64, u32)> = Vec::with_capacity(e.satellites.len());
        for (j, sat) in e.satellites.iter().enumerate() {
            let Some((offset, offset_col)) = system_offset(ctx, s.systems, sat.system) else {
                continue;
            };
            let measured = match self.kind {
                Kind::Pseudorange => sat.pseudorange,
                Kind::RangeRate => match sat.range_rate {
                    Some(r) => r,
                    None => continue,
                },
            };
            let seen = see(&a, sat, e.time.sow, s, self.kind == Kind::Pseudorange);
            if seen.el < s.elevation_mask {
                continue;
            }
            let e_n = a.c_ne * seen.e;
            let predicted = match self.kind {
                Kind::Pseudorange => {
                    seen.rho + est + offset - sat.clock_m + seen.iono + seen.tropo
                        - beta.map_or(0.0, |(_, b)| e_n.dot(&b))
                }
                // The offsets between systems are taken as constant over an epoch.
                Kind::RangeRate => seen.rate + est - sat.clock_drift_mps,
            };
            // The satellite's broadcast error, where it is a state: its column and estimate.
            let broadcast = self.arcs.and_then(|arcs| arcs.arc(epoch, j)?.slot).and_then(|k| {
                let kind = BROADCAST[k / 3];
                Some((ctx.layout.offset(kind)? + k % 3, ctx.layout.extra_slot(kind)? + k % 3))
            });
            let predicted = predicted + broadcast.map_or(0.0, |(_, x)| ctx.correction.extra[x]);
            let mut h = -(e_n.transpose() * jac);
            h[(0, col)] = -1.0;
            if let Some((c, _)) = broadcast {
                h[(0, c)] = -1.0;
            }
            if let (Kind::Pseudorange, Some(c)) = (self.kind, offset_col) {
                h[(0, c)] = -1.0;
            }
            if let Some((o, _)) = beta {
                for i in 0..3 {
                    h[(0, o + i)] = e_n[i];
                }
            }
            let system = match self.kind {
                Kind::Pseudorange => sat.system.code_sd_factor(),
                Kind::RangeRate => 1.0,
            };
            let sd = sd0 * system * s.weighting.factor(seen.el, sat.cn0);
            // The broadcast orbit and clock's error: the code's alone (the Doppler sees its
            // rate, millimetres per second; the carrier's difference not at all).
            let sd = match self.kind {
                Kind::Pseudorange if broadcast.is_none() => sd.hypot(sat.ephemeris_sd_m),
                _ => sd,
            };
            rows.push((predicted - measured, h, sd * sd, label(sat.system, sat.prn)));
        }
        if rows.is_empty() {
            return None;
        }
        Some(per_satellite(&rows, Vec::new()))
    }
    fn state_spans(&self) -> Vec<StateSpan> {
        self.arcs.map_or_else(Vec::new, BroadcastArcs::spans)
    }
    fn initial_estimates(
        &self,
        state: &NavState,
        lever_arm_b: &Vector3<f64>,
        layout: &StateLayout,
    ) -> Vec<(BlockKind, usize, f64)> {
        if self.kind != Kind::Pseudorange {
            return Vec::new();
        }
        initial_clock(&self.input, state, lever_arm_b, layout)
    }
}

/// The clock's bias and drift and the systems' offsets at the epoch nearest `state`'s
/// time, as the medians of the satellites' residuals at `state` with the clock at zero.
fn initial_clock(
    input: &Input<'_>,
    state: &NavState,
    lever_arm_b: &Vector3<f64>,
    layout: &StateLayout,
) -> Vec<(BlockKind, usize, f64)> {
    let eps = &input.epochs;
    if eps.is_empty() || layout.offset(CLOCK).is_none() {
        return Vec::new();
    }
    let i = eps.partition_point(|e| e.time.sow < state.time);
    let near = [i.saturating_sub(1), i.min(eps.len() - 1)]
        .into_iter()
        .min_by(|a, b| {
            (eps[*a].time.sow - state.time)
                .abs()
                .total_cmp(&(eps[*b].time.sow - state.time).abs())
        })
        .expect("two candidates");
    let e = &eps[near];
    let corr = crate::blocks::ImuCorrection::default();
    let ctx = Context {
        state,
        layout,
        correction: &corr,
        lever_arm_b: *lever_arm_b,
        omega_ib_b: Vector3::zeros(),
        accel_n: Vector3::zeros(),
        window: super::Window::default(),
    };
    let s = &input.settings;
    let mut per_system: Vec<Vec<f64>> = vec![Vec::new(); s.systems.len()];
    let mut drifts = Vec::new();
    // Twice: the second time with the antenna where the first bias says the signals
    // arrived. (Its Jacobians are not needed: the smallest capacity does, without them,
    // whose columns would not hold a lever-arm block's.)
    let mut bias = 0.0;
    for _ in 0..2 {
        per_system.iter_mut().for_each(Vec::clear);
        drifts.clear();
        let a = Antenna::<{ crate::error_model::CORE_DIM }>::located(&ctx, false).at_arrival(bias);
        for sat in &e.satellites {
            let Some(j) = s.systems.iter().position(|c| *c == sat.system) else {
                continue;
            };
            let seen = see(&a, sat, e.time.sow, s, true);
            if seen.el < s.elevation_mask {
                continue;
            }
            per_system[j].push(sat.pseudorange - (seen.rho - sat.clock_m + seen.iono + seen.tropo));
            if let Some(r) = sat.range_rate {
                drifts.push(r - (seen.rate - sat.clock_drift_mps));
            }
        }
        match median(&mut per_system[0]) {
            Some(b) => bias = b,
            None => return Vec::new(),
        }
    }
    let mut out = vec![(CLOCK, 0, bias)];
    if let Some(d) = median(&mut drifts) {
        out.push((CLOCK, 1, d));
    }
    if layout.offset(OFFSETS).is_some() {
        for (j, v) in per_system.iter_mut().enumerate().skip(1) {
            if let Some(m) = median(v) {
                out.push((OFFSETS, j - 1, m - bias));
            }
        }
    }
    out
}

/// One row per satellite, `(z, H row, variance, label)`, as a measurement gated per
/// satellite, `refused` those the source refuses itself.
pub(crate) fn per_satellite<const N: usize>(
    rows: &[(f64, SMatrix<f64, 1, N>, f64, u32)],
    refused: Vec<bool>,
) -> Linearization<N> {
    let m = rows.len();
    let mut h = OMatrix::<f64, Dyn, nalgebra::Const<N>>::zeros(m);
    for (i, r) in rows.iter().enumerate() {
        h.row_mut(i).copy_from(&r.1);
    }
    Linearization::Any(LinearizedAny {
        z: DVector::from_iterator(m, rows.iter().map(|r| r.0)),
        h,
        r: DMatrix::from_diagonal(&DVector::from_iterator(m, rows.iter().map(|r| r.2))),
        gating: Gating::PerComponent,
        labels: rows.iter().map(|r| r.3).collect(),
        refused,
    })
}

/// The median of `v` (sorted in place), None for none.
pub(crate) fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

#[cfg(test)]
mod tests {
    use super::{BroadcastArcs, BroadcastErrors, Input, Settings, Weighting, ARC_GAP_S, BROADCAST};
    use crate::blocks::ErrorBlock;
    use crate::gnss::ephemeris::{Constellation, SystemTime};
    use crate::gnss::observables::{RangeEpoch, SatRange};

    fn sat(system: Constellation, prn: u8, ephemeris_time_s: f64) -> SatRange {
        SatRange {
            system,
            prn,
            position: [2e7, 0.0, 0.0],
            velocity: [0.0; 3],
            clock_m: 0.0,
            clock_drift_mps: 0.0,
            pseudorange: 2.1e7,
            range_rate: None,
            cn0: None,
            carrier_m: None,
            slip: false,
            frequency: 1.6e9,
            ephemeris_sd_m: if system == Constellation::Glonass { 5.0 } else { 0.0 },
            ephemeris_time_s,
        }
    }

    /// Epochs at 1 Hz from 0 to 99 s: G01 throughout; R01 throughout, its message new at
    /// 50 s; R02 over 0-20 s and 60-99 s (a gap); R03 over 10-30 s.
    fn epochs() -> Vec<RangeEpoch> {
        (0..100)
            .map(|k| {
                let t = f64::from(k);
                let mut satellites = vec![
                    sat(Constellation::Gps, 1, 0.0),
                    sat(Constellation::Glonass, 1, if t < 50.0 { 0.0 } else { 1800.0 }),
                ];
                if t <= 20.0 || t >= 60.0 {
                    satellites.push(sat(Constellation::Glonass, 2, 0.0));
                }
                if (10.0..=30.0).contains(&t) {
                    satellites.push(sat(Constellation::Glonass, 3, 0.0));
                }
                RangeEpoch {
                    time: SystemTime { week: 2300, sow: t },
                    satellites,
                }
            })
            .collect()
    }

    #[test]
    fn stretches_split_at_new_messages_and_gaps_and_share_the_states() {
        const { assert!(40.0 > ARC_GAP_S) };
        let eps = epochs();
        let systems = [Constellation::Gps, Constellation::Glonass];
        let a = BroadcastArcs::of(&eps, &systems, 9);
        let got: Vec<(u8, f64, f64, Option<usize>)> = a.arcs.iter().map(|x| (x.prn, x.start, x.end, x.slot)).collect();
        // In the order they start; each takes the first state free (strictly after the
        // end of the stretch before in it): R03 a third, R01's second message the first
        // (its first message ended the second before), R02 after its gap the second.
        assert_eq!(
            got,
            vec![
                (1, 0.0, 49.0, Some(0)),
                (2, 0.0, 20.0, Some(1)),
                (3, 10.0, 30.0, Some(2)),
                (1, 50.0, 99.0, Some(0)),
                (2, 60.0, 99.0, Some(1)),
            ]
        );
        assert_eq!(a.slots, 3);
        // GPS has no broadcast error of its own; every GLONASS row has its stretch.
        assert_eq!(a.arc(0, 0), None);
        assert_eq!(a.arc(55, 1).map(|x| (x.prn, x.start)), Some((1, 50.0)));
        assert_eq!(a.arc(15, 3).map(|x| x.prn), Some(3));
        let spans = a.spans();
        assert_eq!(spans.len(), 5);
        assert_eq!((spans[3].block, spans[3].state, spans[3].sd), (BROADCAST[0], 0, 5.0));
        // With room for two states the third stretch stays white.
        let two = BroadcastArcs::of(&eps, &systems, 2);
        let slots: Vec<Option<usize>> = two.arcs.iter().map(|x| x.slot).collect();
        assert_eq!(slots, vec![Some(0), Some(1), None, Some(0), Some(1)]);
        assert_eq!(two.spans().len(), 4);
        // The stretches go with their epochs: the filter refuses those of others.
        let with = |epochs| Input {
            epochs,
            settings: Settings {
                systems: &systems,
                broadcast_arcs: Some(&a),
                ..Default::default()
            },
        };
        assert!(with(&eps).check().is_ok());
        let e = with(&eps[..50]).check().unwrap_err().to_string();
        assert!(
            e.contains("stretches of 100 epochs and 282 satellites, for 50 and 142"),
            "{e}"
        );
        // Without GLONASS among the systems used: none.
        assert!(BroadcastArcs::of(&eps, &[Constellation::Gps], 9).arcs.is_empty());
        // Blocks of three states each, the last with what remains.
        let mut seven = a.clone();
        seven.slots = 7;
        let b: Vec<BroadcastErrors> = seven.blocks(3600.0);
        assert_eq!(b.iter().map(|x| x.dim).collect::<Vec<_>>(), vec![3, 3, 1]);
        assert_eq!(b[2].state_names(), vec!["broadcast_error_7"]);
        assert_eq!(b[1].kind(), BROADCAST[1]);
        assert!((b[0].noise_psd()[0] - 2.0 * 25.0 / 3600.0).abs() < 1e-15);
    }

    #[test]
    fn weights_by_strength_or_elevation() {
        let w = Weighting::Cn0 { reference_dbhz: 45.0 };
        let el = 30f64.to_radians();
        // At the reference the zenith sigma; 20 dB weaker ten times it; 6 dB stronger half.
        assert!((w.factor(el, Some(45.0)) - 1.0).abs() < 1e-12);
        assert!((w.factor(el, Some(25.0)) - 10.0).abs() < 1e-12);
        assert!((w.factor(el, Some(51.0)) - 10f64.powf(-0.3)).abs() < 1e-12);
        // Without a strength, and by elevation: 1 / sin(el).
        assert!((w.factor(el, None) - 2.0).abs() < 1e-12);
        assert!((Weighting::Elevation.factor(el, Some(25.0)) - 2.0).abs() < 1e-12);
    }
}
