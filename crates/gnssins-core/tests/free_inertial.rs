//! Acceptance of the mechanization on the simulator's error-free data: free-inertial
//! navigation over 600 s of the default flight (take-off, climb, a survey line and a
//! turn) from the true initial state, forward and backward, at 1000 Hz and 200 Hz.

use gnssins_core::attitude::{euler_from_quat, quat_from_euler};
use gnssins_core::earth::radii;
use gnssins_core::mechanization::{mechanize, Direction, NavState};
use gnssins_core::sim::trajectory::{simulate_exact, ExactRecord};
use gnssins_core::sim::{ImuGrid, Site, SurveyProfile, SurveyProfileConfig, TruthState};

mod common;
use common::truth_nav;

const MGON_PER_RAD: f64 = 200_000.0 / std::f64::consts::PI;

struct MaxErrors {
    position_m: f64,
    velocity_mps: f64,
    attitude_mgon: f64,
}

fn max_errors(nav: &[NavState], truth: &[TruthState]) -> MaxErrors {
    let mut e = MaxErrors {
        position_m: 0.0,
        velocity_mps: 0.0,
        attitude_mgon: 0.0,
    };
    for (s, t) in nav.iter().zip(truth) {
        assert_eq!(s.time, t.time);
        let (m, n) = radii(t.lat);
        let dn = (s.lat - t.lat) * (m + t.height);
        let de = (s.lon - t.lon) * (n + t.height) * t.lat.cos();
        let dd = t.height - s.height;
        e.position_m = e.position_m.max((dn * dn + de * de + dd * dd).sqrt());
        e.velocity_mps = e.velocity_mps.max((s.v_n - t.v_n).norm());
        e.attitude_mgon = e
            .attitude_mgon
            .max(s.q_nb.angle_to(&quat_from_euler(&t.euler)) * MGON_PER_RAD);
    }
    e
}

/// The exact record of `profile` at `rate_hz` over `window` (s from its start), taking
/// off in Vienna (the simulator's default site and start time).
fn exact_record(profile: &SurveyProfile, rate_hz: f64, window: (f64, f64)) -> ExactRecord {
    let site = Site {
        lat: 48.2f64.to_radians(),
        lon: 16.37f64.to_radians(),
        height: 180.0,
    };
    let grid = ImuGrid {
        time0: 345_600.0,
        rate_hz,
        offset_s: 0.37 / rate_hz,
        window,
    };
    simulate_exact(profile, &site, &grid, &[]).unwrap()
}

fn run(rate_hz: f64) {
    let profile = SurveyProfile::new(&SurveyProfileConfig::default()).unwrap();
    let (first_line_start, first_line_end) = profile.lines[0];
    let (second_line_start, _) = profile.lines[1];
    let rest = profile.config.rest_s;
    // 600 s from shortly before take-off, through the first line and the first turn.
    let window = (rest - 40.0, rest + 560.0);
    assert!(window.0 < rest && first_line_start > window.0 && second_line_start < window.1);
    assert!(first_line_end < window.1);
    let rec = exact_record(&profile, rate_hz, window);
    let mut fwd = Vec::new();
    mechanize(&rec.imu, &truth_nav(&rec.truth[0]), Direction::Forward, &mut fwd).unwrap();
    let e = max_errors(&fwd, &rec.truth);
    println!(
        "{rate_hz} Hz forward: position {:.2e} m, velocity {:.2e} m/s, attitude {:.2e} mgon",
        e.position_m, e.velocity_mps, e.attitude_mgon
    );
    assert!(e.position_m <= 0.02 && e.velocity_mps <= 1e-3 && e.attitude_mgon <= 0.05);

    let mut bwd = Vec::new();
    mechanize(
        &rec.imu,
        &truth_nav(rec.truth.last().unwrap()),
        Direction::Backward,
        &mut bwd,
    )
    .unwrap();
    let e = max_errors(&bwd, &rec.truth);
    println!(
        "{rate_hz} Hz backward: position {:.2e} m, velocity {:.2e} m/s, attitude {:.2e} mgon",
        e.position_m, e.velocity_mps, e.attitude_mgon
    );
    assert!(e.position_m <= 0.02 && e.velocity_mps <= 1e-3 && e.attitude_mgon <= 0.05);
    let h0 = euler_from_quat(&bwd[0].q_nb).z;
    assert!((h0 - rec.truth[0].euler.z).abs() < 1e-6);
}

