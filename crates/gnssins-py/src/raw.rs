//! Raw GNSS observations for the filter (tight coupling) and from the simulator: the
//! files read and prepared in the core, the arguments by name.

use gnssins_core::gnss::ephemeris::Constellation;
use gnssins_core::gnss::observables::{prepare, RangeEpoch};
use gnssins_core::gnss::{rinex_nav, rinex_obs};
use gnssins_core::measurements::carrier::EpochCopy;
use gnssins_core::measurements::ranging::{BroadcastArcs, RangeError, ReceiverClock, SystemOffsets, Weighting};
use gnssins_core::sim::raw::{simulate_raw, ClockTruth, RawConfig};
use gnssins_core::sim::TruthState;
use nalgebra::Vector3;
use pyo3::prelude::*;
use std::path::{Path, PathBuf};

use crate::InputError;

/// The satellites' ranges of `run_filter` by name (SI units).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct RangeArgs {
    /// RINEX 3 observations of the rover.
    obs: PathBuf,
    /// RINEX 3 navigation files.
    nav: Vec<PathBuf>,
    /// The constellations used, by RINEX letter, the first the clock's ("GEC").
    systems: String,
    elevation_mask_rad: f64,
    pseudorange_sd_m: f64,
    range_rate_sd_mps: f64,
    /// Carrier phase sigma at the zenith (m), or None: the carrier phases not used.
    carrier_sd_m: Option<f64>,
    /// Whether the Dopplers are used.
    doppler: bool,
    /// "tcxo" or "ocxo".
    clock: String,
    /// The code's correlated error north, east, down (m), or None: not modelled.
    range_error_sd_m: Option<[f64; 3]>,
    /// Its correlation time (s).
    range_error_time_s: f64,
    /// The correlation time (s) of a state per satellite for its broadcast orbit and clock
    /// error, or None: that error white.
    broadcast_error_time_s: Option<f64>,
    /// "elevation" or "cn0".
    weighting: String,
    /// With "cn0": the C/N0 (dB-Hz) at which the sigmas are the zenith sigmas.
    cn0_reference_dbhz: f64,
}

/// Raw observations of a simulation, by name (SI units).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct RawSimArgs {
    /// RINEX 3 navigation files whose orbits are flown against.
    nav: Vec<PathBuf>,
    /// GPS week of the simulated seconds of week.
    week: i32,
    systems: String,
    cutoff_rad: f64,
    pseudorange_sd_m: f64,
    range_rate_sd_mps: f64,
    /// Carrier phase noise at the zenith (m), or None: no carrier phase.
    carrier_sd_m: Option<f64>,
    /// Unflagged cycle slips per satellite and hour.
    slips_per_hour: f64,
    /// "elevation", or "cn0": the noise by the strength recorded, the zenith sigmas at
    /// its zenith value ([`SIM_CN0_REFERENCE_DBHZ`]).
    noise_weighting: String,
    /// Code multipath at the zenith (m) and its correlation time (s).
    multipath_sd_m: f64,
    multipath_time_s: f64,
    /// The ionosphere simulated is 1 + this times the broadcast model's.
    iono_error: f64,
    /// The broadcast orbits' error's period (s), or None: none.
    ephemeris_error_period_s: Option<f64>,
    clock: String,
    clock_bias_m: f64,
    clock_drift_mps: f64,
    blockages: Vec<(f64, f64, f64, f64, f64)>,
    /// A base station this far east, north and up of the first antenna position (m), or
    /// None.
    base_offset_enu_m: Option<[f64; 3]>,
}

/// The prepared ranges and what the filter needs with them.
pub struct Loaded {
    /// The epochs' satellites.
    pub epochs: Vec<RangeEpoch>,
    /// The constellations, the clock's first.
    pub systems: Vec<Constellation>,
    /// Klobuchar alpha and beta of the navigation files.
    pub klobuchar: Klobuchar,
    /// The receiver clock's block.
    pub clock: ReceiverClock,
    /// Elevation mask (rad).
    pub elevation_mask: f64,
    /// Zenith sigmas (m, m/s).
    pub sd: (f64, f64),
    /// The carrier phase's zenith sigma (m), if it is used.
    pub carrier_sd_m: Option<f64>,
    /// Whether the Dopplers are used.
    pub doppler: bool,
    /// The code's correlated error block, if modelled.
    pub range_error: Option<RangeError>,
    /// The correlation time (s) of the satellites' broadcast error states, or None.
    pub broadcast_error_time_s: Option<f64>,
    /// The satellites' stretches with those states, as the layout holds them
    /// ([`Loaded::broadcast_blocks`]).
    pub broadcast_arcs: Option<BroadcastArcs>,
    /// What the user is told of the ranges' use (stretches left without a state).
    pub notes: Vec<String>,
    /// How the satellites' sigmas follow from the zenith sigmas.
    pub weighting: Weighting,
}

