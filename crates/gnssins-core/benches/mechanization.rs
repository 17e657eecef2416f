//! `make bench`: throughput of the simulator, the strapdown mechanization and the
//! 15-state forward filter on the default 2 h, 1000 Hz helicopter flight (7.2 M
//! samples, 36 000 GNSS epochs), single-threaded.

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
    let filter_s = bench_filter(&imu, &rec.truth, &site, &grid, &errors);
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
    for (decimation, t) in filter_s {
        println!(
            "forward filter, 15 states, output every {decimation:>2} epoch(s): {t:.2} s  ({:.2} M samples/s)",
            n as f64 / t / 1e6
        );
    }
}

/// Times the 15-state forward filter with GNSS from the same flight (best of 2).
fn bench_filter(
    imu: &[gnssins_core::imu::ImuSample],
    truth: &[gnssins_core::sim::TruthState],
    site: &Site,
    grid: &ImuGrid,
    errors: &SensorErrors,
) -> Vec<(usize, f64)> {
    use gnssins_core::alignment::{AlignmentSensor, StaticDetector};
    use gnssins_core::blocks::{AccelBias, GaussMarkov, GyroDrift};
    use gnssins_core::error_model::{CoreNoise, StateLayout};
    use gnssins_core::filter::FilterConfig;
    use gnssins_core::measurements::GnssPosition;
    use gnssins_core::pipeline::{process_forward, Aiding, AttitudeInit, ProcessConfig};
    use gnssins_core::sim::{gnss, GnssConfig};
    use nalgebra::Vector3;

    let lever = Vector3::new(0.3, -0.1, -1.2);
    let gnss_truth: Vec<_> = truth.iter().step_by((grid.rate_hz / 5.0) as usize).copied().collect();
    let cfg = GnssConfig {
        sigma_horizontal_m: 0.02,
        sigma_vertical_m: 0.04,
        lever_arm_b: lever,
        ..Default::default()
    };
    let epochs: Vec<GnssPosition> = gnss::simulate_gnss(&gnss_truth, &cfg, 1)
        .expect("gnss")
        .iter()
        .map(|g| GnssPosition {
            time: g.time,
            lat: g.lat,
            lon: g.lon,
            height: g.height,
            sd_neu: Vector3::new(0.02, 0.02, 0.04),
            cov_ne_ed_dn: Vector3::zeros(),
        })
        .collect();
    let _ = site;
    let gm = |t: &TriadErrors| GaussMarkov {
        beta: t.gm_beta,
        sigma2: t.gm_sigma2,
        turn_on_sd: t.bias_sd,
    };
    let mut out = Vec::new();
    for decimation in [1, 10] {
        let layout = StateLayout::new(vec![
            Box::new(AccelBias(gm(&errors.accel))),
            Box::new(GyroDrift(gm(&errors.gyro))),
        ])
        .expect("layout");
        let noise = CoreNoise::isotropic(errors.accel.random_walk, errors.gyro.random_walk);
        let pc = ProcessConfig {
            filter: FilterConfig {
                decimation,
                ..FilterConfig::with_defaults(noise, lever)
            },
            detector: Some(StaticDetector::default()),
            attitude: AttitudeInit::Static(AlignmentSensor {
                accel_bias_sd: errors.accel.bias_sd,
                gyro_drift_sd: errors.gyro.bias_sd,
                velocity_random_walk: errors.accel.random_walk,
                angle_random_walk: errors.gyro.random_walk,
            }),
            smoother: gnssins_core::smoother::SmootherSettings::default(),
            start_position: None,
            end_position: None,
        };
        let mut best = f64::INFINITY;
        for _ in 0..2 {
            let t = Instant::now();
            let r = process_forward(&layout, &pc, black_box(imu), &epochs, Aiding::default()).expect("filter");
            best = best.min(t.elapsed().as_secs_f64());
            black_box(&r);
        }
        out.push((decimation, best));
        use gnssins_core::mechanization::Direction;
        use gnssins_core::pipeline::{process, process_smoothed};
        let t = Instant::now();
        let b = process(
            Direction::Backward,
            &layout,
            &pc,
            black_box(imu),
            &epochs,
            Aiding::default(),
        )
        .expect("reverse");
        let t_b = t.elapsed().as_secs_f64();
        black_box(&b);
        // The smoothed solution at every epoch into SBET records (not written to disk here),
        // the passes one after the other and at once.
        for concurrent in [false, true] {
            let mut sink = SplitSum::default();
            let mut pc = pc.clone();
            pc.smoother.concurrent = concurrent;
            let t = Instant::now();
            let s = process_smoothed(
                &layout,
                &pc,
                black_box(imu),
                &epochs,
                Aiding::default(),
                Some(&mut sink),
                None,
            )
            .expect("smoothed");
            let t_s = t.elapsed().as_secs_f64();
            println!(
                "reverse pass alone, output every {decimation:>2}: {t_b:.2} s; forward + reverse + smoothing with \
                 every epoch as an SBET record, {}: {t_s:.2} s ({} records, {} output epochs, {:.0} MB via the \
                 temporary file)",
                if concurrent {
                    "passes at once"
                } else {
                    "one after the other"
                },
                sink.0.load(std::sync::atomic::Ordering::Relaxed),
                s.smoothed.len(),
                s.spilled_bytes as f64 / 1e6,
            );
        }
    }
    out
}

/// Turns every smoothed epoch into its SBET record, as the file writer would, and counts
/// them into a shared total.
#[derive(Default)]
struct RecordSum {
    records: usize,
    sum: f64,
    total: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

impl gnssins_core::filter::SolutionSink for RecordSum {
    fn sample(&mut self, s: &gnssins_core::filter::SolutionSample<'_>) -> Result<(), gnssins_core::CoreError> {
        let r = gnssins_core::sbet::sbet_record(s);
        self.sum += black_box(r)[1];
        self.records += 1;
        Ok(())
    }

    fn finish(&mut self) -> Result<(), gnssins_core::CoreError> {
        self.total.fetch_add(self.records, std::sync::atomic::Ordering::Relaxed);
        Ok(())
    }
}

/// Both parts of the smoothed solution into [`RecordSum`]s; the records counted.
#[derive(Default)]
struct SplitSum(std::sync::Arc<std::sync::atomic::AtomicUsize>);

impl gnssins_core::filter::SplitSolution for SplitSum {
    fn split(
        &mut self,
        _m: usize,
    ) -> Result<[Box<dyn gnssins_core::filter::SolutionSink + Send>; 2], gnssins_core::CoreError> {
        let part = || RecordSum {
            total: std::sync::Arc::clone(&self.0),
            ..RecordSum::default()
        };
        Ok([Box::new(part()), Box::new(part())])
    }
}
