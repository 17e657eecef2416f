//! Raw GNSS observations of a simulated trajectory's antenna: from broadcast ephemerides
//! (a real navigation file's), each visible satellite's pseudorange, Doppler and signal
//! strength of its system's first signal, as a receiver would record them, with exact
//! truth for each term.
//!
//! Each epoch's time tag `t` is the receiver clock's reading; the signals arrived at
//! `t_r = t - b / c`, `b` the clock's bias (m), with the antenna at `r(t) - v b / c`.
//! The signal's transmission time solves `c (t_r - t_tx) = |R(t_r - t_tx) r_s(t_tx) -
//! r(t_r)|` (three fixed-point steps, below a micrometre), `R` the Earth's turn during
//! the travel. Then
//! `P = rho + b - c (dt_s - TGD) + I + T + n_P` with the receiver clock's bias `b`
//! (a random walk integrating a random-walk drift, [`ClockTruth`]), the satellite clock
//! `dt_s` at `t_tx`, the broadcast Klobuchar ionosphere `I` at the signal's frequency
//! and the Saastamoinen troposphere `T`, and white noise of standard deviation
//! `sd / sin(el)` (or by the signal strength, [`RawConfig::noise_weighting`]). The
//! strength recorded is `30 + 20 sin(el)` dB-Hz. The range rate is the central difference of the noise-free
//! pseudorange's geometric part and satellite clock over +-5 ms plus the clock drift and
//! its own noise; the Doppler is `-rate / lambda` (Hz). The carrier phase (cycles) is
//! `(rho + b - c (dt_s - TGD) - I + T + n_L) / lambda + N`, the ionosphere advancing it,
//! with an integer ambiguity `N` new at each arc (a satellite tracked again after a gap,
//! flagged with the loss-of-lock bit) and cycle slips that change it by 1 to 5 cycles
//! unflagged.
//!
//! Where asked, two errors the filter's models do not have: code multipath, per satellite
//! a first-order Gauss-Markov process of standard deviation `sd_mp / sin(el)` and
//! correlation time `tau_mp` (new at each arc; on the pseudorange alone: the carrier's
//! multipath is a few millimetres), and an ionosphere `(1 + e) I` off the broadcast
//! model by the fraction `e`; and the broadcast orbit and clock's error along each range,
//! per satellite `s_eph (a cos(w t) + b sin(w t))` with `a`, `b` standard normal drawn
//! once, `s_eph` the sigma its system's broadcast model is known to
//! ([`Orbit::ephemeris_sd_m`]: 5 m for GLONASS, 0 for the Keplerian systems, as the filter
//! weighs them) and `w = 2 pi / T_eph`: smooth, as an orbit's error is (its largest term is
//! once per revolution), with a variance of `s_eph^2` over satellites and time. It is on
//! the pseudorange and the carrier phase alike and its rate on the range rate; it is the
//! satellite's, not the arc's or the receiver's ([`EphemerisError::seed`]). Every
//! observation's error terms are kept beside it ([`ObsErrors`]).
//!
//! Satellites below the elevation cutoff are not tracked, and [`Blockage`] takes away
//! more: a sector of the sky (a building, a slope) or all but the highest few satellites
//! (a partial sky), each for a time window.