/// The simulator's signal strength at the zenith (dB-Hz): its reference for noise by
/// strength.
pub const SIM_CN0_REFERENCE_DBHZ: f64 = 50.0;

fn weighting_of(name: &str, reference_dbhz: f64) -> PyResult<Weighting> {
    match name {
        "elevation" => Ok(Weighting::Elevation),
        "cn0" if reference_dbhz > 0.0 && reference_dbhz < 100.0 => Ok(Weighting::Cn0 { reference_dbhz }),
        "cn0" => Err(InputError::new_err(format!(
            "cn0_reference_dbhz {reference_dbhz}: within 0 .. 100 dB-Hz"
        ))),
        other => Err(InputError::new_err(format!("weighting {other:?}: elevation or cn0"))),
    }
}

impl Loaded {
    /// The blocks the ranges bring into the states: the clock, an offset per further
    /// constellation, with the carrier phase the copies of the previous epoch, and the
    /// code's correlated error where it is modelled (the satellites' broadcast errors:
    /// [`Loaded::broadcast_blocks`]).
    pub fn blocks(&self) -> Vec<Box<dyn gnssins_core::blocks::ErrorBlock>> {
        let mut v: Vec<Box<dyn gnssins_core::blocks::ErrorBlock>> = vec![Box::new(self.clock)];
        if self.systems.len() > 1 {
            // Offsets between system times are nanoseconds, steady over hours.
            v.push(Box::new(SystemOffsets::new(self.systems.len() - 1, 1e-4, 30.0)));
        }
        if self.carrier_sd_m.is_some() {
            v.push(Box::new(EpochCopy::position()));
            v.push(Box::new(EpochCopy::clock()));
        }
        if let Some(r) = self.range_error {
            v.push(Box::new(r));
        }
        v
    }

    /// The blocks of the satellites' broadcast errors where they are states, with at
    /// most `room` states (what the layout has left), and their stretches kept for the
    /// filter's settings ([`Loaded::broadcast_arcs`]).
    pub fn broadcast_blocks(&mut self, room: usize) -> Vec<Box<dyn gnssins_core::blocks::ErrorBlock>> {
        let Some(time_s) = self.broadcast_error_time_s else {
            self.broadcast_arcs = None;
            return Vec::new();
        };
        let arcs = BroadcastArcs::of(&self.epochs, &self.systems, room);
        let white = arcs.arcs.iter().filter(|a| a.slot.is_none()).count();
        if white > 0 {
            self.notes.push(format!(
                "{white} of {} satellite stretches with a broadcast error of their own weighed white: \
                 the states had room for {} at a time",
                arcs.arcs.len(),
                arcs.slots
            ));
        }
        let blocks = arcs
            .blocks(time_s)
            .into_iter()
            .map(|b| Box::new(b) as Box<dyn gnssins_core::blocks::ErrorBlock>)
            .collect();
        self.broadcast_arcs = Some(arcs);
        blocks
    }
}

fn systems_of(text: &str) -> PyResult<Vec<Constellation>> {
    let mut out = Vec::new();
    // The regional systems (QZSS, IRNSS, SBAS) are not in the core's orbits.
    for s in text
        .chars()
        .filter_map(|c| Constellation::from_letter(c.to_ascii_uppercase()))
    {
        if !out.contains(&s) {
            out.push(s);
        }
    }
    if out.is_empty() {
        return Err(InputError::new_err(format!(
            "systems {text:?}: tight coupling needs GPS (G), Galileo (E), BeiDou (C) or GLONASS (R)"
        )));
    }
    Ok(out)
}

