//! The satellites of each epoch of raw observations, ready for a receiver's ranges: per
//! tracked satellite its pseudorange, range rate (from the Doppler) and carrier phase of
//! its system's first signal, and the satellite's position, velocity and clock at the
//! transmission time from the broadcast ephemeris ([`super::broadcast`]). What depends on
//! the receiver's own position (the Earth's rotation during the signal's travel, the
//! atmosphere's delays, the elevation) is left to whoever knows it: single-point positioning ([`super::spp`]) and the tightly
//! coupled filter's ranges ([`crate::measurements::ranging`]).
//!
//! The transmission time is `t_tx = t_rx - P / c - dt_sat` with the satellite clock
//! `dt_sat` taken at `t_rx - P / c` (IS-GPS-200, 20.3.3.3.3.1): it needs the pseudorange,
//! not the receiver's position. The range rate is `-lambda D` with `D` the Doppler (Hz,
//! positive for an approaching satellite, RINEX 3.05 5.7).

use super::ephemeris::{Constellation, SystemTime, C_LIGHT};
use super::glonass::G1_BASE_HZ;
use super::rinex_nav::NavFile;
use super::rinex_obs::{ObsEpoch, ObsFile};

/// The first signal of each system: the observation codes of its pseudorange, tried in
/// order, and its carrier frequency (Hz; GLONASS's G1 of channel 0, each satellite's own
/// from its ephemeris, [`super::broadcast::Orbit::frequency`]). The carrier phase,
/// Doppler and signal strength of a code are the same code with `L`, `D` and `S` for `C`.
pub fn first_signal(sys: Constellation) -> (&'static [&'static str], f64) {
    match sys {
        Constellation::Gps => (&["C1C"], 1_575.42e6),
        Constellation::Galileo => (&["C1C", "C1X"], 1_575.42e6),
        Constellation::BeiDou => (&["C2I", "C2X"], 1_561.098e6),
        Constellation::Glonass => (&["C1C", "C1P"], G1_BASE_HZ),
    }
}

/// One satellite of an epoch: its measurements and its state at transmission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SatRange {
    /// Constellation.
    pub system: Constellation,
    /// Satellite number.
    pub prn: u8,
    /// Position at the transmission time, in the ECEF frame of that time (m).
    pub position: [f64; 3],
    /// Velocity, same frame (m/s).
    pub velocity: [f64; 3],
    /// Clock offset less the group delay of the signal, times `c` (m): the range it
    /// shortens.
    pub clock_m: f64,
    /// Clock drift times `c` (m/s).
    pub clock_drift_mps: f64,
    /// Pseudorange (m).
    pub pseudorange: f64,
    /// Range rate from the Doppler, `-lambda D` (m/s), if observed.
    pub range_rate: Option<f64>,
    /// Signal strength (dB-Hz), if observed.
    pub cn0: Option<f64>,
    /// Carrier phase times the wavelength (m), if observed.
    pub carrier_m: Option<f64>,
    /// Whether the receiver flagged a loss of lock since the previous epoch (the
    /// carrier's LLI bit 0): its phase may have slipped.
    pub slip: bool,
    /// Carrier frequency (Hz).
    pub frequency: f64,
    /// The broadcast orbit and clock's error along the range (m, one sigma,
    /// [`super::broadcast::Orbit::ephemeris_sd_m`]).
    pub ephemeris_sd_m: f64,
    /// The ephemeris's reference time ([`super::broadcast::Orbit::reference_time_s`]): a
    /// change is a new message.
    pub ephemeris_time_s: f64,
}

/// The satellites of one epoch.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeEpoch {
    /// Reception time (GPS).
    pub time: SystemTime,
    /// The satellites with a usable pseudorange and ephemeris.
    pub satellites: Vec<SatRange>,
}

/// The satellites of `epoch` of the systems `systems`: those with a pseudorange of the
/// first signal between 10 000 and 60 000 km and a healthy ephemeris within its age.
pub fn satellites(epoch: &ObsEpoch, obs: &ObsFile, nav: &NavFile, systems: &[Constellation]) -> RangeEpoch {
    let mut out = Vec::new();
    for so in &epoch.satellites {
        let Some(sys) = so.constellation().filter(|c| systems.contains(c)) else {
            continue;
        };
        let (codes, _) = first_signal(sys);
        let value = |code: &str| {
            obs.index(so.system, code)
                .and_then(|i| so.values.get(i).copied().flatten())
        };
        let Some((code, p)) = codes
            .iter()
            .find_map(|c| value(c).map(|o| (*c, o.value)))
            .filter(|(_, p)| *p > 1e7 && *p < 6e7)
        else {
            continue;
        };
        let with = |kind: char| format!("{kind}{}", &code[1..]);
        let Some(orbit) = nav.orbit(sys, so.prn, &epoch.time) else {
            continue;
        };
        let before = |dt: f64| SystemTime {
            week: epoch.time.week,
            sow: epoch.time.sow - dt,
        };
        let approx = orbit.state(&before(p / C_LIGHT));
        let st = orbit.state(&before(p / C_LIGHT + approx.clock_s));
        let frequency = orbit.frequency();
        let wavelength = C_LIGHT / frequency;
        out.push(SatRange {
            system: sys,
            prn: so.prn,
            position: st.position,
            velocity: st.velocity,
            clock_m: C_LIGHT * (st.clock_s - orbit.group_delay()),
            clock_drift_mps: C_LIGHT * st.clock_drift,
            pseudorange: p,
            range_rate: value(&with('D'))
                .map(|d| -wavelength * d.value)
                .filter(|v| v.is_finite()),
            cn0: value(&with('S')).map(|s| s.value).filter(|v| *v > 0.0),
            carrier_m: value(&with('L'))
                .map(|l| wavelength * l.value)
                .filter(|v| v.is_finite() && *v != 0.0),
            slip: value(&with('L')).is_some_and(|l| l.lli & 1 == 1),
            frequency,
            ephemeris_sd_m: orbit.ephemeris_sd_m(),
            ephemeris_time_s: orbit.reference_time_s(),
        });
    }
    RangeEpoch {
        time: epoch.time,
        satellites: out,
    }
}

/// The satellites of every epoch of `obs`, in file order.
pub fn prepare(obs: &ObsFile, nav: &NavFile, systems: &[Constellation]) -> Vec<RangeEpoch> {
    obs.epochs.iter().map(|e| satellites(e, obs, nav, systems)).collect()
}
