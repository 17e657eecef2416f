//! `make bench`: throughput of the simulator and of the strapdown mechanization on the
//! default 2 h, 1000 Hz helicopter flight (7.2 M samples), single-threaded.

use gnssins_core::attitude::quat_from_euler;
use gnssins_core::mechanization::{mechanize, Direction, NavState};
use gnssins_core::sim::sensor::apply_sensor_errors;
use gnssins_core::sim::trajectory::simulate_exact;
use gnssins_core::sim::{ImuGrid, SensorErrors, Site, SurveyProfile, SurveyProfileConfig, TriadErrors};
use std::hint::black_box;
use std::time::Instant;

fn main() {
    let cfg = SurveyProfileConfig::default();
    let profile = SurveyProfile::new(&cfg).expect("default profile");
    let site = Site {
        lat: 48.2f64.to_radians(),
        lon: 16.37f64.to_radians(),
        height: 180.0,
    };
    let grid = ImuGrid {
        time0: 345_600.0,
        rate_hz: 1000.0,
        offset_s: 0.37e-3,
        window: (0.0, cfg.duration_s),
    };
    let t = Instant::now();
    let rec = simulate_exact(&profile, &site, &grid, &[]).expect("simulation");
    let t_sim = t.elapsed().as_secs_f64();
    let n = rec.imu.len();
    let mut imu = rec.imu.clone();
    let errors = SensorErrors {
        gyro: TriadErrors {
            bias_sd: 1.5e-8,
            gm_beta: 3.494e-4,
            gm_sigma2: 8.56e-18,
            random_walk: 5.8e-7,
            scale_sd: 0.0,
        },
        accel: TriadErrors {
            bias_sd: 2.9e-4,
            gm_beta: 5.3986e-4,
            gm_sigma2: 3.82e-10,
            random_walk: 8.3e-5,
            scale_sd: 0.0,
        },
    };
    let t = Instant::now();
    apply_sensor_errors(&mut imu, &errors, 1).expect("sensor errors");
    let t_err = t.elapsed().as_secs_f64();
    let first = &rec.truth[0];
    let start = NavState {
        time: first.time,
        lat: first.lat,
        lon: first.lon,
        height: first.height,
        v_n: first.v_n,
        q_nb: quat_from_euler(&first.euler),
    };
    let mut out = Vec::with_capacity(n);
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let t = Instant::now();
        mechanize(black_box(&imu), &start, Direction::Forward, &mut out).expect("mechanize");
        best = best.min(t.elapsed().as_secs_f64());
        black_box(&out);
    }
    let last = *out.last().expect("states");
    let mut t_bwd = f64::INFINITY;
    for _ in 0..3 {
        let t = Instant::now();
        mechanize(black_box(&imu), &last, Direction::Backward, &mut out).expect("mechanize");
        t_bwd = t_bwd.min(t.elapsed().as_secs_f64());
        black_box(&out);
    }
    println!("samples                       {n}");
    println!(
        "simulate exact increments     {t_sim:.2} s  ({:.2} M samples/s)",
        n as f64 / t_sim / 1e6
    );
    println!("apply sensor errors           {t_err:.2} s");
    println!(
        "mechanize forward (best of 3) {best:.3} s  ({:.2} M samples/s)",
        n as f64 / best / 1e6
    );
    println!(
        "mechanize backward (best of 3) {t_bwd:.3} s  ({:.2} M samples/s)",
        n as f64 / t_bwd / 1e6
    );
}