use super::trajectory::TruthState;
use crate::attitude::dcm_from_euler;
use crate::earth::{c_en, geodetic_to_ecef};
use crate::geometry::{point_position, point_velocity};
use crate::gnss::atmosphere::{klobuchar, look_angles, saastamoinen, scale_to, STANDARD_HUMIDITY};
use crate::gnss::broadcast::Orbit;
use crate::gnss::ephemeris::{sagnac_rotate, Constellation, SystemTime, C_LIGHT};
use crate::gnss::observables::first_signal;
use crate::gnss::rinex_nav::NavFile;
use crate::gnss::rinex_obs::{ObsCode, ObsEpoch, ObsFile, Observation, SatObs};
use crate::measurements::ranging::Weighting;
use crate::CoreError;
use nalgebra::{Matrix2, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Random-number stream of the raw observations (the positions' is
/// [`super::gnss::STREAM_GNSS`]).
pub const STREAM_RAW: u64 = 5;
/// Random-number stream of the carrier phase's noise and ambiguities.
pub const STREAM_CARRIER: u64 = 6;
/// Of its cycle slips.
pub const STREAM_SLIPS: u64 = 7;
/// Of the code multipath.
pub const STREAM_MULTIPATH: u64 = 8;
/// Of the broadcast orbits' error.
pub const STREAM_EPHEMERIS: u64 = 9;

/// The receiver clock's truth: bias and drift at the first epoch and the densities of
/// their white noises (the filter's [`crate::measurements::ranging::ReceiverClock`]
/// model).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockTruth {
    /// Bias at the first epoch (m).
    pub bias_m: f64,
    /// Drift at the first epoch (m/s).
    pub drift_mps: f64,
    /// Bias noise density (m^2/s).
    pub bias_psd: f64,
    /// Drift noise density (m^2/s^3).
    pub drift_psd: f64,
}

/// Satellites taken away during a time window (GPS s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Blockage {
    /// Those in the azimuth sector `az_from..az_to` (rad, clockwise from north, through
    /// north where `az_from > az_to`) below the elevation `below` (rad).
    Sector {
        /// Window start (s).
        start: f64,
        /// Window end (s).
        end: f64,
        /// Sector start (rad).
        az_from: f64,
        /// Sector end (rad).
        az_to: f64,
        /// Blocked below this elevation (rad).
        below: f64,
    },
    /// All but the `keep` highest satellites.
    Keep {
        /// Window start (s).
        start: f64,
        /// Window end (s).
        end: f64,
        /// Satellites left.
        keep: usize,
    },
}

impl Blockage {
    fn window(&self) -> (f64, f64) {
        match *self {
            Self::Sector { start, end, .. } | Self::Keep { start, end, .. } => (start, end),
        }
    }
}

/// The broadcast orbits' and clocks' simulated error (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EphemerisError {
    /// Period `T_eph` (s).
    pub period_s: f64,
    /// Seed of the satellites' errors: the satellites', not a receiver's, so receivers
    /// simulated at the same epochs with the same seed here (a rover and its base) see
    /// the same errors.
    pub seed: u64,
}

/// What to simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct RawConfig {
    /// The constellations tracked.
    pub systems: Vec<Constellation>,
    /// GPS week of the trajectory's times (seconds of week).
    pub week: i32,
    /// Elevation below which no satellite is tracked (rad).
    pub cutoff: f64,
    /// Pseudorange noise at the zenith (m).
    pub pseudorange_sd_m: f64,
    /// How the white noises follow from the zenith sigmas: by elevation, or by the
    /// strength recorded (the filter's [`Weighting`] with the same reference).
    pub noise_weighting: Weighting,
    /// Range-rate noise at the zenith (m/s).
    pub range_rate_sd_mps: f64,
    /// Carrier phase noise at the zenith (m), or None: no carrier phase recorded.
    pub carrier_sd_m: Option<f64>,
    /// Cycle slips per satellite and hour, none of them flagged by the receiver (the
    /// hard case: the filter must find them).
    pub slips_per_hour: f64,
    /// Code multipath at the zenith (m, over sin(el)); 0: none.
    pub multipath_sd_m: f64,
    /// Its correlation time (s).
    pub multipath_time_s: f64,
    /// Broadcast Klobuchar alpha and beta (the ionosphere simulated), or None: none.
    pub klobuchar: Option<([f64; 4], [f64; 4])>,
    /// The ionosphere simulated is `1 + iono_error` times the broadcast model's.
    pub iono_error: f64,
    /// The broadcast orbits' error, or None: the broadcast orbits and clocks are exact.
    pub ephemeris_error: Option<EphemerisError>,
    /// Whether the signals are delayed by the troposphere.
    pub troposphere: bool,
    /// The receiver clock.
    pub clock: ClockTruth,
    /// Satellites blocked in time windows.
    pub blockages: Vec<Blockage>,
    /// Antenna lever arm, body frame (m).
    pub lever_arm_b: Vector3<f64>,
    /// Seed of the noise.
    pub seed: u64,
}