fn clock_of(name: &str) -> PyResult<ReceiverClock> {
    match name {
        "tcxo" => Ok(ReceiverClock::tcxo()),
        "ocxo" => Ok(ReceiverClock::ocxo()),
        other => Err(InputError::new_err(format!("clock {other:?}: tcxo or ocxo"))),
    }
}

fn read(path: &Path) -> PyResult<String> {
    std::fs::read_to_string(path).map_err(|e| InputError::new_err(format!("{}: {e}", path.display())))
}

/// The broadcast Klobuchar alpha and beta, if a navigation file has them.
type Klobuchar = Option<([f64; 4], [f64; 4])>;

/// The navigation files `nav` as one (their ephemerides, the first Klobuchar
/// coefficients).
fn navigation(nav: &[PathBuf]) -> PyResult<rinex_nav::NavFile> {
    let mut all = rinex_nav::NavFile::default();
    for p in nav {
        let f = rinex_nav::parse(&read(p)?).map_err(|e| InputError::new_err(format!("{}: {e}", p.display())))?;
        all.merge(f);
    }
    if all.is_empty() {
        return Err(InputError::new_err(
            "nav: no GPS, Galileo, BeiDou or GLONASS ephemeris in the navigation files",
        ));
    }
    Ok(all)
}

/// Reads and prepares the ranges of `a`.
///
/// # Errors
/// A file that cannot be read or parsed (naming it), no usable satellite.
pub fn load(a: &RangeArgs) -> PyResult<Loaded> {
    let systems = systems_of(&a.systems)?;
    let nav = navigation(&a.nav)?;
    let klobuchar = nav.klobuchar;
    let obs = rinex_obs::parse(&read(&a.obs)?).map_err(|e| InputError::new_err(format!("{}: {e}", a.obs.display())))?;
    let epochs: Vec<RangeEpoch> = prepare(&obs, &nav, &systems)
        .into_iter()
        .filter(|e| !e.satellites.is_empty())
        .collect();
    if epochs.is_empty() {
        return Err(InputError::new_err(format!(
            "{}: no epoch has a satellite with a pseudorange and an ephemeris of the navigation files",
            a.obs.display()
        )));
    }
    // A system named but not in the file would only add an offset state nothing sees.
    let systems: Vec<Constellation> = systems
        .into_iter()
        .filter(|s| epochs.iter().any(|e| e.satellites.iter().any(|x| x.system == *s)))
        .collect();
    // Without a carrier phase in the file its copies would only take room.
    let has_carrier = epochs
        .iter()
        .any(|e| e.satellites.iter().any(|s| s.carrier_m.is_some()));
    Ok(Loaded {
        epochs,
        systems,
        klobuchar,
        clock: clock_of(&a.clock)?,
        elevation_mask: a.elevation_mask_rad,
        sd: (a.pseudorange_sd_m, a.range_rate_sd_mps),
        carrier_sd_m: a.carrier_sd_m.filter(|_| has_carrier),
        doppler: a.doppler,
        weighting: weighting_of(&a.weighting, a.cn0_reference_dbhz)?,
        broadcast_error_time_s: match a.broadcast_error_time_s {
            Some(t) if !(t.is_finite() && t > 0.0) => {
                return Err(InputError::new_err(format!(
                    "broadcast_error_time_s {t}: a positive number of seconds"
                )))
            }
            t => t,
        },
        broadcast_arcs: None,
        notes: Vec::new(),
        range_error: match a.range_error_sd_m {
            None => None,
            Some(sd) if sd.iter().all(|s| *s > 0.0) && a.range_error_time_s > 0.0 => {
                Some(RangeError::new(sd, a.range_error_time_s))
            }
            Some(sd) => {
                return Err(InputError::new_err(format!(
                    "range_error_sd_m {sd:?} and range_error_time_s {} must be positive",
                    a.range_error_time_s
                )))
            }
        },
    })
}

