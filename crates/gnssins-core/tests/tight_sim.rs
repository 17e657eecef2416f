//! Tight coupling on simulated flights with exact truth: raw observations of the
//! antenna from real broadcast orbits (`tests/data/nav`, `sim::raw`), the satellites
//! prepared as for a receiver's file (`gnss::observables`), the pseudoranges and range
//! rates in the filter; against loose coupling on the single-point positions of the same
//! observations, and with a partial sky.

use gnssins_core::alignment::{AlignmentSensor, StaticDetector};
use gnssins_core::blocks::{AccelBias, GaussMarkov, GyroDrift};
use gnssins_core::earth::{ecef_to_geodetic, radii};
use gnssins_core::error_model::{CoreNoise, StateLayout};
use gnssins_core::filter::{Epoch, FilterConfig};
use gnssins_core::gnss::ephemeris::Constellation;
use gnssins_core::gnss::observables::{prepare, RangeEpoch};
use gnssins_core::gnss::rinex_nav::{self, NavFile};
use gnssins_core::gnss::spp::{solve, SppSettings};
use gnssins_core::measurements::carrier;
use gnssins_core::measurements::ranging::{self, ReceiverClock};
use gnssins_core::measurements::GnssPosition;
use gnssins_core::pipeline::{process_forward, process_smoothed, Aiding, AttitudeInit, ProcessConfig};
use gnssins_core::sim::raw::{simulate_raw, Blockage, ClockTruth, RawConfig, RawSimulation};
use gnssins_core::sim::{self, GnssConfig, ImuGrid, SensorErrors, Site, SurveyProfileConfig, TriadErrors};
use gnssins_core::smoother::SmootherSettings;
use nalgebra::Vector3;

mod common;

const DEG_PER_H: f64 = std::f64::consts::PI / 180.0 / 3600.0;
const MICRO_G: f64 = 9.806_65e-6;
/// GPS week and seconds of week of 2023-01-08 10:10 GPST, ten minutes after the
/// navigation file's first ephemerides.
const WEEK: i32 = 2244;
const TIME0: f64 = 36_600.0;
const LEVER: [f64; 3] = [0.3, -0.1, -1.2];

fn nav() -> NavFile {
    nav_file("SkydelRINEX_S_20238959_7200S_GN.rnx")
}

