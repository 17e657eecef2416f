//! Raw GNSS in the core: broadcast navigation messages and the satellites' positions and
//! clocks computed from them (the base of tight coupling).

pub mod atmosphere;
pub mod broadcast;
pub mod ephemeris;
pub mod glonass;
pub mod observables;
pub mod rinex_nav;
pub mod rinex_obs;
pub mod spp;

pub use ephemeris::{Constellation, Keplerian, SatelliteState};