/// The simulated observations and their truth.
#[derive(Debug, Clone, PartialEq)]
pub struct RawSimulation {
    /// The observations: per system its first signal's `C`, `D` and `S`.
    pub obs: ObsFile,
    /// The receiver clock's true bias (m) and drift (m/s) at each epoch.
    pub clock: Vec<(f64, f64)>,
    /// The cycle slips made: epoch index, system, satellite, cycles.
    pub slips: Vec<(usize, Constellation, u8, i64)>,
    /// Every observation's error terms, epoch by epoch, in the order of its satellites.
    pub errors: Vec<ObsErrors>,
}

/// The error terms of one satellite's observations at one epoch (m, m/s): the
/// pseudorange is the range plus clocks plus `iono + tropo + multipath + ephemeris +
/// noise`, the carrier phase (m) the same with `-iono`, no multipath and its own noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObsErrors {
    /// Epoch index.
    pub epoch: usize,
    /// System.
    pub system: Constellation,
    /// Satellite number.
    pub prn: u8,
    /// Elevation (rad).
    pub elevation: f64,
    /// Ionospheric code delay (m).
    pub iono_m: f64,
    /// Tropospheric delay (m).
    pub tropo_m: f64,
    /// Code multipath (m).
    pub multipath_m: f64,
    /// The broadcast orbit and clock's error along the range (m), on the code and the
    /// carrier phase (its rate on the range rate).
    pub ephemeris_m: f64,
    /// Pseudorange white noise (m).
    pub pseudorange_noise_m: f64,
    /// Range-rate white noise (m/s).
    pub range_rate_noise_mps: f64,
    /// Carrier phase white noise (m), where a phase is recorded.
    pub carrier_noise_m: Option<f64>,
}

/// A satellite seen at reception time `t` (GPS time) from the antenna at `r` (ECEF):
/// the range `rho`, the satellite clock less its group delay `c (dt_s - TGD)` (m), and
/// the satellite's position at transmission in the frame at reception.
fn geometry(e: &Orbit<'_>, t: &SystemTime, r: &Vector3<f64>) -> (f64, f64, Vector3<f64>) {
    let w = e.system().omega_e();
    let mut tau = 0.075;
    let mut p = Vector3::zeros();
    let mut clock = 0.0;
    for _ in 0..3 {
        let tx = SystemTime {
            week: t.week,
            sow: t.sow - tau,
        };
        let st = e.state(&tx);
        clock = st.clock_s - e.group_delay();
        p = Vector3::from(sagnac_rotate(&st.position, tau, w));
        tau = (p - r).norm() / C_LIGHT;
    }
    ((p - r).norm(), C_LIGHT * clock, p)
}

/// Each GLONASS slot's channel, from its first ephemeris in `nav`, for the header.
fn glonass_channels(nav: &NavFile) -> Vec<(u8, i8)> {
    let mut v: Vec<(u8, i8)> = Vec::new();
    for g in &nav.glonass {
        if !v.iter().any(|(s, _)| *s == g.slot) {
            v.push((g.slot, g.channel));
        }
    }
    v.sort_unstable();
    v
}

/// The signal strength recorded for a satellite at `sin(el)` (dB-Hz).
fn strength(sin_el: f64) -> f64 {
    30.0 + 20.0 * sin_el
}

/// A unit normal `n` as the white noise of zenith sigma `sd` of a satellite at elevation
/// `el` (rad): over `sin(el)`, or by the strength recorded for it.
fn white_noise(weighting: Weighting, n: f64, sd: f64, el: f64) -> f64 {
    match weighting {
        Weighting::Elevation => n * sd / el.sin(),
        w => n * sd * w.factor(el, Some(strength(el.sin()))),
    }
}

