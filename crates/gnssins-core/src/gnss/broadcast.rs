//! Every system's broadcast orbit behind one face: a satellite's state at a GPS time, the
//! group delay its first signal's single-frequency user takes off the clock, and that
//! signal's carrier frequency. GPS, Galileo and BeiDou have Keplerian elements
//! ([`super::ephemeris`]), GLONASS state vectors integrated in time ([`super::glonass`])
//! and a carrier of its own per satellite (FDMA: `1602 + 0.5625 k` MHz for the channel
//! `k` its ephemeris gives).
//!
//! The broadcast orbit and clock's error along a range, for the codes' weights in single
//! points and in the tight filter ([`Orbit::ephemeris_sd_m`]): 5 m for GLONASS, as
//! RTKLIB's `ERREPH_GLO` (against the Skydel oracle's truth its broadcast orbits are off
//! by up to 2.4 m, its clocks by up to 1 m); none for the Keplerian systems, whose
//! broadcast errors (decimetres) are below the codes' own. Their messages' accuracy (URA, SISA) is a class bound of 2 m or more:
//! taken as a sigma, as RTKLIB does, it weighs every satellite nearly alike whatever its
//! elevation, and the real Reach M2's GPS single points (`tests/spp_real.rs`) scattered
//! 4.38 m instead of 3.57 m.
//!
//! GLONASS's broadcast clock `-tau_n + gamma_n (t - t_b)` holds no group delay for a G1
//! user (RTKLIB's `geph2clk` takes none either); the offset of the receiver's GLONASS
//! channel delays from its GPS ones is a system offset of the receiver clock, as for
//! every further constellation.

use super::ephemeris::{max_age_s, select, Constellation, Keplerian, SatelliteState, SystemTime};
use super::glonass::{self, GlonassEphemeris};
use super::observables::first_signal;
use super::rinex_nav::NavFile;

/// GLONASS's broadcast orbit and clock error along a range (m, RTKLIB's `ERREPH_GLO`).
pub const GLONASS_EPHEMERIS_SD_M: f64 = 5.0;

/// One satellite's broadcast orbit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Orbit<'a> {
    /// GPS, Galileo or BeiDou.
    Keplerian(&'a Keplerian),
    /// GLONASS.
    Glonass(&'a GlonassEphemeris),
}

impl Orbit<'_> {
    /// The satellite's system.
    pub fn system(&self) -> Constellation {
        match self {
            Self::Keplerian(e) => e.system,
            Self::Glonass(_) => Constellation::Glonass,
        }
    }

    /// The satellite at the GPS time `t` (its transmission time, its clock taken off).
    pub fn state(&self, t: &SystemTime) -> SatelliteState {
        match self {
            Self::Keplerian(e) => e.state(&SystemTime::from_gps(t, e.system)),
            Self::Glonass(g) => g.state(t),
        }
    }

    /// The group delay of the first signal (s), taken off the satellite's clock.
    pub fn group_delay(&self) -> f64 {
        match self {
            Self::Keplerian(e) => e.first_signal_group_delay(),
            Self::Glonass(_) => 0.0,
        }
    }

    /// The broadcast orbit and clock's error along a range (m, one sigma; module docs).
    pub fn ephemeris_sd_m(&self) -> f64 {
        match self {
            Self::Keplerian(_) => 0.0,
            Self::Glonass(_) => GLONASS_EPHEMERIS_SD_M,
        }
    }

    /// The ephemeris's reference time (s since week 0 of its system's time): a new value
    /// is a new message, whose errors are its own.
    pub fn reference_time_s(&self) -> f64 {
        let t = match self {
            Self::Keplerian(e) => e.toe,
            Self::Glonass(g) => g.toe,
        };
        f64::from(t.week) * 604_800.0 + t.sow
    }

    /// The first signal's carrier frequency (Hz).
    pub fn frequency(&self) -> f64 {
        match self {
            Self::Keplerian(e) => first_signal(e.system).1,
            Self::Glonass(g) => g.g1_frequency(),
        }
    }
}

impl NavFile {
    /// The orbit of satellite `prn` of `system` for the GPS time `t`: the healthy
    /// ephemeris nearest in time within the system's age ([`max_age_s`]).
    pub fn orbit(&self, system: Constellation, prn: u8, t: &SystemTime) -> Option<Orbit<'_>> {
        match system {
            Constellation::Glonass => glonass::select(&self.glonass, prn, t).map(Orbit::Glonass),
            sys => select(
                &self.ephemerides,
                sys,
                prn,
                &SystemTime::from_gps(t, sys),
                max_age_s(sys),
            )
            .map(Orbit::Keplerian),
        }
    }

    /// Every satellite with an ephemeris, sorted, once each.
    pub fn satellites(&self) -> Vec<(Constellation, u8)> {
        let mut v: Vec<(Constellation, u8)> = self
            .ephemerides
            .iter()
            .map(|e| (e.system, e.prn))
            .chain(self.glonass.iter().map(|g| (Constellation::Glonass, g.slot)))
            .collect();
        v.sort();
        v.dedup();
        v
    }

    /// Whether the file has no ephemeris of any system.
    pub fn is_empty(&self) -> bool {
        self.ephemerides.is_empty() && self.glonass.is_empty()
    }

    /// `other`'s records after this file's; the first Klobuchar coefficients found are
    /// kept.
    pub fn merge(&mut self, other: NavFile) {
        self.ephemerides.extend(other.ephemerides);
        self.glonass.extend(other.glonass);
        for (c, n) in other.skipped {
            match self.skipped.iter_mut().find(|(d, _)| *d == c) {
                Some((_, m)) => *m += n,
                None => self.skipped.push((c, n)),
            }
        }
        self.klobuchar = self.klobuchar.or(other.klobuchar);
    }
}