fn nav_file(name: &str) -> NavFile {
    let p = format!("{}/../../tests/data/nav/{name}", env!("CARGO_MANIFEST_DIR"));
    rinex_nav::parse(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// GPS and GLONASS: the same run's GLONASS ephemerides beside the GPS ones.
fn nav_with_glonass() -> NavFile {
    let mut n = nav();
    n.merge(nav_file("SkydelRINEX_S_20238959_1800S_RN.rnx"));
    n
}

/// An IMU grade: gyro and accelerometer errors (no scale factors).
#[derive(Clone, Copy)]
struct Grade {
    gyro: TriadErrors,
    accel: TriadErrors,
}

impl Grade {
    /// The paper's navigation-grade IMU.
    fn navigation() -> Self {
        let (gyro, accel) = common::paper_imu();
        Self { gyro, accel }
    }

    /// The tactical and MEMS grades of `gnssins init --profile` (config.py's
    /// `IMU_PROFILES`, without their scale factors): gyro bias, Gauss-Markov sigma and
    /// correlation time, angle random walk; the same of the accelerometers.
    fn profile(gyro: [f64; 4], accel: [f64; 4]) -> Self {
        let triad = |v: [f64; 4], unit: f64, walk: f64| TriadErrors {
            bias_sd: v[0] * unit,
            gm_beta: 1.0 / v[2],
            gm_sigma2: (v[1] * unit).powi(2),
            random_walk: v[3] * walk,
            scale_sd: 0.0,
        };
        let per_sqrt_h = 1.0 / 60.0;
        Self {
            gyro: triad(gyro, DEG_PER_H, std::f64::consts::PI / 180.0 * per_sqrt_h),
            accel: triad(accel, MICRO_G, per_sqrt_h),
        }
    }

    fn tactical() -> Self {
        Self::profile([1.0, 0.3, 1000.0, 0.05], [300.0, 50.0, 1000.0, 0.05])
    }

    fn mems() -> Self {
        Self::profile([10.0, 3.0, 300.0, 0.2], [3000.0, 200.0, 300.0, 0.1])
    }
}

fn flight(duration: f64, seed: u64, grade: &Grade) -> sim::Simulation {
    let cfg = sim::SimulationConfig {
        profile: SurveyProfileConfig {
            duration_s: duration,
            rest_s: 120.0,
            ..Default::default()
        },
        site: Site {
            lat: 48.2f64.to_radians(),
            lon: 16.37f64.to_radians(),
            height: 180.0,
        },
        grid: ImuGrid {
            time0: TIME0,
            rate_hz: 200.0,
            offset_s: 0.37 / 200.0,
            window: (0.0, duration),
        },
        gnss_rate_hz: 5.0,
        gnss: GnssConfig {
            lever_arm_b: Vector3::from(LEVER),
            ..Default::default()
        },
        errors: SensorErrors {
            gyro: grade.gyro,
            accel: grade.accel,
        },
        seed,
        event_times: Vec::new(),
    };
    sim::simulate(&cfg).unwrap()
}

/// The carrier phase's noise at the zenith (m).
const CARRIER_SD: f64 = 0.003;

fn raw(sim: &sim::Simulation, nav: &NavFile, blockages: Vec<Blockage>) -> RawSimulation {
    raw_with(sim, nav, blockages, 0.0)
}

/// With the carrier phase, and `slips_per_hour` unflagged cycle slips per satellite.
fn raw_with(sim: &sim::Simulation, nav: &NavFile, blockages: Vec<Blockage>, slips_per_hour: f64) -> RawSimulation {
    raw_of(sim, nav, &[Constellation::Gps], blockages, slips_per_hour, 11)
}

/// Of the constellations `systems`, the noise drawn from `seed`.
fn raw_of(
    sim: &sim::Simulation,
    nav: &NavFile,
    systems: &[Constellation],
    blockages: Vec<Blockage>,
    slips_per_hour: f64,
    seed: u64,
) -> RawSimulation {
    simulate_raw(
        &sim.gnss_truth,
        nav,
        &raw_config(nav, systems, blockages, slips_per_hour, seed),
    )
    .unwrap()
}

/// The simulator's settings of [`raw_of`].
fn raw_config(
    nav: &NavFile,
    systems: &[Constellation],
    blockages: Vec<Blockage>,
    slips_per_hour: f64,
    seed: u64,
) -> RawConfig {
    let clock = clock();
    RawConfig {
        systems: systems.to_vec(),
        week: WEEK,
        cutoff: 10f64.to_radians(),
        pseudorange_sd_m: 0.5,
        noise_weighting: Default::default(),
        range_rate_sd_mps: 0.05,
        carrier_sd_m: Some(CARRIER_SD),
        slips_per_hour,
        multipath_sd_m: 0.0,
        multipath_time_s: 60.0,
        klobuchar: nav.klobuchar,
        iono_error: 0.0,
        ephemeris_error: None,
        troposphere: true,
        clock: ClockTruth {
            bias_m: 250.0,
            drift_mps: 40.0,
            bias_psd: clock.bias_psd,
            drift_psd: clock.drift_psd,
        },
        blockages,
        lever_arm_b: Vector3::from(LEVER),
        seed,
    }
}

fn clock() -> ReceiverClock {
    if std::env::var("CLOCK").as_deref() == Ok("ocxo") {
        ReceiverClock::ocxo()
    } else {
        ReceiverClock::tcxo()
    }
}

fn gm(t: &TriadErrors) -> GaussMarkov {
    GaussMarkov {
        beta: t.gm_beta,
        sigma2: t.gm_sigma2,
        turn_on_sd: t.bias_sd,
    }
}

/// How the filter is aided.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Coupling {
    Loose,
    Tight,
    /// Tight with the carrier phases differenced between epochs.
    Carrier,
}

fn layout(grade: &Grade, coupling: Coupling) -> StateLayout {
    let mut blocks: Vec<Box<dyn gnssins_core::blocks::ErrorBlock>> = vec![
        Box::new(AccelBias(gm(&grade.accel))),
        Box::new(GyroDrift(gm(&grade.gyro))),
    ];
    if coupling != Coupling::Loose {
        blocks.push(Box::new(clock()));
    }
    if coupling == Coupling::Carrier {
        blocks.push(Box::new(carrier::EpochCopy::position()));
        blocks.push(Box::new(carrier::EpochCopy::clock()));
    }
    StateLayout::new(blocks).unwrap()
}

/// The filter's settings: the true error model; aligned at rest, or (a MEMS gyro cannot
/// gyrocompass) given the true attitude at the start within 0.1 deg and a heading within
/// 2 deg.
fn config(grade: &Grade, sim: &sim::Simulation) -> ProcessConfig {
    let (gyro, accel) = (grade.gyro, grade.accel);
    let sensor = AlignmentSensor {
        accel_bias_sd: accel.bias_sd,
        gyro_drift_sd: gyro.bias_sd,
        velocity_random_walk: accel.random_walk,
        angle_random_walk: gyro.random_walk,
    };
    let attitude = if gyro.bias_sd > 5.0 * DEG_PER_H {
        let mut euler = sim.truth[0].euler;
        let d = 0.1f64.to_radians();
        euler += Vector3::new(d, -d, 1.5f64.to_radians());
        AttitudeInit::Given {
            euler,
            sd: Vector3::new(d, d, 2f64.to_radians()),
        }
    } else {
        AttitudeInit::Static(sensor)
    };
    ProcessConfig {
        filter: FilterConfig {
            covariance_interval_s: 0.02,
            ..FilterConfig::with_defaults(
                CoreNoise::isotropic(accel.random_walk, gyro.random_walk),
                Vector3::from(LEVER),
            )
        },
        detector: Some(StaticDetector::default()),
        attitude,
        smoother: SmootherSettings::default(),
        start_position: None,
        end_position: None,
    }
}

/// The single-point positions of the observations (where an epoch has four satellites),
/// with the sigma `sd_h` / `2 sd_h` (m).
fn single_points(r: &RawSimulation, nav: &NavFile, sd_h: f64) -> Vec<GnssPosition> {
    let s = SppSettings {
        systems: vec![Constellation::Gps],
        elevation_mask: 10f64.to_radians(),
        klobuchar: nav.klobuchar,
        max_iterations: 10,
        max_gdop: 30.0,
    };
    let mut start = None;
    let mut out = Vec::new();
    for e in &r.obs.epochs {
        let Ok(sol) = solve(e, &r.obs, nav, start, &s) else {
            continue;
        };
        start = Some(sol.position);
        let (lat, lon, height) = ecef_to_geodetic(&Vector3::from(sol.position));
        out.push(GnssPosition {
            time: e.time.sow,
            lat,
            lon,
            height,
            sd_neu: Vector3::new(sd_h, sd_h, 2.0 * sd_h),
            cov_ne_ed_dn: Vector3::zeros(),
        });
    }
    out
}

/// Errors against truth per epoch after `from` (s): NED position, velocity, attitude,
/// and the filter's sigmas.
struct Scored {
    time: Vec<f64>,
    err: Vec<[f64; 9]>,
    sd: Vec<[f64; 9]>,
}

fn score(epochs: &[Epoch], truth: &[sim::TruthState], from: f64) -> Scored {
    let mut s = Scored {
        time: Vec::new(),
        err: Vec::new(),
        sd: Vec::new(),
    };
    for e in epochs.iter().filter(|e| e.state.time > from) {
        let i = truth.partition_point(|x| x.time < e.state.time - 1e-9);
        s.time.push(e.state.time);
        s.err.push(common::error_against(&e.state, &truth[i]));
        let mut sd = [0.0; 9];
        sd.copy_from_slice(&e.sd[..9]);
        s.sd.push(sd);
    }
    s
}

impl Scored {
    /// RMS of the components `idx` together (root of the summed mean squares) over the
    /// epochs in `(a, b)`.
    fn rms(&self, idx: &[usize], a: f64, b: f64) -> f64 {
        let (mut sq, mut n) = (0.0, 0usize);
        for (t, e) in self.time.iter().zip(&self.err) {
            if *t > a && *t < b {
                sq += idx.iter().map(|&i| e[i] * e[i]).sum::<f64>();
                n += 1;
            }
        }
        (sq / n.max(1) as f64).sqrt()
    }
    /// The sum over the epochs in `(a, b)` of the squared error over sigma of the
    /// components `idx`, averaged over the components, and the number of epochs.
    fn window_nsq(&self, idx: &[usize], a: f64, b: f64) -> (f64, usize) {
        let (mut sq, mut n) = (0.0, 0usize);
        for ((t, e), s) in self.time.iter().zip(&self.err).zip(&self.sd) {
            if *t > a && *t < b {
                sq += idx.iter().map(|&i| (e[i] / s[i]).powi(2)).sum::<f64>() / idx.len() as f64;
                n += 1;
            }
        }
        (sq, n)
    }
    /// The horizontal RMS over the epochs in `(a, b)` along the unit vector `u` (north,
    /// east) and across it.
    fn split_rms(&self, u: nalgebra::Vector2<f64>, a: f64, b: f64) -> (f64, f64) {
        let (mut x, mut y, mut n) = (0.0, 0.0, 0usize);
        for (t, e) in self.time.iter().zip(&self.err) {
            if *t > a && *t < b {
                x += (e[0] * u.x + e[1] * u.y).powi(2);
                y += (e[1] * u.x - e[0] * u.y).powi(2);
                n += 1;
            }
        }
        ((x / n as f64).sqrt(), (y / n as f64).sqrt())
    }
    /// rms(error / sigma) of the components `idx`, over all epochs.
    fn nrms(&self, idx: &[usize]) -> f64 {
        let mut sq = 0.0;
        for (e, s) in self.err.iter().zip(&self.sd) {
            sq += idx.iter().map(|&i| (e[i] / s[i]).powi(2)).sum::<f64>() / idx.len() as f64;
        }
        (sq / self.err.len() as f64).sqrt()
    }
}

fn aiding<'a>(nav: &NavFile, ranges: &'a [RangeEpoch], systems: &'a [Constellation], coupling: Coupling) -> Aiding<'a> {
    Aiding {
        ranges: ranging::Input {
            epochs: ranges,
            settings: ranging::Settings {
                systems,
                klobuchar: nav.klobuchar,
                pseudorange_sd_m: 0.5,
                range_rate_sd_mps: 0.05,
                carrier_sd_m: (coupling == Coupling::Carrier).then_some(CARRIER_SD),
                ..Default::default()
            },
        },
        ..Default::default()
    }
}

/// What a grade's case measured, per coupling (loose, tight, tight with the carrier).
struct Case {
    /// Horizontal RMS (m) and velocity RMS (m/s) after the alignment.
    open: [(f64, f64); 3],
    /// rms(error / sigma) of the position, velocity and attitude.
    honesty: [[f64; 3]; 3],
}

const COUPLINGS: [Coupling; 3] = [Coupling::Loose, Coupling::Tight, Coupling::Carrier];

/// Loose coupling on the single points of the raw observations against tight coupling
/// on the raw observations themselves (without and with the carrier phase), forward, on
/// a 15 min flight with an IMU of `grade` under an open sky.
fn case(name: &str, grade: &Grade) -> Case {
    let nav = nav();
    let sim = flight(900.0, 3, grade);
    let cfg = config(grade, &sim);
    let t_end = sim.truth.last().unwrap().time;
    let from = TIME0 + 150.0;
    let systems = [Constellation::Gps];
    let open = raw(&sim, &nav, Vec::new());
    let counts: Vec<usize> = open.obs.epochs.iter().map(|e| e.satellites.len()).collect();
    let ranges = prepare(&open.obs, &nav, &systems);
    // The single-point positions' own error, for the loose filter's sigma.
    let spp_rms = {
        let spp = single_points(&open, &nav, 1.0);
        let mut sq = 0.0;
        for g in &spp {
            let i = sim.gnss.partition_point(|x| x.time < g.time - 1e-9);
            let (lat, lon, h) = sim.gnss[i].truth;
            let (m, n) = radii(lat);
            sq += ((g.lat - lat) * (m + h)).powi(2) + ((g.lon - lon) * (n + h) * lat.cos()).powi(2);
        }
        (sq / (2.0 * spp.len() as f64)).sqrt()
    };
    let spp = single_points(&open, &nav, spp_rms);
    println!(
        "{name}: {}..{} satellites an epoch; {} single points, {spp_rms:.3} m RMS per horizontal axis",
        counts.iter().min().unwrap(),
        counts.iter().max().unwrap(),
        spp.len()
    );
    let run = |positions: &[GnssPosition], ranges: &[RangeEpoch], coupling: Coupling| {
        let aid = match coupling {
            Coupling::Loose => Aiding::default(),
            c => aiding(&nav, ranges, &systems, c),
        };
        let out = process_forward(&layout(grade, coupling), &cfg, &sim.imu, positions, aid).unwrap();
        let inn = &out.filter.innovations;
        let rejected = inn.records.iter().filter(|r| !r.accepted).count();
        (score(&out.filter.epochs, &sim.truth, from), rejected, inn.records.len())
    };
    let runs = COUPLINGS.map(|c| run(&spp, &ranges, c));
    let out = Case {
        open: runs
            .each_ref()
            .map(|(s, _, _)| (s.rms(&[0, 1], from, t_end), s.rms(&[3, 4, 5], from, t_end))),
        honesty: runs
            .each_ref()
            .map(|(s, _, _)| [s.nrms(&[0, 1, 2]), s.nrms(&[3, 4, 5]), s.nrms(&[6, 7, 8])]),
    };
    for (k, c) in COUPLINGS.iter().enumerate() {
        let ((h, v), n, (_, rejected, records)) = (out.open[k], out.honesty[k], &runs[k]);
        println!(
            "{name}, open sky, {c:?}: horizontal {h:.3} m, velocity {v:.4} m/s, rms(err/sd) {:.2} / {:.2} / {:.2}, \
             rejected {rejected} of {records}",
            n[0], n[1], n[2]
        );
    }
    out
}

/// The tight filters against truth and the loose one on an open sky: at least as
/// accurate, velocity better (the carrier's better still), sigmas honest. (The
/// attitude's after a static alignment of the tactical IMU, its heading within 6 deg,
/// is 2-3 sigma off for some 300 s in every filter, 1.49 and 1.44 over the record: as
/// honest as the loose filter's there.)
fn check_open(c: &Case) {
    let [(hl, vl), (ht, vt), (hc, vc)] = c.open;
    assert!(ht <= hl, "horizontal: tight {ht} m, loose {hl} m");
    assert!(vt < vl, "velocity: tight {vt} m/s, loose {vl} m/s");
    assert!(hc <= 1.05 * ht, "horizontal: with the carrier {hc} m, tight {ht} m");
    assert!(vc < 0.8 * vt, "velocity: with the carrier {vc} m/s, tight {vt} m/s");
    for (k, h) in c.honesty.iter().enumerate().skip(1) {
        for r in &h[..2] {
            assert!((0.8..1.3).contains(r), "rms(err/sd) {h:?}");
        }
        // The attitude's is mostly the heading's, one slowly changing error per flight:
        // with the carrier's sigmas the smallest, its realization decides (with the
        // carrier noise drawn otherwise 1.15 / 1.26 / 0.82 by grade, now 1.46 / 1.22 /
        // 0.75). The navigation grade keeps a heading error of 4-5e-5 rad to the end in
        // all three filters, loose too, against a sigma of 3.0 (loose), 2.6 (tight) and
        // 2.0e-5 rad (carrier).
        let range = if k == 1 {
            0.8..1.3f64.max(1.1 * c.honesty[0][2])
        } else {
            0.7..1.6
        };
        assert!(
            range.contains(&h[2]),
            "attitude rms(err/sd) {} (loose {})",
            h[2],
            c.honesty[0][2]
        );
    }
}

#[test]
fn tight_coupling_navigation_grade_open_sky_and_smoothed() {
    let grade = Grade::navigation();
    check_open(&case("navigation", &grade));
    // Smoothed: both passes with the ranges (the reverse one runs the clock backward).
    let nav = nav();
    let sim = flight(900.0, 3, &grade);
    let (from, t_end) = (TIME0 + 150.0, sim.truth.last().unwrap().time);
    let systems = [Constellation::Gps];
    let open = raw(&sim, &nav, Vec::new());
    let ranges = prepare(&open.obs, &nav, &systems);
    let spp = single_points(&open, &nav, 0.92);
    let cfg = config(&grade, &sim);
    // Tight on code and Doppler, then with the carrier phase too, whose copies of the
    // previous epoch the combination leaves out (they mean an earlier epoch forward, a
    // later one in reverse).
    let mut smoothed = Vec::new();
    for coupling in [Coupling::Tight, Coupling::Carrier] {
        let sm = process_smoothed(
            &layout(&grade, coupling),
            &cfg,
            &sim.imu,
            &spp,
            aiding(&nav, &ranges, &systems, coupling),
            None,
            None,
        )
        .unwrap();
        let (sf, sr, ss) = (
            score(&sm.forward.filter.epochs, &sim.truth, from),
            score(&sm.reverse.filter.epochs, &sim.truth, from),
            score(&sm.smoothed, &sim.truth, from),
        );
        let h = [&sf, &sr, &ss].map(|s| s.rms(&[0, 1], from, t_end));
        let nrms = [[0, 1, 2], [3, 4, 5], [6, 7, 8]].map(|g| ss.nrms(&g));
        println!(
            "navigation, smoothed, {coupling:?}: horizontal forward {:.3} m, reverse {:.3} m, smoothed {:.3} m; \
             smoothed vertical {:.3} m, velocity {:.4} m/s, rms(err/sd) {:.2} / {:.2} / {:.2}",
            h[0],
            h[1],
            h[2],
            ss.rms(&[2], from, t_end),
            ss.rms(&[3, 4, 5], from, t_end),
            nrms[0],
            nrms[1],
            nrms[2],
        );
        // The reverse pass rejects three zero angular rate updates at the rests' edges,
        // as the loose one does; no range, no carrier phase difference.
        let inn = &sm.reverse.filter.innovations;
        let ranges_rejected = inn
            .records
            .iter()
            .filter(|r| !r.accepted && inn.names[r.source as usize].starts_with("gnss_"))
            .count();
        assert_eq!(ranges_rejected, 0);
        smoothed.push((h, nrms));
    }
    let [(ht, nt), (hc, nc)] = [smoothed[0], smoothed[1]];
    assert!(ht[2] < 0.6 * ht[0], "tight: smoothed {} m, forward {} m", ht[2], ht[0]);
    for r in nt {
        assert!((0.8..1.3).contains(&r), "tight, smoothed rms(err/sd) {nt:?}");
    }
    // With the carrier the forward pass is better by a third, and the smoothed
    // solution is what two independent passes give, 0.72 of it: both passes now average
    // the code noise over long windows, the past and the future, while tight's lagging
    // passes err to opposite sides and cancel. Either way the smoothed horizontal error
    // is the code noise's limit: the differences carry no absolute position, and tight's
    // is as good (0.047 / 0.049 m). Its attitude: the heading error that every filter
    // leaves (above), against the smallest sigma.
    assert!(
        hc[2] < 0.8 * hc[0] && hc[2] < 1.1 * ht[2],
        "carrier: smoothed {hc:?} m, tight {ht:?} m"
    );
    for r in &nc[..2] {
        assert!((0.8..1.3).contains(r), "carrier, smoothed rms(err/sd) {nc:?}");
    }
    assert!(
        (0.7..1.6).contains(&nc[2]),
        "carrier, smoothed attitude rms(err/sd) {nc:?}"
    );
}

/// The partial skies of the 60 s window `(a, b)`, each with its name and the number of
/// satellites it leaves. A slope on the right of the survey line (heading 200 deg) hides
/// everything below 75 deg but a sector in the south-west: 34 and 10 deg high there and
/// one satellite at 82 deg (G05, G20, G13), or two with a narrower sector (G05, G13). A
/// street canyon leaves the highest three (G13, G14, G15 at 82, 64 and 51 deg), or two.
fn partial_skies(a: f64, b: f64) -> [(&'static str, usize, Blockage); 4] {
    let deg = |d: f64| d.to_radians();
    let slope = |az_to: f64| Blockage::Sector {
        start: a,
        end: b,
        az_from: deg(240.0),
        az_to: deg(az_to),
        below: deg(75.0),
    };
    let canyon = |keep| Blockage::Keep { start: a, end: b, keep };
    [
        ("slope", 3, slope(180.0)),
        ("canyon", 3, canyon(3)),
        ("slope", 2, slope(210.0)),
        ("canyon", 2, canyon(2)),
    ]
}

/// The horizontal direction (north, east) that the satellites of `epoch` decide, seen
/// from `at`, with a receiver clock to determine beside the position: with two, the
/// difference of their lines of sight (the sum measures the clock with the position
/// along it, which a crystal clock's wandering drift leaves open); with three, the
/// horizontal part of the one direction no difference measures (the normal of the plane
/// through the three lines of sight's ends), which is the one they leave open.
fn sky_direction(epoch: &RangeEpoch, at: &sim::TruthState) -> nalgebra::Vector2<f64> {
    use gnssins_core::earth::{c_en, geodetic_to_ecef};
    let r = geodetic_to_ecef(at.lat, at.lon, at.height);
    let c_ne = c_en(at.lat, at.lon).transpose();
    let los: Vec<Vector3<f64>> = epoch
        .satellites
        .iter()
        .map(|s| c_ne * (Vector3::from(s.position) - r).normalize())
        .collect();
    let d = match los.len() {
        2 => los[0] - los[1],
        3 => (los[1] - los[0]).cross(&(los[2] - los[0])),
        n => panic!("{n} satellites"),
    };
    nalgebra::Vector2::new(d.x, d.y).normalize()
}

/// What the partial skies measured over the realizations, per coupling (loose, tight,
/// tight with the carrier), in their order in [`partial_skies`].
struct PartialSky {
    name: &'static str,
    satellites: usize,
    /// Horizontal RMS in the window over all realizations (m).
    rms: [f64; 3],
    /// Its parts along and across the direction of [`sky_direction`] (m).
    along: [f64; 3],
    across: [f64; 3],
    /// The smallest ratio of the loose filter's horizontal RMS to the carrier's in one
    /// realization.
    worst_carrier_ratio: f64,
    /// rms(error / sigma) of the horizontal position in the window.
    honesty: [f64; 3],
}

/// Realizations of the partial skies.
const PARTIAL_REALIZATIONS: u64 = 8;

/// 60 s of a partial sky in a 15 min flight, forward, over [`PARTIAL_REALIZATIONS`]
/// realizations of the IMU's errors and the observations' noise: one realization says
/// little, the error of a minute without GNSS being one draw of the IMU's biases (the
/// loose filter's error in the window ranged 0.9-2.9 m with the tactical IMU). Loose
/// coupling has no single point there; it runs once per realization: its forward pass
/// in the window depends on the single points before it alone, the same under every sky.
fn partial_sky(name: &str, grade: &Grade) -> Vec<PartialSky> {
    let nav = nav();
    let systems = [Constellation::Gps];
    let (a, b) = (TIME0 + 500.0, TIME0 + 560.0);
    let skies = partial_skies(a, b);
    let mut sq = [[0.0f64; 3]; 4];
    let (mut along, mut across) = ([[0.0f64; 3]; 4], [[0.0f64; 3]; 4]);
    let mut nsq = [[0.0f64; 3]; 4];
    let mut count = 0usize;
    let mut worst = [f64::INFINITY; 4];
    for r in 0..PARTIAL_REALIZATIONS {
        // The flight to the window's end: what follows cannot change a forward pass in it.
        let mut sim = flight(900.0, 3 + r, grade);
        let end = b + 1.0;
        sim.imu.truncate(sim.imu.partition_point(|s| s.time < end));
        sim.gnss_truth
            .truncate(sim.gnss_truth.partition_point(|s| s.time < end));
        let cfg = config(grade, &sim);
        let run = |positions: &[GnssPosition], ranges: &[RangeEpoch], coupling: Coupling| {
            let aid = match coupling {
                Coupling::Loose => Aiding::default(),
                c => aiding(&nav, ranges, &systems, c),
            };
            let out = process_forward(&layout(grade, coupling), &cfg, &sim.imu, positions, aid).unwrap();
            score(&out.filter.epochs, &sim.truth, a)
        };
        let mut loose = None;
        let mut first_spp = None;
        for (k, (sky, keep, blockage)) in skies.iter().enumerate() {
            let part = raw_of(&sim, &nav, &systems, vec![*blockage], 0.0, 103 + r);
            let inside = part.obs.epochs.iter().filter(|e| e.time.sow > a && e.time.sow < b);
            assert!(
                inside.clone().all(|e| e.satellites.len() == *keep),
                "{sky}: satellites {:?}",
                inside.map(|e| e.satellites.len()).collect::<Vec<_>>()
            );
            let ranges = prepare(&part.obs, &nav, &systems);
            let mid = ranges.partition_point(|e| e.time.sow < a + 30.0);
            let at = sim.gnss_truth.partition_point(|x| x.time < ranges[mid].time.sow - 1e-9);
            let u = sky_direction(&ranges[mid], &sim.gnss_truth[at]);
            // The single points' sigma: their error under the open sky (`case`).
            let spp = single_points(&part, &nav, 0.92);
            assert!(!spp.iter().any(|g| g.time > a && g.time < b), "{sky}: single points");
            let before: Vec<GnssPosition> = spp.iter().filter(|g| g.time < a).copied().collect();
            assert!(
                *first_spp.get_or_insert_with(|| before.clone()) == before,
                "{sky}: the single points before the window differ from the first sky's"
            );
            let loose = loose.get_or_insert_with(|| run(&spp, &ranges, Coupling::Loose));
            let tight = [Coupling::Tight, Coupling::Carrier].map(|c| run(&spp, &ranges, c));
            let runs = [&*loose, &tight[0], &tight[1]];
            let h = runs.map(|s| s.rms(&[0, 1], a, b));
            for c in 0..3 {
                sq[k][c] += h[c] * h[c];
                let (x, y) = runs[c].split_rms(u, a, b);
                along[k][c] += x * x;
                across[k][c] += y * y;
                nsq[k][c] += runs[c].window_nsq(&[0, 1], a, b).0;
            }
            if k == 0 {
                count += runs[0].window_nsq(&[0, 1], a, b).1;
            }
            worst[k] = worst[k].min(h[0] / h[2]);
        }
    }
    let n = PARTIAL_REALIZATIONS as f64;
    let out: Vec<PartialSky> = skies
        .iter()
        .enumerate()
        .map(|(k, (sky, keep, _))| PartialSky {
            name: sky,
            satellites: *keep,
            rms: sq[k].map(|x| (x / n).sqrt()),
            along: along[k].map(|x| (x / n).sqrt()),
            across: across[k].map(|x| (x / n).sqrt()),
            worst_carrier_ratio: worst[k],
            honesty: nsq[k].map(|x| (x / count as f64).sqrt()),
        })
        .collect();
    for p in &out {
        let [hl, ht, hc] = p.rms;
        println!(
            "{name}, {} {} satellites, 60 s, {PARTIAL_REALIZATIONS} realizations: horizontal loose {hl:.3} m, tight \
             {ht:.3} m ({:.1}x), with the carrier {hc:.3} m ({:.1}x, the worst realization {:.1}x); window rms(err/sd) \
             {:.2} / {:.2} / {:.2}",
            p.name,
            p.satellites,
            hl / ht,
            hl / hc,
            p.worst_carrier_ratio,
            p.honesty[0],
            p.honesty[1],
            p.honesty[2]
        );
        let (what, al, ac) = (
            if p.satellites == 2 { "measured" } else { "left open" },
            p.along,
            p.across,
        );
        println!(
            "    along the direction {what}: {:.3} / {:.3} / {:.3} m; across it: {:.3} / {:.3} / {:.3} m",
            al[0], al[1], al[2], ac[0], ac[1], ac[2]
        );
    }
    out
}

/// The partial skies against the loose filter, horizontal RMS over the realizations:
/// with three satellites and their carrier phases at most a fifth of its error, on code
/// and Doppler alone at most `1 / tight3` of it. With two, along the direction they
/// measure at most a fifth with the carrier (and `1 / tight2` without), and across it
/// at most `1 / across2` (with the carrier). Sigmas honest in the window.
fn check_partial(p: &[PartialSky], tight3: f64, tight2: f64, across2: f64) {
    for s in p {
        let [hl, ht, hc] = s.rms;
        let what = format!("{} {} satellites", s.name, s.satellites);
        if s.satellites == 3 {
            assert!(ht <= hl / tight3, "{what}: tight {ht} m, loose {hl} m");
            assert!(hc <= hl / 5.0, "{what}: with the carrier {hc} m, loose {hl} m");
        } else {
            let ([al, at, ac], [xl, _, xc]) = (s.along, s.across);
            assert!(at <= al / tight2 && ac <= al / 5.0, "{what}: along {:?} m", s.along);
            assert!(xc <= xl / across2, "{what}: across {:?} m", s.across);
        }
        for r in s.honesty {
            assert!((0.6..1.3).contains(&r), "{what}: window rms(err/sd) {:?}", s.honesty);
        }
    }
}

#[test]
fn tight_coupling_tactical_grade_open_sky() {
    check_open(&case("tactical", &Grade::tactical()));
}

#[test]
fn tight_coupling_tactical_grade_partial_sky() {
    // The loose filter drifts 1.9 m in the minute (RMS over the realizations). Three
    // satellites: 2.6x and 2.8x on code and Doppler (slope, canyon), 5.8x and 5.0x with
    // the carrier, the error left along the one direction they do not measure. Two: along
    // the line they measure 3.8x and 5.7x (8.7x and 15x with the carrier), across it 1.6x
    // and 1.8x (1.9x and 2.6x): there the position goes with the clock, so overall 2.1x
    // (2.7x and 2.9x with the carrier), not the fifth.
    check_partial(&partial_sky("tactical", &Grade::tactical()), 2.5, 3.5, 1.8);
}

#[test]
fn tight_coupling_mems_grade_open_sky() {
    check_open(&case("mems", &Grade::mems()));
}

#[test]
fn tight_coupling_mems_grade_partial_sky() {
    // The loose filter drifts 7.1 m. Three satellites: 4.8x and 4.0x on code and
    // Doppler, 15x and 9.1x with the carrier. Two: along their line 5.5x and 15x (17x and
    // 57x with the carrier), across it 2.2x and 1.6x with the carrier.
    check_partial(&partial_sky("mems", &Grade::mems()), 3.5, 5.0, 1.5);
}

/// The ranges' model at the true state and clock: residuals of the simulated noise's
/// size, and a Jacobian that matches the change of the residuals when the state moves.
#[test]
fn ranges_at_the_truth_and_their_jacobian() {
    use gnssins_core::blocks::ImuCorrection;
    use gnssins_core::measurements::{Context, Linearization, Window};
    let nav = nav();
    let grade = Grade::navigation();
    let sim = flight(600.0, 3, &grade);
    let open = raw(&sim, &nav, Vec::new());
    let systems = [Constellation::Gps];
    let ranges = prepare(&open.obs, &nav, &systems);
    let input = ranging::Input {
        epochs: &ranges,
        settings: ranging::Settings {
            systems: &systems,
            klobuchar: nav.klobuchar,
            ..Default::default()
        },
    };
    let lay = layout(&grade, Coupling::Tight);
    let clock = lay.offset(ranging::CLOCK).unwrap();
    for (kind, sd) in [(0, 0.5), (1, 0.05)] {
        let mut src = if kind == 0 {
            ranging::Source::pseudoranges(input)
        } else {
            ranging::Source::range_rates(input)
        };
        let (mut sq, mut count, mut worst_h) = (0.0, 0usize, 0.0f64);
        for k in (0..sim.gnss_truth.len()).step_by(25) {
            let tr = sim.gnss_truth[k];
            let st = common::truth_nav(&tr);
            let mut corr = ImuCorrection::default();
            corr.extra[0] = open.clock[k].0;
            corr.extra[1] = open.clock[k].1;
            let ctx = Context {
                state: &st,
                layout: &lay,
                correction: &corr,
                lever_arm_b: Vector3::from(LEVER),
                omega_ib_b: tr.omega_ib_b,
                accel_n: Vector3::zeros(),
                window: Window::default(),
            };
            let lin = |src: &mut ranging::Source<'_>, ctx: &Context<'_>| {
                match gnssins_core::measurements::Aiding::<18>::linearize(src, k, ctx) {
                    Some(Linearization::Any(m)) => m,
                    _ => panic!("no satellites at epoch {k}"),
                }
            };
            let m = lin(&mut src, &ctx);
            for i in 0..m.z.len() {
                sq += m.z[i] * m.z[i] / m.r[(i, i)];
            }
            count += m.z.len();
            assert!((m.r[(0, 0)].sqrt() - sd).abs() < 10.0 * sd);
            // The state 1 m north and 0.1 m/s up, the clock 2 m and 0.2 m/s ahead: the
            // error state x (estimate minus truth, the clock's truth minus estimate).
            let (mm, _) = radii(tr.lat);
            let mut moved = st;
            moved.lat += 1.0 / (mm + tr.height);
            moved.v_n.z += 0.1;
            let mut c2 = corr;
            c2.extra[0] += 2.0;
            c2.extra[1] += 0.2;
            let m2 = lin(
                &mut src,
                &Context {
                    state: &moved,
                    correction: &c2,
                    ..ctx
                },
            );
            for i in 0..m.z.len() {
                let hx = m.h[(i, 0)] + 0.1 * m.h[(i, 5)] - 2.0 * m.h[(i, clock)] - 0.2 * m.h[(i, clock + 1)];
                worst_h = worst_h.max((m2.z[i] - m.z[i] - hx).abs());
            }
        }
        let nrms = (sq / count as f64).sqrt();
        println!("kind {kind}: {count} residuals, rms(residual/sd) {nrms:.3}, Jacobian off by at most {worst_h:.2e}");
        assert!((0.9..1.1).contains(&nrms), "rms(residual/sd) {nrms}");
        // The range rate's line of sight turns with the position, |v_s - v| / rho, up to
        // 2e-4 (m/s)/m for a low satellite: neglected in its Jacobian.
        assert!(
            worst_h < if kind == 0 { 1e-4 } else { 3e-4 },
            "Jacobian off by {worst_h}"
        );
    }
}

/// Cycle slips that the receiver does not flag, a slip an hour per satellite... times
/// sixty: each within a differenced span is found by the inertial prediction (its
/// difference refused, recorded as rejected), hardly any other difference is refused,
/// and the trajectory is as good as without them. On the MEMS IMU, whose prediction
/// over a span is the worst of the three.
#[test]
fn unflagged_cycle_slips_are_found_by_the_inertial_prediction() {
    let nav = nav();
    let grade = Grade::mems();
    let sim = flight(900.0, 3, &grade);
    let cfg = config(&grade, &sim);
    let (from, t_end) = (TIME0 + 150.0, sim.truth.last().unwrap().time);
    let systems = [Constellation::Gps];
    let run = |r: &RawSimulation| {
        let ranges = prepare(&r.obs, &nav, &systems);
        let out = process_forward(
            &layout(&grade, Coupling::Carrier),
            &cfg,
            &sim.imu,
            &single_points(r, &nav, 0.92),
            aiding(&nav, &ranges, &systems, Coupling::Carrier),
        )
        .unwrap();
        let s = score(&out.filter.epochs, &sim.truth, from);
        (s.rms(&[0, 1], from, t_end), out.filter.innovations)
    };
    let clean = raw_with(&sim, &nav, Vec::new(), 0.0);
    let slipped = raw_with(&sim, &nav, Vec::new(), 60.0);
    assert!(
        clean.slips.is_empty() && slipped.slips.len() > 50,
        "{} slips",
        slipped.slips.len()
    );
    let (h_clean, _) = run(&clean);
    let (h_slipped, inn) = run(&slipped);
    let carrier: Vec<_> = inn
        .records
        .iter()
        .filter(|r| inn.name(r) == "gnss_carrier_delta")
        .collect();
    // The spans at 5 Hz: epochs 6 g to 6 g + 5; a slip at epoch k happened since k - 1.
    let times: Vec<f64> = slipped.obs.epochs.iter().map(|e| e.time.sow).collect();
    let (mut inside, mut found) = (0, 0);
    let mut slipped_at = std::collections::HashSet::new();
    for &(k, sys, prn, _) in &slipped.slips {
        let hi = k / 6 * 6 + 5;
        if k % 6 == 0 || hi >= times.len() {
            continue;
        }
        let l = ranging::label(sys, prn);
        slipped_at.insert((hi, l));
        let Some(r) = carrier.iter().find(|r| r.time == times[hi] && r.label == l) else {
            continue;
        };
        inside += 1;
        found += usize::from(!r.accepted);
    }
    let refused = carrier.iter().filter(|r| !r.accepted).count();
    let false_alarms = carrier
        .iter()
        .filter(|r| !r.accepted)
        .filter(|r| {
            let hi = times.partition_point(|t| *t < r.time);
            !slipped_at.contains(&(hi, r.label))
        })
        .count();
    println!(
        "{} slips, {inside} within a differenced span, {found} found; {refused} of {} differences refused, \
         {false_alarms} without a slip; horizontal {h_slipped:.3} m (without slips {h_clean:.3} m)",
        slipped.slips.len(),
        carrier.len()
    );
    assert!(inside > 30 && found == inside, "{found} of {inside} slips found");
    assert!(
        false_alarms * 200 < carrier.len(),
        "{false_alarms} refused without a slip"
    );
    assert!(
        h_slipped < 1.1 * h_clean,
        "horizontal {h_slipped} m with slips, {h_clean} m without"
    );
}

/// What a GPS + GLONASS run measured: horizontal RMS (m), velocity RMS (m/s),
/// rms(err/sd) of the position and the velocity, GLONASS pseudoranges used and rejected,
/// and the fewest GLONASS satellites an epoch.
struct GlonassRun {
    h: f64,
    v: f64,
    nrms: [f64; 2],
    used: usize,
    rejected: usize,
    fewest: usize,
}

/// The tactical flight of the GLONASS tests tightly coupled (code and Doppler) on `raw`'s
/// satellites of `systems`, their broadcast errors states of the correlation time
/// `broadcast` (s) or white.
fn glonass_run(
    sim: &sim::Simulation,
    nav: &NavFile,
    raw: &RawSimulation,
    systems: &[Constellation],
    broadcast: Option<f64>,
) -> GlonassRun {
    let grade = Grade::tactical();
    let cfg = config(&grade, sim);
    let (from, t_end) = (TIME0 + 150.0, sim.truth.last().unwrap().time);
    // GPS single points align and start the passes, as in the product.
    let spp = single_points(raw, nav, 1.0);
    let ranges = prepare(&raw.obs, nav, systems);
    let seen: Vec<usize> = ranges
        .iter()
        .map(|e| {
            e.satellites
                .iter()
                .filter(|s| s.system == Constellation::Glonass)
                .count()
        })
        .collect();
    let mut blocks: Vec<Box<dyn gnssins_core::blocks::ErrorBlock>> = vec![
        Box::new(AccelBias(gm(&grade.accel))),
        Box::new(GyroDrift(gm(&grade.gyro))),
        Box::new(clock()),
    ];
    if systems.len() > 1 {
        blocks.push(Box::new(ranging::SystemOffsets::new(1, 1e-4, 30.0)));
    }
    let arcs = broadcast.map(|t| {
        (
            t,
            ranging::BroadcastArcs::of(&ranges, systems, ranging::BROADCAST_SLOTS),
        )
    });
    let mut aid = aiding(nav, &ranges, systems, Coupling::Tight);
    if let Some((t, arcs)) = &arcs {
        aid.ranges.settings.broadcast_arcs = Some(arcs);
        // Every GLONASS satellite's stretch has a state: no more overlap than there are.
        assert!(arcs.arcs.iter().all(|a| a.slot.is_some()), "{} states", arcs.slots);
        println!("{} stretches in {} states", arcs.arcs.len(), arcs.slots);
        for b in arcs.blocks(*t) {
            blocks.push(Box::new(b));
        }
    }
    let layout = StateLayout::new(blocks).unwrap();
    let out = process_forward(&layout, &cfg, &sim.imu, &spp, aid).unwrap();
    let inn = &out.filter.innovations;
    // Rows of GLONASS pseudoranges (labels 'R' * 256 + slot), used and rejected.
    let pr = inn.names.iter().position(|n| *n == "gnss_pseudorange").unwrap() as u16;
    let glonass = |accepted: bool| {
        inn.records
            .iter()
            .filter(|r| r.source == pr && r.accepted == accepted && r.label / 256 == u32::from(b'R'))
            .count()
    };
    let s = score(&out.filter.epochs, &sim.truth, from);
    let r = GlonassRun {
        h: s.rms(&[0, 1], from, t_end),
        v: s.rms(&[3, 4, 5], from, t_end),
        nrms: [[0, 1, 2], [3, 4, 5]].map(|g| s.nrms(&g)),
        used: glonass(true),
        rejected: glonass(false),
        fewest: *seen.iter().min().unwrap(),
    };
    println!(
        "{} systems{}: {}..{} GLONASS satellites an epoch, their pseudoranges used {} / rejected {}; \
         horizontal {:.3} m, velocity {:.4} m/s, rms(err/sd) {:.2} / {:.2}",
        systems.len(),
        broadcast.map_or(String::new(), |t| format!(", broadcast errors as states ({t} s)")),
        r.fewest,
        seen.iter().max().unwrap(),
        r.used,
        r.rejected,
        r.h,
        r.v,
        r.nrms[0],
        r.nrms[1]
    );
    r
}

/// GLONASS beside GPS, tightly coupled (code and Doppler, tactical IMU, open sky): the
/// satellites' own FDMA carriers in the Dopplers, the offset of GLONASS's time as a state
/// of its own; against GPS alone on the same flight.
#[test]
fn glonass_satellites_aid_the_filter_beside_gps() {
    let nav = nav_with_glonass();
    let sim = flight(600.0, 5, &Grade::tactical());
    let both = [Constellation::Gps, Constellation::Glonass];
    let raw = raw_of(&sim, &nav, &both, Vec::new(), 0.0, 11);
    // The header carries every slot's channel (RINEX 3.04's GLONASS SLOT / FRQ #).
    assert_eq!(raw.obs.glonass_channels.len(), 24);
    let gps = glonass_run(&sim, &nav, &raw, &[Constellation::Gps], None);
    let r = glonass_run(&sim, &nav, &raw, &both, None);
    assert_eq!(gps.used, 0);
    assert!(r.fewest >= 4, "{} GLONASS satellites", r.fewest);
    assert!(
        r.used > 0 && r.rejected * 100 <= r.used,
        "{} used, {} rejected",
        r.used,
        r.rejected
    );
    assert!(
        r.h < gps.h && r.v < gps.v,
        "GPS + GLONASS {} m, {} m/s; GPS {} m, {} m/s",
        r.h,
        r.v,
        gps.h,
        gps.v
    );
    for x in r.nrms {
        assert!((0.8..1.3).contains(&x), "rms(err/sd) {:?}", r.nrms);
    }
}

/// GLONASS's broadcast orbit and clock errors in the observations (5 m per satellite,
/// slow as an orbit's error): white in the filter they average away over the epochs as
/// they do not; as a state per satellite the sigmas stay honest.
#[test]
fn glonass_broadcast_errors_as_states_keep_the_sigmas_honest() {
    let nav = nav_with_glonass();
    let sim = flight(600.0, 5, &Grade::tactical());
    let both = [Constellation::Gps, Constellation::Glonass];
    let gps = glonass_run(
        &sim,
        &nav,
        &raw_of(&sim, &nav, &[Constellation::Gps], Vec::new(), 0.0, 11),
        &[Constellation::Gps],
        None,
    );
    // Three draws of the satellites' errors (GLONASS's orbital period, 11 h 15 min).
    for orbit_seed in [21, 22, 23] {
        let mut rc = raw_config(&nav, &both, Vec::new(), 0.0, 11);
        rc.ephemeris_error = Some(gnssins_core::sim::raw::EphemerisError {
            period_s: 40544.0,
            seed: orbit_seed,
        });
        let raw = simulate_raw(&sim.gnss_truth, &nav, &rc).unwrap();
        let white = glonass_run(&sim, &nav, &raw, &both, None);
        let states = glonass_run(&sim, &nav, &raw, &both, Some(3600.0));
        // Measured (draws 21, 22, 23): white 0.151 / 0.490 / 0.222 m, rms(err/sd) 2.24 /
        // 4.21 / 1.50; as states (one hour) 0.111 / 0.111 / 0.109 m, 1.07 / 1.05 / 1.04
        // (1800 s and 14400 s within 0.003 m and 0.03); GPS alone 0.132 m, 1.05.
        assert!(white.nrms[0] > 1.3, "white: rms(err/sd) {:?}", white.nrms);
        for x in states.nrms {
            assert!((0.8..1.3).contains(&x), "as states: rms(err/sd) {:?}", states.nrms);
        }
        assert!(
            states.h < white.h && states.h < gps.h,
            "as states {} m, white {} m, GPS alone {} m",
            states.h,
            white.h,
            gps.h
        );
        assert!(states.rejected * 100 <= states.used);
    }
}