/// Simulates the observations at the truth states `truth` (at the receiver's epochs) with
/// the ephemerides of `nav`.
///
/// # Errors
/// [`CoreError::InvalidParameter`] for negative sigmas or densities, or no system.
pub fn simulate_raw(truth: &[TruthState], nav: &NavFile, cfg: &RawConfig) -> Result<RawSimulation, CoreError> {
    let bad = |reason: String| {
        Err(CoreError::InvalidParameter {
            name: "raw_gnss",
            reason,
        })
    };
    if cfg.systems.is_empty() {
        return bad("no constellation to simulate".into());
    }
    let c = &cfg.clock;
    let carrier_ok = cfg.carrier_sd_m.is_none_or(|sd| sd >= 0.0) && cfg.slips_per_hour >= 0.0;
    let multipath_ok = cfg.multipath_sd_m >= 0.0
        && cfg.multipath_time_s > 0.0
        && cfg.iono_error > -1.0
        && cfg.ephemeris_error.is_none_or(|e| e.period_s > 0.0);
    if !(multipath_ok
        && cfg.pseudorange_sd_m >= 0.0
        && cfg.range_rate_sd_mps >= 0.0
        && c.bias_psd >= 0.0
        && c.drift_psd >= 0.0
        && carrier_ok)
    {
        return bad(
            "sigmas, densities and slip rates must not be negative, the multipath's time and the \
             orbits' error period positive, the ionosphere's error above -1"
                .into(),
        );
    }
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    rng.set_stream(STREAM_RAW);
    let mut normal = move || -> f64 { StandardNormal.sample(&mut rng) };
    let types: Vec<(char, Vec<ObsCode>)> = cfg
        .systems
        .iter()
        .map(|s| {
            let code = first_signal(*s).0[0].as_bytes();
            let with = |k: u8| [k, code[1], code[2]];
            let kinds: &[u8] = if cfg.carrier_sd_m.is_some() { b"CLDS" } else { b"CDS" };
            (s.letter(), kinds.iter().map(|&k| with(k)).collect())
        })
        .collect();
    let mut clock = Vector2::new(c.bias_m, c.drift_mps);
    let mut out = RawSimulation {
        obs: ObsFile {
            types,
            approx_position: None,
            epochs: Vec::with_capacity(truth.len()),
            skipped_records: 0,
            glonass_channels: if cfg.systems.contains(&Constellation::Glonass) {
                glonass_channels(nav)
            } else {
                Vec::new()
            },
        },
        clock: Vec::with_capacity(truth.len()),
        slips: Vec::new(),
        errors: Vec::new(),
    };
    // Per satellite: the ambiguity of its arc (cycles) and the last epoch it was tracked.
    let mut arcs: std::collections::HashMap<(Constellation, u8), (i64, usize)> = std::collections::HashMap::new();
    // A stream of its own: the other observables are the same with or without it.
    let mut carrier_rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    carrier_rng.set_stream(STREAM_CARRIER);
    let mut slip_rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    slip_rng.set_stream(STREAM_SLIPS);
    let mut multipath_rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    multipath_rng.set_stream(STREAM_MULTIPATH);
    // Per satellite: its multipath's unit-variance state and the last epoch tracked.
    let mut multipath: std::collections::HashMap<(Constellation, u8), (f64, usize)> = std::collections::HashMap::new();
    let prn_list = nav.satellites();
    // Per satellite of the navigation files, in `prn_list`'s order: its orbit error's
    // cosine and sine amplitudes (unit variance), drawn once.
    let ephemeris: Vec<(f64, f64)> = cfg.ephemeris_error.map_or(Vec::new(), |err| {
        let mut r = ChaCha8Rng::seed_from_u64(err.seed);
        r.set_stream(STREAM_EPHEMERIS);
        let mut draw = move || -> f64 { StandardNormal.sample(&mut r) };
        prn_list.iter().map(|_| (draw(), draw())).collect()
    });
    let h = 5e-3;
    for (k, s) in truth.iter().enumerate() {
        // The interval since the previous epoch (0 at the first).
        let dt = if k > 0 { s.time - truth[k - 1].time } else { 0.0 };
        if k > 0 {
            // The exact discretization of the bias-drift model.
            let q = Matrix2::new(
                c.bias_psd * dt + c.drift_psd * dt.powi(3) / 3.0,
                c.drift_psd * dt * dt / 2.0,
                c.drift_psd * dt * dt / 2.0,
                c.drift_psd * dt,
            );
            let l = q.cholesky().map_or(Matrix2::zeros(), |ch| ch.l());
            clock = Vector2::new(clock.x + clock.y * dt, clock.y) + l * Vector2::new(normal(), normal());
        }
        out.clock.push((clock.x, clock.y));
        let c_nb = dcm_from_euler(&s.euler);
        let (lat, lon, height) = point_position(s.lat, s.lon, s.height, &c_nb, &cfg.lever_arm_b);
        let r = geodetic_to_ecef(lat, lon, height);
        let pv = point_velocity(s.lat, s.height, &s.v_n, &c_nb, &s.omega_ib_b, &cfg.lever_arm_b);
        let v = c_en(s.lat, s.lon) * pv.v_n;
        // The epoch's time tag is the receiver clock's reading: the signals arrived
        // b / c earlier, the antenna that much back along its velocity.
        let t = SystemTime {
            week: cfg.week,
            sow: s.time,
        };
        let lag = clock.x / C_LIGHT;
        let r = r - v * lag;
        // System, number, elevation, pseudorange, range rate, frequency, carrier model
        // (m, without ambiguity and noise).
        let mut seen: Vec<(Constellation, u8, f64, f64, f64, f64, f64)> = Vec::new();
        let mut terms: Vec<ObsErrors> = Vec::new();
        for (j, &(sys, prn)) in prn_list.iter().enumerate() {
            if !cfg.systems.contains(&sys) {
                continue;
            }
            let ts = SystemTime {
                week: t.week,
                sow: t.sow - lag,
            };
            let Some(e) = nav.orbit(sys, prn, &ts) else {
                continue;
            };
            let (rho, sat_clock, p) = geometry(&e, &ts, &r);
            let (az, el) = look_angles(&r, lat, lon, &p);
            if el < cfg.cutoff {
                continue;
            }
            let sector_blocked = cfg.blockages.iter().any(|b| match *b {
                Blockage::Sector {
                    start,
                    end,
                    az_from,
                    az_to,
                    below,
                } => {
                    let inside = if az_from <= az_to {
                        az >= az_from && az <= az_to
                    } else {
                        az >= az_from || az <= az_to
                    };
                    s.time >= start && s.time <= end && inside && el < below
                }
                Blockage::Keep { .. } => false,
            });
            if sector_blocked {
                continue;
            }
            let at = |dt: f64| {
                let tt = SystemTime {
                    week: ts.week,
                    sow: ts.sow + dt,
                };
                let (rho, clk, _) = geometry(&e, &tt, &(r + v * dt));
                rho - clk
            };
            let rate = (at(h) - at(-h)) / (2.0 * h);
            let f = e.frequency();
            let iono = cfg
                .klobuchar
                .map_or(0.0, |(a, b)| scale_to(klobuchar(&a, &b, lat, lon, az, el, s.time), f))
                * (1.0 + cfg.iono_error);
            let tropo = if cfg.troposphere {
                saastamoinen(lat, height, el, STANDARD_HUMIDITY)
            } else {
                0.0
            };
            let sin_el = el.sin();
            let white = |n: f64, sd: f64| white_noise(cfg.noise_weighting, n, sd, el);
            // Drawn for every satellite seen, multipath or not: the other streams stay.
            let w: f64 = StandardNormal.sample(&mut multipath_rng);
            let z = match multipath.get(&(sys, prn)) {
                Some(&(z, last)) if k > 0 && last == k - 1 => {
                    let phi = (-dt / cfg.multipath_time_s).exp();
                    phi * z + (1.0 - phi * phi).sqrt() * w
                }
                _ => w,
            };
            multipath.insert((sys, prn), (z, k));
            let mp = z * cfg.multipath_sd_m / sin_el;
            let (n_pr, n_rr) = (
                white(normal(), cfg.pseudorange_sd_m),
                white(normal(), cfg.range_rate_sd_mps),
            );
            // The broadcast error and its rate at the epoch's time (the signal left the
            // satellite some 0.07 s before, in which an orbit's error moves by micrometres).
            let (eph, eph_rate) = match (cfg.ephemeris_error, ephemeris.get(j)) {
                (Some(err), Some(&(a, b))) => {
                    let w = 2.0 * std::f64::consts::PI / err.period_s;
                    let (sin, cos) = (w * s.time).sin_cos();
                    let sd = e.ephemeris_sd_m();
                    (sd * (a * cos + b * sin), sd * w * (b * cos - a * sin))
                }
                _ => (0.0, 0.0),
            };
            let pr = rho + clock.x - sat_clock + iono + tropo + mp + eph + n_pr;
            let rr = rate + clock.y + eph_rate + n_rr;
            let phase = rho + clock.x - sat_clock - iono + tropo + eph;
            seen.push((sys, prn, el, pr, rr, f, phase));
            terms.push(ObsErrors {
                epoch: k,
                system: sys,
                prn,
                elevation: el,
                iono_m: iono,
                tropo_m: tropo,
                multipath_m: mp,
                ephemeris_m: eph,
                pseudorange_noise_m: n_pr,
                range_rate_noise_mps: n_rr,
                carrier_noise_m: None,
            });
        }
        for b in &cfg.blockages {
            let (start, end) = b.window();
            if let Blockage::Keep { keep, .. } = *b {
                if s.time >= start && s.time <= end && seen.len() > keep {
                    seen.sort_by(|a, b| b.2.total_cmp(&a.2));
                    seen.truncate(keep);
                }
            }
        }
        seen.sort_by_key(|x| (x.0, x.1));
        // The error terms of the satellites kept, in their order; one taken away here
        // starts its multipath afresh when it is tracked again (a new arc).
        terms.retain(|t| {
            let kept = seen.iter().any(|x| (x.0, x.1) == (t.system, t.prn));
            if !kept {
                multipath.remove(&(t.system, t.prn));
            }
            kept
        });
        terms.sort_by_key(|t| (t.system, t.prn));
        let mut satellites = Vec::with_capacity(seen.len());
        for (j, &(sys, prn, el, pr, rr, f, phase)) in seen.iter().enumerate() {
            let ob = |value: f64, lli: u8| Some(Observation { value, lli, ssi: 0 });
            let mut values = vec![ob(pr, 0)];
            if let Some(sd) = cfg.carrier_sd_m {
                let arc = arcs.get(&(sys, prn)).copied();
                // A new arc (first tracked, or after a gap): a new ambiguity, flagged.
                let (mut n, fresh) = match arc {
                    Some((n, last)) if k > 0 && last == k - 1 => (n, false),
                    _ => (carrier_rng.random_range(-1000..=1000), true),
                };
                if !fresh && slip_rng.random::<f64>() < cfg.slips_per_hour * dt / 3600.0 {
                    let sign = if slip_rng.random::<bool>() { 1 } else { -1 };
                    let size = slip_rng.random_range(1..=5) * sign;
                    n += size;
                    out.slips.push((k, sys, prn, size));
                }
                arcs.insert((sys, prn), (n, k));
                let lambda = C_LIGHT / f;
                let noise: f64 = StandardNormal.sample(&mut carrier_rng);
                let n_cp = white_noise(cfg.noise_weighting, noise, sd, el);
                terms[j].carrier_noise_m = Some(n_cp);
                let cycles = (phase + n_cp) / lambda + n as f64;
                values.push(ob(cycles, u8::from(fresh)));
            }
            values.push(ob(-rr * f / C_LIGHT, 0));
            values.push(ob(strength(el.sin()), 0));
            satellites.push(SatObs {
                system: sys.letter(),
                prn,
                values,
            });
        }
        out.errors.append(&mut terms);
        out.obs.epochs.push(ObsEpoch {
            time: t,
            flag: 0,
            satellites,
        });
    }
    Ok(out)
}