/// The base station of `a` (its `base_offset_enu_m` from the first antenna position of
/// `truth`): its RINEX 3 text (the base's true position in the header, a receiver clock
/// of its own, noise of its own) and its position (ECEF, m); None without an offset.
///
/// # Errors
/// As [`simulate`].
pub fn simulate_base(
    truth: &[TruthState],
    lever_arm_b: [f64; 3],
    seed: u64,
    a: &RawSimArgs,
) -> PyResult<Option<(String, [f64; 3])>> {
    let (Some(off), Some(first)) = (a.base_offset_enu_m, truth.first()) else {
        return Ok(None);
    };
    let c_nb = gnssins_core::attitude::dcm_from_euler(&first.euler);
    let (lat, lon, h) =
        gnssins_core::geometry::point_position(first.lat, first.lon, first.height, &c_nb, &Vector3::from(lever_arm_b));
    let (m, n) = gnssins_core::earth::radii(lat);
    let base = TruthState {
        time: first.time,
        lat: lat + off[1] / (m + h),
        lon: lon + off[0] / ((n + h) * lat.cos()),
        height: h + off[2],
        v_n: Vector3::zeros(),
        euler: Vector3::zeros(),
        omega_ib_b: Vector3::zeros(),
    };
    let still: Vec<TruthState> = truth.iter().map(|t| TruthState { time: t.time, ..base }).collect();
    let b = RawSimArgs {
        nav: a.nav.clone(),
        systems: a.systems.clone(),
        clock: a.clock.clone(),
        // Another receiver's clock: its own bias and drift.
        clock_bias_m: -0.6 * a.clock_bias_m,
        clock_drift_mps: -0.4 * a.clock_drift_mps,
        blockages: Vec::new(),
        base_offset_enu_m: None,
        noise_weighting: a.noise_weighting.clone(),
        ..*a
    };
    let position = *gnssins_core::earth::geodetic_to_ecef(base.lat, base.lon, base.height).as_ref();
    // Noise of its own; the satellites' orbit errors are the rover's.
    let base = simulate_at(&still, [0.0; 3], [seed.wrapping_add(1), seed], &b, Some(position))?;
    Ok(Some((base.rinex, position)))
}

/// A simulation's raw observations and their truth.
pub struct RawText {
    /// The RINEX 3 text.
    pub rinex: String,
    /// The receiver clock's true bias and drift per epoch, row by row.
    pub clock: Vec<f64>,
    /// Every observation's error terms, [`ERROR_COLUMNS`] a row.
    pub errors: Vec<f64>,
}

/// Columns of [`RawText::errors`]: time (s), satellite label, elevation (rad), receiver
/// clock bias (m) and drift (m/s), ionosphere, troposphere, multipath, broadcast orbit
/// and clock, pseudorange noise (m), range-rate noise (m/s), carrier noise (m; NaN
/// without a phase).
pub const ERROR_COLUMNS: usize = 12;

/// The raw observations of the truth at the GNSS epochs and their truth.
///
/// # Errors
/// A navigation file that cannot be read, settings the simulator refuses, no ephemeris
/// for the simulated times.
pub fn simulate(truth: &[TruthState], lever_arm_b: [f64; 3], seed: u64, a: &RawSimArgs) -> PyResult<RawText> {
    simulate_at(truth, lever_arm_b, [seed, seed], a, None)
}