#[test]
fn free_inertial_600_s_at_1000_hz() {
    run(1000.0);
}

#[test]
fn free_inertial_600_s_at_200_hz() {
    run(200.0);
}

/// Free-inertial navigation on the exact increments of `cfg`'s vehicle over its whole
/// record.
fn vehicle(cfg: &SurveyProfileConfig, rate_hz: f64) -> MaxErrors {
    let profile = SurveyProfile::new(cfg).unwrap();
    let vehicle = cfg.vehicle;
    let rec = exact_record(&profile, rate_hz, (0.0, profile.config.duration_s));
    let mut fwd = Vec::new();
    mechanize(&rec.imu, &truth_nav(&rec.truth[0]), Direction::Forward, &mut fwd).unwrap();
    let e = max_errors(&fwd, &rec.truth);
    println!(
        "{vehicle:?} at {rate_hz} Hz over {} s: position {:.2e} m, velocity {:.2e} m/s, attitude {:.2e} mgon",
        profile.config.duration_s, e.position_m, e.velocity_mps, e.attitude_mgon
    );
    e
}

/// Free-inertial navigation of `cfg`'s vehicle at `slow` and `fast` Hz: the errors at
/// `slow`, and the power of the rate by which the position error falls between the two.
fn order_of_convergence(cfg: &SurveyProfileConfig, slow: f64, fast: f64) -> (MaxErrors, f64) {
    let (a, b) = (vehicle(cfg, slow), vehicle(cfg, fast));
    let order = (a.position_m / b.position_m).ln() / (fast / slow).ln();
    println!(
        "{:?}: position error falls with the rate to the power {order:.2}",
        cfg.vehicle
    );
    (a, order)
}

/// The walk (its rests, the gait's oscillations, the hand's 7.3 Hz tremor) and the
/// multicopter (hovers, yaws, climbs) on free-inertial navigation over their whole
/// records: on the truth, and closing in on it at the second order of the mechanization
/// as the rate rises, so the kinematics and the increments agree.
#[test]
fn free_inertial_walk_and_multicopter() {
    // Measured 0.139 m, 9.5e-4 m/s, 4.9e-3 mgon at 166 Hz; 3.8e-3 m at 1000 Hz.
    let (slow, order) = order_of_convergence(&SurveyProfileConfig::walk(), 166.0, 1000.0);
    assert!(slow.position_m <= 0.2 && slow.velocity_mps <= 2e-3 && slow.attitude_mgon <= 0.01);
    assert!((1.8..2.2).contains(&order));
    let copter = SurveyProfileConfig::multicopter();
    // Measured 0.018 m, 6.5e-5 m/s, 8.6e-6 mgon.
    let e = vehicle(&copter, 200.0);
    assert!(e.position_m <= 0.03 && e.velocity_mps <= 2e-4 && e.attitude_mgon <= 0.05);
}

/// The fixed wing (take-off roll, rotation, climb along its path, banked turns, approach,
/// roll-out) on free-inertial navigation over its whole record, closing in on the truth
/// at the second order as the others (a speed rounded below zero after the roll-out once
/// turned its flight path by 180 deg: 3.4 m at any rate).
#[test]
fn free_inertial_fixed_wing() {
    // Measured 3.4e-3 m, 7.4e-6 m/s, 2.7e-6 mgon at 200 Hz; 1.4e-4 m at 1000 Hz.
    let (slow, order) = order_of_convergence(&SurveyProfileConfig::fixed_wing(), 200.0, 1000.0);
    assert!(slow.position_m <= 0.01 && slow.velocity_mps <= 1e-4 && slow.attitude_mgon <= 0.01);
    assert!((1.8..2.2).contains(&order));
}