/// With the seeds of the receiver's noise and of the satellites' orbit errors.
fn simulate_at(
    truth: &[TruthState],
    lever_arm_b: [f64; 3],
    [seed, orbit_seed]: [u64; 2],
    a: &RawSimArgs,
    approx_position: Option<[f64; 3]>,
) -> PyResult<RawText> {
    let nav = navigation(&a.nav)?;
    let klobuchar = nav.klobuchar;
    let clock = clock_of(&a.clock)?;
    let week = a.week;
    let cfg = RawConfig {
        systems: systems_of(&a.systems)?,
        week,
        cutoff: a.cutoff_rad,
        pseudorange_sd_m: a.pseudorange_sd_m,
        noise_weighting: weighting_of(&a.noise_weighting, SIM_CN0_REFERENCE_DBHZ)?,
        range_rate_sd_mps: a.range_rate_sd_mps,
        carrier_sd_m: a.carrier_sd_m,
        slips_per_hour: a.slips_per_hour,
        multipath_sd_m: a.multipath_sd_m,
        multipath_time_s: a.multipath_time_s,
        klobuchar,
        iono_error: a.iono_error,
        ephemeris_error: a
            .ephemeris_error_period_s
            .map(|period_s| gnssins_core::sim::raw::EphemerisError {
                period_s,
                seed: orbit_seed,
            }),
        troposphere: true,
        clock: ClockTruth {
            bias_m: a.clock_bias_m,
            drift_mps: a.clock_drift_mps,
            bias_psd: clock.bias_psd,
            drift_psd: clock.drift_psd,
        },
        blockages: a
            .blockages
            .iter()
            .map(
                |&(start, end, az_from, az_to, below)| gnssins_core::sim::raw::Blockage::Sector {
                    start,
                    end,
                    az_from,
                    az_to,
                    below,
                },
            )
            .collect(),
        lever_arm_b: Vector3::from(lever_arm_b),
        seed,
    };
    let mut out = simulate_raw(truth, &nav, &cfg).map_err(|e| InputError::new_err(e.to_string()))?;
    out.obs.approx_position = approx_position;
    if out.obs.epochs.iter().all(|e| e.satellites.is_empty()) {
        return Err(InputError::new_err(format!(
            "raw GNSS: no satellite of the navigation files at the simulated times (GPS week {week}): set gps_week and start_tow_s within their ephemerides' hours"
        )));
    }
    let errors = out
        .errors
        .iter()
        .flat_map(|e| {
            [
                truth[e.epoch].time,
                f64::from(gnssins_core::measurements::ranging::label(e.system, e.prn)),
                e.elevation,
                out.clock[e.epoch].0,
                out.clock[e.epoch].1,
                e.iono_m,
                e.tropo_m,
                e.multipath_m,
                e.ephemeris_m,
                e.pseudorange_noise_m,
                e.range_rate_noise_mps,
                e.carrier_noise_m.unwrap_or(f64::NAN),
            ]
        })
        .collect();
    Ok(RawText {
        rinex: rinex_obs::write(&out.obs, "gnssins simulate", "SIMULATED", &[]),
        clock: out.clock.iter().flat_map(|(b, d)| [*b, *d]).collect(),
        errors,
    })
}

/// One satellite's observations at an epoch: system letter, number, and per observation
/// type of its system the value with its loss-of-lock and strength digits (None: not
/// observed).
pub type SatRow = (char, u8, Vec<Option<(f64, u8, u8)>>);

/// The RINEX 3.04 text of a receiver's observations, from the observation types of each
/// system (`("G", ["C1C", "L1C", ...])`), the approximate position (ECEF, m) and the
/// epochs as GPS week, seconds of week and satellites; `program` and `marker` name the
/// writer and the station in the header, `comments` its COMMENT lines.
///
/// # Errors
/// An observation type that is not three characters.
#[pyfunction]
#[pyo3(signature = (types, epochs, approx_position, program, marker, comments))]
pub fn write_rinex_obs(
    types: Vec<(char, Vec<String>)>,
    epochs: Vec<(i32, f64, Vec<SatRow>)>,
    approx_position: Option<[f64; 3]>,
    program: &str,
    marker: &str,
    comments: Vec<String>,
) -> PyResult<String> {
    let code = |c: &String| -> PyResult<rinex_obs::ObsCode> {
        <[u8; 3]>::try_from(c.as_bytes())
            .map_err(|_| InputError::new_err(format!("observation type {c:?} is not 3 characters")))
    };
    let types = types
        .into_iter()
        .map(|(sys, codes)| Ok((sys, codes.iter().map(code).collect::<PyResult<Vec<_>>>()?)))
        .collect::<PyResult<Vec<_>>>()?;
    let epochs = epochs
        .into_iter()
        .map(|(week, sow, sats)| rinex_obs::ObsEpoch {
            time: gnssins_core::gnss::ephemeris::SystemTime { week, sow },
            flag: 0,
            satellites: sats
                .into_iter()
                .map(|(system, prn, values)| rinex_obs::SatObs {
                    system,
                    prn,
                    values: values
                        .into_iter()
                        .map(|v| v.map(|(value, lli, ssi)| rinex_obs::Observation { value, lli, ssi }))
                        .collect(),
                })
                .collect(),
        })
        .collect();
    let obs = rinex_obs::ObsFile {
        types,
        approx_position,
        epochs,
        skipped_records: 0,
        glonass_channels: Vec::new(),
    };
    Ok(rinex_obs::write(&obs, program, marker, &comments))
}
