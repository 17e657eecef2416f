//! Thin PyO3 glue over `gnssins-core`: numpy arrays in, numpy arrays out, the core's
//! typed errors mapped once to `gnssins._core.InputError`. The GIL is released during
//! the long numerical work. Imported in Python as `gnssins._core`.
#![deny(missing_docs)]

use gnssins_core::alignment::{AlignmentSensor, StaticDetector};
use gnssins_core::attitude::{euler_from_quat, quat_from_euler};
use gnssins_core::blocks::{AccelBias, AccelScale, ErrorBlock, GaussMarkov, GyroDrift, GyroScale, LeverArm};
use gnssins_core::error_model::{CoreNoise, StateLayout};
use gnssins_core::filter::{Epoch, FilterConfig};
use gnssins_core::filter::{Progress, SolutionSink, SplitSolution};
use gnssins_core::geometry;
use gnssins_core::imu::{samples_from_rows, samples_view, IMU_ROW_LEN};
use gnssins_core::measurements::baro::{self, BaroBias, BaroHeight};
use gnssins_core::measurements::nhc::NhcConfig;
use gnssins_core::measurements::ranging;
use gnssins_core::measurements::{GnssPosition, GnssVelocity, Heading};
use gnssins_core::mechanization::{mechanize as core_mechanize, Direction, NavState};
use gnssins_core::motion::MotionSettings;
use gnssins_core::pipeline::{
    process_forward_with, process_smoothed, Aiding, AttitudeInit, KnownPosition, ProcessConfig, ProcessOutput,
};
use gnssins_core::smoother::SmootherSettings;
use products::BinaryProducts;
use std::borrow::Cow;
use std::path::PathBuf;

mod npz;
mod products;
mod raw;
mod text;
use gnssins_core::sim::{self, GnssConfig, ImuGrid, SensorErrors, Site, SurveyProfileConfig, TriadErrors, Vehicle};
use gnssins_core::{earth, CoreError};
use nalgebra::Vector3;
use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyReadwriteArray2, PyUntypedArrayMethods,
};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::PyDict;

create_exception!(_core, GnssinsError, PyException, "Base class of every gnssins error.");
create_exception!(
    _core,
    InputError,
    GnssinsError,
    "Invalid input: bad array, parameter or file content."
);
create_exception!(
    _core,
    InternalError,
    GnssinsError,
    "A fault of gnssins itself (a panic in a thread of the core), not of the input."
);
create_exception!(
    _core,
    TableError,
    InputError,
    "A numeric text table that cannot be read; args (line, message), line 0 for the whole file."
);

/// Columns of a navigation-state row: time, lat, lon (rad), height (m), v_n (m/s),
/// roll, pitch, heading (rad).
const STATE_ROW_LEN: usize = 10;
/// Columns of a GNSS position row: time, lat, lon (rad), height (m), sd north, east, up
/// (m), covariance north-east, east-down, down-north (m^2).
const GNSS_ROW_LEN: usize = 10;

fn input_error(e: CoreError) -> PyErr {
    match e {
        CoreError::Internal(_) => InternalError::new_err(e.to_string()),
        e => InputError::new_err(e.to_string()),
    }
}

fn to_array2(py: Python<'_>, data: Vec<f64>, cols: usize) -> PyResult<Bound<'_, PyArray2<f64>>> {
    let rows = data.len() / cols;
    let a = Array2::from_shape_vec((rows, cols), data).map_err(|e| InputError::new_err(e.to_string()))?;
    Ok(a.into_pyarray(py))
}

/// The samples of an (n, 7) array: a view when the array is C-contiguous (no copy of a
/// large record), else a checked copy.
fn imu_samples<'a>(imu: &'a PyReadonlyArray2<'_, f64>) -> PyResult<Cow<'a, [gnssins_core::imu::ImuSample]>> {
    let shape = imu.shape();
    if shape[1] != IMU_ROW_LEN {
        return Err(InputError::new_err(format!(
            "imu: expected an array of shape (n, {IMU_ROW_LEN}), got ({}, {})",
            shape[0], shape[1]
        )));
    }
    match imu.as_slice() {
        Ok(flat) => samples_view(flat).map(Cow::Borrowed).map_err(input_error),
        Err(_) => {
            let owned = imu.as_array().iter().copied().collect::<Vec<f64>>();
            samples_from_rows(&owned).map(Cow::Owned).map_err(input_error)
        }
    }
}

fn state_from_row(row: &[f64]) -> PyResult<NavState> {
    if row.len() != STATE_ROW_LEN || row.iter().any(|x| !x.is_finite()) {
        return Err(InputError::new_err(
            "initial state: expected 10 finite values (time, lat, lon, height, vn, ve, vd, roll, pitch, heading)",
        ));
    }
    Ok(NavState {
        time: row[0],
        lat: row[1],
        lon: row[2],
        height: row[3],
        v_n: Vector3::new(row[4], row[5], row[6]),
        q_nb: quat_from_euler(&Vector3::new(row[7], row[8], row[9])),
    })
}

fn push_state(out: &mut Vec<f64>, s: &NavState) {
    let e = euler_from_quat(&s.q_nb);
    out.extend_from_slice(&[s.time, s.lat, s.lon, s.height, s.v_n.x, s.v_n.y, s.v_n.z, e.x, e.y, e.z]);
}

/// Strapdown navigation over an IMU record (KF-GINS column order, increments in rad and
/// m/s), from `initial` = (time, lat, lon, height, vn, ve, vd, roll, pitch, heading) in
/// SI units at the first epoch (or the last with `backward=True`). Returns an (n, 10)
/// array of states in time order, in the same layout.
#[pyfunction]
#[pyo3(signature = (imu, initial, backward = false))]
fn mechanize<'py>(
    py: Python<'py>,
    imu: PyReadonlyArray2<'py, f64>,
    initial: PyReadonlyArray1<'py, f64>,
    backward: bool,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let samples = imu_samples(&imu)?;
    let start = state_from_row(&initial.as_array().to_vec())?;
    let direction = if backward {
        Direction::Backward
    } else {
        Direction::Forward
    };
    let flat = py
        .detach(|| {
            let mut states = Vec::new();
            core_mechanize(&samples, &start, direction, &mut states)?;
            let mut flat = Vec::with_capacity(states.len() * STATE_ROW_LEN);
            for s in &states {
                push_state(&mut flat, s);
            }
            Ok::<_, CoreError>(flat)
        })
        .map_err(input_error)?;
    to_array2(py, flat, STATE_ROW_LEN)
}

/// Parameters of `simulate`, SI units; the Python layer converts user units.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct SimArgs {
    /// "helicopter", "fixed-wing", "car", "pedestrian" or "multicopter".
    vehicle: String,
    /// A car's slip and suspension pitch per acceleration (rad per m/s^2).
    car: [f64; 2],
    duration_s: f64,
    rest_s: f64,
    speed_mps: f64,
    bank_rad: f64,
    survey_height_m: f64,
    line_s: f64,
    initial_heading_rad: f64,
    ground_roll_rad: f64,
    ground_pitch_rad: f64,
    lat_rad: f64,
    lon_rad: f64,
    height_m: f64,
    time0_s: f64,
    imu_rate_hz: f64,
    imu_time_offset_s: f64,
    window_start_s: f64,
    window_end_s: f64,
    gnss_rate_hz: f64,
    gnss_sigma_horizontal_m: f64,
    gnss_sigma_vertical_m: f64,
    lever_arm_b_m: [f64; 3],
    outages_s: Vec<(f64, f64)>,
    outlier_fraction: f64,
    outlier_min_m: f64,
    outlier_max_m: f64,
    gyro: [f64; 5],
    accel: [f64; 5],
    seed: u64,
    /// GPS times (s) of events (camera exposures) at which the exact truth is returned.
    event_times_s: Vec<f64>,
    /// Raw observations of the antenna to simulate as well, if given.
    #[pyo3(default)]
    raw: Option<raw::RawSimArgs>,
}

fn triad(p: [f64; 5]) -> TriadErrors {
    TriadErrors {
        bias_sd: p[0],
        gm_beta: p[1],
        gm_sigma2: p[2],
        random_walk: p[3],
        scale_sd: p[4],
    }
}

/// Simulates a helicopter survey flight. `config` is a mapping with the fields of the
/// Python `gnssins.sim.SimConfig.to_core()` (SI units); `gyro` and `accel` are
/// `[bias_sd, gm_beta, gm_sigma2, random_walk, scale_sd]`. Returns a dict of arrays:
/// `imu`, `imu_exact` (n, 7); `truth` (n, 10); `gyro_drift`, `accel_bias` (n, 3);
/// `gnss` (m, 11): time, lat, lon, height, error n/e/u, outlier flag, true antenna
/// lat, lon, height; `events` (e, 10): the truth at `event_times_s` inside the record;
/// `lines` (k, 2); `gyro_bias`, `accel_bias_turn_on`, `gyro_scale`,
/// `accel_scale` (3,).
#[pyfunction]
fn simulate<'py>(py: Python<'py>, config: SimArgs) -> PyResult<Bound<'py, PyDict>> {
    let c = config;
    let cfg = sim::SimulationConfig {
        profile: SurveyProfileConfig {
            vehicle: match c.vehicle.as_str() {
                "helicopter" => Vehicle::Helicopter,
                "car" => Vehicle::Car {
                    slip_rad_per_mps2: c.car[0],
                    pitch_rad_per_mps2: c.car[1],
                },
                "pedestrian" => Vehicle::Pedestrian,
                "multicopter" => Vehicle::Multicopter,
                "fixed-wing" => Vehicle::FixedWing,
                other => return Err(InputError::new_err(format!("unknown vehicle {other:?}"))),
            },
            duration_s: c.duration_s,
            rest_s: c.rest_s,
            speed_mps: c.speed_mps,
            bank_rad: c.bank_rad,
            survey_height_m: c.survey_height_m,
            line_s: c.line_s,
            initial_heading_rad: c.initial_heading_rad,
            ground_roll_rad: c.ground_roll_rad,
            ground_pitch_rad: c.ground_pitch_rad,
        },
        site: Site {
            lat: c.lat_rad,
            lon: c.lon_rad,
            height: c.height_m,
        },
        grid: ImuGrid {
            time0: c.time0_s,
            rate_hz: c.imu_rate_hz,
            offset_s: c.imu_time_offset_s,
            window: (c.window_start_s, c.window_end_s),
        },
        gnss_rate_hz: c.gnss_rate_hz,
        gnss: GnssConfig {
            sigma_horizontal_m: c.gnss_sigma_horizontal_m,
            sigma_vertical_m: c.gnss_sigma_vertical_m,
            lever_arm_b: Vector3::from(c.lever_arm_b_m),
            outages: c.outages_s,
            outlier_fraction: c.outlier_fraction,
            outlier_range_m: (c.outlier_min_m, c.outlier_max_m),
        },
        errors: SensorErrors {
            gyro: triad(c.gyro),
            accel: triad(c.accel),
        },
        seed: c.seed,
        event_times: c.event_times_s,
    };
    let s = py.detach(|| sim::simulate(&cfg)).map_err(input_error)?;
    let d = PyDict::new(py);
    let rows = |v: &[gnssins_core::imu::ImuSample]| v.iter().flat_map(|x| x.to_row()).collect::<Vec<f64>>();
    d.set_item("imu", to_array2(py, rows(&s.imu), IMU_ROW_LEN)?)?;
    d.set_item("imu_exact", to_array2(py, rows(&s.exact_imu), IMU_ROW_LEN)?)?;
    let states = |v: &[sim::TruthState]| {
        v.iter()
            .flat_map(|t| {
                [
                    t.time, t.lat, t.lon, t.height, t.v_n.x, t.v_n.y, t.v_n.z, t.euler.x, t.euler.y, t.euler.z,
                ]
            })
            .collect::<Vec<f64>>()
    };
    d.set_item("truth", to_array2(py, states(&s.truth), STATE_ROW_LEN)?)?;
    d.set_item("events", to_array2(py, states(&s.event_truth), STATE_ROW_LEN)?)?;
    let vec3s = |v: &[Vector3<f64>]| v.iter().flat_map(|x| [x.x, x.y, x.z]).collect::<Vec<f64>>();
    d.set_item(
        "gyro_drift",
        to_array2(py, vec3s(&s.sensor_truth.gyro_drift_series), 3)?,
    )?;
    d.set_item(
        "accel_bias",
        to_array2(py, vec3s(&s.sensor_truth.accel_bias_series), 3)?,
    )?;
    let gnss: Vec<f64> = s
        .gnss
        .iter()
        .flat_map(|g| {
            [
                g.time,
                g.lat,
                g.lon,
                g.height,
                g.error_neu.x,
                g.error_neu.y,
                g.error_neu.z,
                if g.outlier { 1.0 } else { 0.0 },
                g.truth.0,
                g.truth.1,
                g.truth.2,
            ]
        })
        .collect();
    d.set_item("gnss", to_array2(py, gnss, 11)?)?;
    let t0 = c.time0_s;
    let lines: Vec<f64> = s.profile.lines.iter().flat_map(|(a, b)| [t0 + a, t0 + b]).collect();
    d.set_item("lines", to_array2(py, lines, 2)?)?;
    if let Some(r) = &c.raw {
        let out = py.detach(|| raw::simulate(&s.gnss_truth, c.lever_arm_b_m, c.seed, r))?;
        d.set_item("raw_rinex", out.rinex)?;
        d.set_item("raw_clock", to_array2(py, out.clock, 2)?)?;
        d.set_item("raw_errors", to_array2(py, out.errors, raw::ERROR_COLUMNS)?)?;
        if let Some((text, xyz)) = py.detach(|| raw::simulate_base(&s.gnss_truth, c.lever_arm_b_m, c.seed, r))? {
            d.set_item("raw_base_rinex", text)?;
            d.set_item("raw_base_xyz", xyz.to_vec())?;
        }
    }
    let st = &s.sensor_truth;
    for (name, v) in [
        ("gyro_bias", st.gyro_bias_b),
        ("accel_bias_turn_on", st.accel_bias_b),
        ("gyro_scale", st.gyro_scale),
        ("accel_scale", st.accel_scale),
    ] {
        d.set_item(name, PyArray1::from_slice(py, v.as_slice()))?;
    }
    Ok(d)
}

/// Non-holonomic constraints of `run_filter` by name (SI units).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct NhcArgs {
    /// Lateral and vertical body velocity sd (m/s).
    lateral_sd_mps: f64,
    vertical_sd_mps: f64,
    /// Interval of the constraint updates (s).
    interval_s: f64,
    /// Slowest speed at which the constraints apply (m/s).
    min_speed_mps: f64,
    /// The constrained point from the IMU centre, body axes (m).
    point_b_m: [f64; 3],
    /// Lateral and vertical angle sd (rad).
    lateral_angle_sd_rad: f64,
    vertical_angle_sd_rad: f64,
    /// Slip and suspension pitch per acceleration (rad per m/s^2).
    slip_rad_per_mps2: f64,
    pitch_rad_per_mps2: f64,
}

/// Static detector thresholds of `run_filter` by name (SI units).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct DetectorArgs {
    window_s: f64,
    accel_sd_mps2: f64,
    gyro_sd_radps: f64,
    gravity_tolerance_mps2: f64,
    gnss_speed_mps: f64,
    min_duration_s: f64,
    margin_s: f64,
}

/// In-motion alignment settings of `run_filter` by name (SI units).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct MotionArgs {
    min_speed_mps: f64,
    window_s: f64,
    max_course_change_rad: f64,
    heading_sd_rad: f64,
}

/// Filter settings of `run_filter`, SI units; the Python layer converts user units.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct FilterArgs {
    states: Vec<String>,
    accel_bias: [f64; 3],
    gyro_drift: [f64; 3],
    accel_scale: [f64; 3],
    gyro_scale: [f64; 3],
    /// Prior sigma of the antenna lever arm (m) for the lever-arm block.
    lever_arm_sd_m: f64,
    /// Per body axis x, y, z.
    velocity_random_walk: [f64; 3],
    /// Per body axis x, y, z.
    angle_random_walk: [f64; 3],
    lever_arm_b_m: [f64; 3],
    covariance_interval_s: f64,
    innovation_gate: f64,
    max_rejected_run: usize,
    zupt_sd_mps: f64,
    zupt_interval_s: f64,
    zaru: bool,
    zaru_sd_radps: f64,
    static_intervals: Vec<(f64, f64)>,
    /// Non-holonomic constraints, or None.
    nhc: Option<NhcArgs>,
    detect_static: bool,
    detector: DetectorArgs,
    /// Static detection in GNSS gaps by the IMU alone.
    detector_imu_alone_in_gnss_gaps: bool,
    alignment: String,
    /// The in-motion alignment.
    motion: MotionArgs,
    max_gyrocompass_sd_rad: f64,
    attitude_rad: [f64; 3],
    attitude_sd_rad: [f64; 3],
    decimation: usize,
    smooth: bool,
    /// Forward and reverse pass at once on two threads.
    concurrent: bool,
    /// Bytes of stored pass states kept in memory (the rest in a temporary file).
    store_memory_bytes: usize,
    /// The barometer's settings when there are barometric heights, else None.
    baro: Option<BaroArgs>,
    /// A known antenna position at the first IMU epoch, or None.
    start_position: Option<KnownArgs>,
    /// ... and at the last, or None.
    end_position: Option<KnownArgs>,
}

/// A known antenna position (a control point) of `run_filter`.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct KnownArgs {
    lat_rad: f64,
    lon_rad: f64,
    height_m: f64,
    sd_neu_m: [f64; 3],
}

impl KnownArgs {
    fn core(&self) -> KnownPosition {
        KnownPosition {
            lat: self.lat_rad,
            lon: self.lon_rad,
            height: self.height_m,
            sd_neu: Vector3::from(self.sd_neu_m),
        }
    }
}

/// Settings of the barometric height updates.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct BaroArgs {
    /// Least time between two updates (s).
    interval_s: f64,
    /// The bias block's Gauss-Markov model: beta (1/s), sigma^2 (m^2), turn-on sd (m).
    bias: [f64; 3],
}

fn gauss_markov(p: [f64; 3]) -> GaussMarkov {
    GaussMarkov {
        beta: p[0],
        sigma2: p[1],
        turn_on_sd: p[2],
    }
}

fn layout_from(a: &FilterArgs, ranges: Option<&mut raw::Loaded>) -> PyResult<StateLayout> {
    let mut blocks: Vec<Box<dyn ErrorBlock>> = Vec::new();
    for name in &a.states {
        match name.as_str() {
            "accel_bias" => blocks.push(Box::new(AccelBias(gauss_markov(a.accel_bias)))),
            "gyro_drift" => blocks.push(Box::new(GyroDrift(gauss_markov(a.gyro_drift)))),
            "accel_scale" => blocks.push(Box::new(AccelScale(gauss_markov(a.accel_scale)))),
            "gyro_scale" => blocks.push(Box::new(GyroScale(gauss_markov(a.gyro_scale)))),
            "lever_arm" => blocks.push(Box::new(LeverArm::with_sd(a.lever_arm_sd_m))),
            other => {
                return Err(InputError::new_err(format!(
                    "states: unknown block {other:?} (accel_bias, gyro_drift, accel_scale, gyro_scale, lever_arm)"
                )))
            }
        }
    }
    if let Some(b) = &a.baro {
        blocks.push(Box::new(BaroBias(gauss_markov(b.bias))));
    }
    if let Some(r) = ranges {
        blocks.extend(r.blocks());
        // The satellites' broadcast errors take what room is left.
        let dim: usize = gnssins_core::error_model::CORE_DIM + blocks.iter().map(|b| b.dim()).sum::<usize>();
        let extra: usize = blocks
            .iter()
            .filter(|b| matches!(b.kind(), gnssins_core::error_model::BlockKind::Aiding(_)))
            .map(|b| b.dim())
            .sum();
        let room = (gnssins_core::filter::MAX_STATES.saturating_sub(dim))
            .min(gnssins_core::blocks::MAX_EXTRA.saturating_sub(extra));
        blocks.extend(r.broadcast_blocks(room));
    }
    StateLayout::new(blocks).map_err(input_error)
}

fn rows_of(a: &PyReadonlyArray2<'_, f64>, cols: usize, name: &str) -> PyResult<Vec<f64>> {
    let shape = a.shape();
    if shape[1] != cols {
        return Err(InputError::new_err(format!(
            "{name}: expected an array of shape (n, {cols}), got ({}, {})",
            shape[0], shape[1]
        )));
    }
    Ok(a.as_array().iter().copied().collect())
}

/// Runs the Kalman filter: forward, and with `config["smooth"]` also reverse and smoothed.
/// `imu` (n, 7) as for `mechanize`; `gnss` (m, 10): time, lat, lon (rad), height (m), sd
/// north, east, up (m), covariance north-east, east-down, down-north (m^2); `gnss_velocity` (k, 7): time, vn, ve, vd (m/s), sd (m/s), or
/// None; `heading` (j, 3): time, body heading (rad), sd (rad), or None; `config` a mapping with the fields of `gnssins.config.ProcessConfig.to_core()`.
/// With `sbet` / `smrmsg` the final solution is written to those files at every IMU
/// epoch / every `smrmsg_interval_s` (removed again if the run fails). `progress`, if
/// given, is called as `progress(pass, done, total)` ("forward" / "reverse", IMU epochs):
/// every 1 % of each pass when the passes run one after the other, every 20 ms or so for
/// both when they run at once (`config["concurrent"]`); an exception it raises stops the
/// run and is raised. Returns a dict of arrays at the decimated output epochs (see the
/// stub) and `spilled_bytes`, the most bytes of pass states the smoother's temporary
/// file held.
#[pyfunction]
#[pyo3(signature = (imu, gnss, gnss_velocity, config, sbet = None, smrmsg = None, smrmsg_interval_s = 1.0, progress = None, heading = None, baro = None, scanners = Vec::new(), events = Vec::new(), ranges = None))]
#[allow(clippy::too_many_arguments)]
fn run_filter<'py>(
    py: Python<'py>,
    imu: PyReadonlyArray2<'py, f64>,
    gnss: PyReadonlyArray2<'py, f64>,
    gnss_velocity: Option<PyReadonlyArray2<'py, f64>>,
    config: FilterArgs,
    sbet: Option<PathBuf>,
    smrmsg: Option<PathBuf>,
    smrmsg_interval_s: f64,
    progress: Option<Py<PyAny>>,
    heading: Option<PyReadonlyArray2<'py, f64>>,
    baro: Option<PyReadonlyArray2<'py, f64>>,
    scanners: Vec<(PathBuf, PathBuf, [f64; 3], [f64; 3])>,
    events: Vec<f64>,
    ranges: Option<raw::RangeArgs>,
) -> PyResult<Bound<'py, PyDict>> {
    if (!scanners.is_empty() || !events.is_empty()) && (sbet.is_none() || smrmsg.is_none()) {
        return Err(InputError::new_err(
            "scanners, events: kept with the SBET and smrmsg only",
        ));
    }
    let scanner_files: Vec<products::Scanner> = scanners
        .into_iter()
        .map(|(sbet, smrmsg, lever, boresight)| products::Scanner {
            sbet,
            smrmsg,
            mount: gnssins_core::sensor::Mount::new(Vector3::from(lever), Vector3::from(boresight)),
        })
        .collect();
    let samples = imu_samples(&imu)?;
    let g = rows_of(&gnss, GNSS_ROW_LEN, "gnss")?;
    let gnss_epochs: Vec<GnssPosition> = g
        .chunks_exact(GNSS_ROW_LEN)
        .map(|r| GnssPosition {
            time: r[0],
            lat: r[1],
            lon: r[2],
            height: r[3],
            sd_neu: Vector3::new(r[4], r[5], r[6]),
            cov_ne_ed_dn: Vector3::new(r[7], r[8], r[9]),
        })
        .collect();
    let vel: Vec<GnssVelocity> = match &gnss_velocity {
        Some(v) => rows_of(v, 7, "gnss_velocity")?
            .chunks_exact(7)
            .map(|r| GnssVelocity {
                time: r[0],
                v_n: Vector3::new(r[1], r[2], r[3]),
                sd_ned: Vector3::new(r[4], r[5], r[6]),
            })
            .collect(),
        None => Vec::new(),
    };
    let headings: Vec<Heading> = match &heading {
        Some(h) => rows_of(h, 3, "heading")?
            .chunks_exact(3)
            .map(|r| Heading {
                time: r[0],
                heading: r[1],
                sd: r[2],
            })
            .collect(),
        None => Vec::new(),
    };
    let baro_epochs: Vec<BaroHeight> = match &baro {
        Some(b) => rows_of(b, 3, "baro")?
            .chunks_exact(3)
            .map(|r| BaroHeight {
                time: r[0],
                height: r[1],
                sd: r[2],
            })
            .collect(),
        None => Vec::new(),
    };
    if baro_epochs.is_empty() != config.baro.is_none() {
        return Err(InputError::new_err(
            "baro: heights and the barometer's settings go together (both or neither)",
        ));
    }
    let baro_interval_s = config.baro.as_ref().map_or(0.0, |b| b.interval_s);
    let mut loaded = ranges.as_ref().map(|r| py.detach(|| raw::load(r))).transpose()?;
    let layout = layout_from(&config, loaded.as_mut())?;
    let c = &config;
    let d = &c.detector;
    let sensor = AlignmentSensor {
        accel_bias_sd: c.accel_bias[2].hypot(c.accel_bias[1].sqrt()),
        gyro_drift_sd: c.gyro_drift[2].hypot(c.gyro_drift[1].sqrt()),
        // One value for the alignment's accuracy prediction: the noisiest axis.
        velocity_random_walk: c.velocity_random_walk.iter().copied().fold(0.0, f64::max),
        angle_random_walk: c.angle_random_walk.iter().copied().fold(0.0, f64::max),
    };
    let motion = MotionSettings {
        min_speed_mps: c.motion.min_speed_mps,
        window_s: c.motion.window_s,
        max_course_change_rad: c.motion.max_course_change_rad,
        heading_sd_rad: c.motion.heading_sd_rad,
    };
    let attitude = match c.alignment.as_str() {
        "static" => AttitudeInit::Static(sensor),
        "in_motion" => AttitudeInit::InMotion(sensor, motion),
        "auto" => AttitudeInit::Auto {
            sensor,
            motion,
            max_gyrocompass_sd: c.max_gyrocompass_sd_rad,
        },
        "given" => AttitudeInit::Given {
            euler: Vector3::from(c.attitude_rad),
            sd: Vector3::from(c.attitude_sd_rad),
        },
        other => {
            return Err(InputError::new_err(format!(
                "alignment: unknown mode {other:?} (auto, static, in_motion, given)"
            )))
        }
    };
    let cfg = ProcessConfig {
        filter: FilterConfig {
            noise: CoreNoise {
                velocity_random_walk: Vector3::from(c.velocity_random_walk),
                angle_random_walk: Vector3::from(c.angle_random_walk),
            },
            lever_arm_b: Vector3::from(c.lever_arm_b_m),
            covariance_interval_s: c.covariance_interval_s,
            gate: c.innovation_gate,
            max_rejected_run: c.max_rejected_run,
            zupt_sd_mps: c.zupt_sd_mps,
            zupt_interval_s: c.zupt_interval_s,
            zaru: c.zaru,
            zaru_sd_radps: c.zaru_sd_radps,
            static_intervals: c.static_intervals.clone(),
            nhc: c.nhc.as_ref().map(|n| NhcConfig {
                sd_mps: nalgebra::Vector2::new(n.lateral_sd_mps, n.vertical_sd_mps),
                angle_sd_rad: nalgebra::Vector2::new(n.lateral_angle_sd_rad, n.vertical_angle_sd_rad),
                interval_s: n.interval_s,
                min_speed_mps: n.min_speed_mps,
                point_b: Vector3::from(n.point_b_m),
                dynamics_rad_per_mps2: nalgebra::Vector2::new(n.slip_rad_per_mps2, n.pitch_rad_per_mps2),
            }),
            decimation: c.decimation,
        },
        detector: c.detect_static.then_some(StaticDetector {
            window_s: d.window_s,
            accel_sd_mps2: d.accel_sd_mps2,
            gyro_sd_radps: d.gyro_sd_radps,
            gravity_tolerance_mps2: d.gravity_tolerance_mps2,
            gnss_speed_mps: d.gnss_speed_mps,
            min_duration_s: d.min_duration_s,
            margin_s: d.margin_s,
            imu_alone_in_gnss_gaps: c.detector_imu_alone_in_gnss_gaps,
        }),
        attitude,
        smoother: SmootherSettings {
            concurrent: c.concurrent,
            memory_bytes: c.store_memory_bytes,
        },
        start_position: c.start_position.as_ref().map(KnownArgs::core),
        end_position: c.end_position.as_ref().map(KnownArgs::core),
    };
    let names = layout.state_names();
    let smooth = c.smooth;
    let mut reporter = progress.map(|cb| PyProgress { cb, error: None });
    let outcome = py.detach(|| -> Result<_, CoreError> {
        let mut products = match (&sbet, &smrmsg) {
            (None, None) => None,
            _ => Some(BinaryProducts::create(
                sbet.as_deref(),
                smrmsg.as_deref(),
                scanner_files,
                smrmsg_interval_s,
                samples.len(),
                |k| samples[k].time,
                &events,
            )?),
        };
        let prog = reporter.as_mut().map(|p| p as &mut dyn Progress);
        let aiding = Aiding {
            gnss_vel: &vel,
            heading: &headings,
            baro: baro::Input {
                epochs: &baro_epochs,
                interval_s: baro_interval_s,
            },
            ranges: loaded.as_ref().map_or_else(Default::default, |r| ranging::Input {
                epochs: &r.epochs,
                settings: ranging::Settings {
                    systems: &r.systems,
                    elevation_mask: r.elevation_mask,
                    klobuchar: r.klobuchar,
                    troposphere: true,
                    pseudorange_sd_m: r.sd.0,
                    range_rate_sd_mps: r.sd.1,
                    carrier_sd_m: r.carrier_sd_m,
                    range_rates: r.doppler,
                    weighting: r.weighting,
                    broadcast_arcs: r.broadcast_arcs.as_ref(),
                },
            }),
        };
        let result = if smooth {
            let sink = products.as_mut().map(|p| p as &mut dyn SplitSolution);
            process_smoothed(&layout, &cfg, &samples, &gnss_epochs, aiding, sink, prog)
                .map(|s| (s.forward, Some(s.reverse), Some((s.smoothed, s.spilled_bytes))))
        } else {
            // The forward solution is the second part of a split at the first epoch.
            products.as_mut().map(|p| p.split(0)).transpose().and_then(|mut parts| {
                let sink = parts.as_mut().map(|[_, upper]| &mut **upper as &mut dyn SolutionSink);
                let f = process_forward_with(&layout, &cfg, &samples, &gnss_epochs, aiding, sink, prog)?;
                for p in parts.iter_mut().flatten() {
                    p.finish()?;
                }
                Ok((f, None, None))
            })
        };
        if result.is_err() {
            if let Some(p) = products {
                p.remove();
            }
            return result.map(|r| (r, None));
        }
        let kept = products.filter(|_| !events.is_empty()).map(|p| p.event_records());
        result.map(|r| (r, kept))
    });
    // An exception of the progress callback (e.g. KeyboardInterrupt) is raised as it was.
    if let Some(e) = reporter.and_then(|r| r.error) {
        return Err(e);
    }
    let ((forward, reverse, smoothed), kept) = outcome.map_err(input_error)?;
    let n = forward.filter.n_states;
    // The solutions' columns side by side (their fresh pages are most of the time).
    let (fwd_c, rev_c, smo_c) = py.detach(|| {
        std::thread::scope(|scope| {
            let rev = reverse
                .as_ref()
                .map(|r| scope.spawn(|| EpochColumns::new(&r.filter.epochs, n)));
            let smo = smoothed.as_ref().map(|(s, _)| scope.spawn(|| EpochColumns::new(s, n)));
            let fwd = EpochColumns::new(&forward.filter.epochs, n);
            let join = |h: std::thread::ScopedJoinHandle<'_, EpochColumns>| {
                h.join().unwrap_or_else(|p| std::panic::resume_unwind(p))
            };
            (fwd, rev.map(join), smo.map(join))
        })
    });
    let dict = PyDict::new(py);
    dict.set_item("forward", pass_dict(py, &forward, fwd_c)?)?;
    if let (Some(r), Some(c)) = (&reverse, rev_c) {
        dict.set_item("reverse", pass_dict(py, r, c)?)?;
    } else {
        dict.set_item("reverse", py.None())?;
    }
    if let (Some((_, spilled)), Some(c)) = (&smoothed, smo_c) {
        dict.set_item("smoothed", c.into_dict(py)?)?;
        dict.set_item("spilled_bytes", spilled)?;
    } else {
        dict.set_item("smoothed", py.None())?;
        dict.set_item("spilled_bytes", 0)?;
    }
    dict.set_item("state_names", names)?;
    dict.set_item("notes", loaded.as_ref().map_or_else(Vec::new, |r| r.notes.clone()))?;
    if let (Some(r), Some(g)) = (&loaded, gnss_epochs.first()) {
        // The satellites' directions for the report's sky plot, from the first position.
        let sky: Vec<f64> = ranging::sky(&r.epochs, g.lat, g.lon, g.height)
            .into_iter()
            .flatten()
            .collect();
        dict.set_item("sky", to_array2(py, sky, 4)?)?;
    }
    if let Some(k) = kept {
        let sbet: Vec<f64> = k.sbet.iter().flatten().copied().collect();
        let msg: Vec<f64> = k.smrmsg.iter().flatten().copied().collect();
        dict.set_item("event_sbet", to_array2(py, sbet, gnssins_core::sbet::SBET_FIELDS)?)?;
        dict.set_item("event_smrmsg", to_array2(py, msg, gnssins_core::sbet::SMRMSG_FIELDS)?)?;
    }
    Ok(dict)
}

/// Calls a Python progress callback from the filter thread (taking the GIL each time).
struct PyProgress {
    cb: Py<PyAny>,
    error: Option<PyErr>,
}

impl Progress for PyProgress {
    fn advance(&mut self, direction: Direction, done: usize, total: usize) -> Result<(), CoreError> {
        let stage = match direction {
            Direction::Forward => "forward",
            Direction::Backward => "reverse",
        };
        Python::attach(|py| self.cb.call1(py, (stage, done, total)).map(|_| ())).map_err(|e| {
            self.error = Some(e);
            CoreError::Output("interrupted by the progress callback".into())
        })
    }
}

/// The columns of a list of output epochs, row-major: `state` (m, 10), `sd` (m, n),
/// `sd_euler` (m, 3), `correction` (m, 15): accelerometer bias, gyro drift, accelerometer
/// and gyro scale factors, lever-arm correction.
struct EpochColumns {
    state: Vec<f64>,
    sd: Vec<f64>,
    sd_euler: Vec<f64>,
    correction: Vec<f64>,
    n: usize,
}

impl EpochColumns {
    fn new(epochs: &[Epoch], n: usize) -> Self {
        let m = epochs.len();
        let mut c = Self {
            state: Vec::with_capacity(m * STATE_ROW_LEN),
            sd: Vec::with_capacity(m * n),
            sd_euler: Vec::with_capacity(m * 3),
            correction: Vec::with_capacity(m * CORRECTION_COLUMNS),
            n,
        };
        for e in epochs {
            push_state(&mut c.state, &e.state);
            c.sd.extend_from_slice(&e.sd[..n]);
            c.sd_euler.extend_from_slice(e.sd_euler.as_slice());
            let k = &e.correction;
            for v in [k.accel_bias, k.gyro_drift, k.accel_scale, k.gyro_scale, k.lever_arm] {
                c.correction.extend_from_slice(v.as_slice());
            }
        }
        c
    }

    /// The columns as NumPy arrays (moved, not copied) in a dict.
    fn into_dict(self, py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("state", to_array2(py, self.state, STATE_ROW_LEN)?)?;
        d.set_item("sd", to_array2(py, self.sd, self.n)?)?;
        d.set_item("sd_euler", to_array2(py, self.sd_euler, 3)?)?;
        d.set_item("correction", to_array2(py, self.correction, CORRECTION_COLUMNS)?)?;
        Ok(d)
    }
}

/// Columns of the correction table: five 3-vectors.
const CORRECTION_COLUMNS: usize = 15;

/// Names of the core's aiding sources: the kind numbers of the innovation table index it.
#[pyfunction]
fn measurement_names() -> Vec<&'static str> {
    gnssins_core::measurements::source_names()
}

/// Columns of the innovation table: time, kind (the source's index in
/// [`measurement_names`]), innovation (3), its sd (3), normalized, accepted, forced,
/// ln det S, label (a satellite's: its system letter's code times 256 plus its number; 0
/// for none), and the record's exact log-likelihood terms (`InnovationRecord::sequential`:
/// a normalized innovation and a log variance; those of each satellite given the epoch's
/// others before it). Every registered source has at most three components in a row (the
/// satellites' ranges one row per satellite); one of more would need the core's record in
/// full (`Innovations`), not this table.
const INNOVATION_COLUMNS: usize = 15;

/// A pass: its epochs' arrays plus innovations, static intervals, alignment.
fn pass_dict<'py>(py: Python<'py>, out: &ProcessOutput, columns: EpochColumns) -> PyResult<Bound<'py, PyDict>> {
    let f = &out.filter;
    let dict = columns.into_dict(py)?;
    let mut innov = Vec::with_capacity(f.innovations.len() * INNOVATION_COLUMNS);
    for r in &f.innovations.records {
        innov.push(r.time);
        innov.push(f64::from(r.source));
        for part in [f.innovations.innovation(r), f.innovations.innovation_sd(r)] {
            let mut three = [0.0; 3];
            for (t, v) in three.iter_mut().zip(part) {
                *t = *v;
            }
            innov.extend_from_slice(&three);
        }
        innov.push(r.normalized);
        innov.push(if r.accepted { 1.0 } else { 0.0 });
        innov.push(if r.forced { 1.0 } else { 0.0 });
        innov.push(r.log_det_s);
        innov.push(f64::from(r.label));
        innov.push(r.sequential.0);
        innov.push(r.sequential.1);
    }
    dict.set_item("innovations", to_array2(py, innov, INNOVATION_COLUMNS)?)?;
    let st: Vec<f64> = out.static_intervals.iter().flat_map(|(a, b)| [*a, *b]).collect();
    dict.set_item("static_intervals", to_array2(py, st, 2)?)?;
    let mut init = Vec::with_capacity(STATE_ROW_LEN);
    push_state(&mut init, &out.initial);
    dict.set_item("initial", PyArray1::from_vec(py, init))?;
    if let Some(c) = out.coarse {
        let cd = PyDict::new(py);
        cd.set_item("euler", PyArray1::from_slice(py, c.euler.as_slice()))?;
        cd.set_item("sd_euler", PyArray1::from_slice(py, c.sd_euler.as_slice()))?;
        cd.set_item("interval", c.interval)?;
        dict.set_item("coarse", cd)?;
    } else {
        dict.set_item("coarse", py.None())?;
    }
    if let Some(a) = out.aligned {
        let ad = PyDict::new(py);
        let mut row = Vec::with_capacity(STATE_ROW_LEN);
        push_state(&mut row, &a.state);
        ad.set_item("state", PyArray1::from_vec(py, row))?;
        ad.set_item("sd_euler", PyArray1::from_slice(py, a.sd_euler.as_slice()))?;
        dict.set_item("aligned", ad)?;
    } else {
        dict.set_item("aligned", py.None())?;
    }
    dict.set_item("method", out.method.name())?;
    if let Some(m) = out.motion {
        let md = PyDict::new(py);
        md.set_item("window", m.window)?;
        md.set_item("speed_mps", m.speed_mps)?;
        md.set_item("slowest_mps", m.slowest_mps)?;
        md.set_item("turn_rad", m.turn_rad)?;
        md.set_item("own", m.own)?;
        md.set_item("euler", PyArray1::from_slice(py, m.euler.as_slice()))?;
        md.set_item("sd_euler", PyArray1::from_slice(py, m.sd_euler.as_slice()))?;
        dict.set_item("motion", md)?;
    } else {
        dict.set_item("motion", py.None())?;
    }
    dict.set_item("gnss_outside", out.gnss_outside)?;
    Ok(dict)
}

/// The core's default filter settings and static-detection thresholds (SI), so that the
/// Python configuration's defaults can be checked against them.
#[pyfunction]
fn filter_defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let noise = CoreNoise::isotropic(0.0, 0.0);
    let f = FilterConfig::with_defaults(noise, Vector3::zeros());
    let d = StaticDetector::default();
    let out = PyDict::new(py);
    out.set_item("covariance_interval_s", f.covariance_interval_s)?;
    out.set_item("innovation_gate", f.gate)?;
    out.set_item("max_rejected_run", f.max_rejected_run)?;
    out.set_item("zupt_sd_mps", f.zupt_sd_mps)?;
    out.set_item("zupt_interval_s", f.zupt_interval_s)?;
    out.set_item("zaru", f.zaru)?;
    out.set_item("zaru_sd_radps", f.zaru_sd_radps)?;
    out.set_item("decimation", f.decimation)?;
    let sm = SmootherSettings::default();
    out.set_item("concurrent", sm.concurrent)?;
    out.set_item("store_memory_bytes", sm.memory_bytes)?;
    let detector = PyDict::new(py);
    for (name, v) in [
        ("window_s", d.window_s),
        ("accel_sd_mps2", d.accel_sd_mps2),
        ("gyro_sd_radps", d.gyro_sd_radps),
        ("gravity_tolerance_mps2", d.gravity_tolerance_mps2),
        ("gnss_speed_mps", d.gnss_speed_mps),
        ("min_duration_s", d.min_duration_s),
        ("margin_s", d.margin_s),
    ] {
        detector.set_item(name, v)?;
    }
    out.set_item("detector", detector)?;
    out.set_item("detector_imu_alone_in_gnss_gaps", d.imu_alone_in_gnss_gaps)?;
    Ok(out)
}

/// Overlapping Allan deviation of the rates `y` sampled at `rate_hz` for the averaging
/// `factors` (`gnssins_core::allan`): arrays of cluster time (s), deviation and number of
/// second differences, for the factors that leave at least two.
#[pyfunction]
#[allow(clippy::type_complexity)]
fn allan_deviation<'py>(
    py: Python<'py>,
    y: PyReadonlyArray1<'py, f64>,
    rate_hz: f64,
    factors: Vec<usize>,
) -> PyResult<(
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<u64>>,
)> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(InputError::new_err(format!("rate_hz: must be positive, got {rate_hz}")));
    }
    let data = y.as_slice()?.to_vec();
    let pts = py.detach(|| gnssins_core::allan::overlapping_allan(&data, rate_hz, &factors));
    let tau: Vec<f64> = pts.iter().map(|p| p.tau_s).collect();
    let adev: Vec<f64> = pts.iter().map(|p| p.adev).collect();
    let n: Vec<u64> = pts.iter().map(|p| p.n as u64).collect();
    Ok((
        PyArray1::from_vec(py, tau),
        PyArray1::from_vec(py, adev),
        PyArray1::from_vec(py, n),
    ))
}

/// Meridian and prime-vertical radii of curvature (m) for an array of latitudes (rad).
#[pyfunction]
fn radii<'py>(
    py: Python<'py>,
    lat: PyReadonlyArray1<'py, f64>,
) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
    let (m, n): (Vec<f64>, Vec<f64>) = lat.as_array().iter().map(|&l| earth::radii(l)).unzip();
    (PyArray1::from_vec(py, m), PyArray1::from_vec(py, n))
}

/// Normal gravity (m/s^2) at latitude `lat` (rad) and ellipsoidal height `height` (m).
#[pyfunction]
fn normal_gravity(lat: f64, height: f64) -> f64 {
    earth::normal_gravity(lat, height)
}

/// ECEF coordinates (m) of geodetic latitude, longitude (rad) and height (m).
#[pyfunction]
fn geodetic_to_ecef(lat: f64, lon: f64, height: f64) -> (f64, f64, f64) {
    let r = earth::geodetic_to_ecef(lat, lon, height);
    (r.x, r.y, r.z)
}

/// Geodetic latitude, longitude (rad) and height (m) of ECEF coordinates (m).
#[pyfunction]
fn ecef_to_geodetic(x: f64, y: f64, z: f64) -> (f64, f64, f64) {
    earth::ecef_to_geodetic(&Vector3::new(x, y, z))
}

/// The DCM `c_nb` (3, 3) of ZYX Euler angles roll, pitch, heading (rad).
#[pyfunction]
fn dcm_from_euler(py: Python<'_>, roll: f64, pitch: f64, heading: f64) -> PyResult<Bound<'_, PyArray2<f64>>> {
    let c = gnssins_core::attitude::dcm_from_euler(&Vector3::new(roll, pitch, heading));
    let rows: Vec<f64> = (0..3).flat_map(|r| (0..3).map(move |k| c[(r, k)])).collect();
    to_array2(py, rows, 3)
}

/// SBET records (n, 17) carried to a sensor at `lever_arm_m` (IMU centre to the sensor,
/// body FRD) with the boresight `boresight_rad` (roll, pitch, yaw of the sensor axes in the
/// body, ZYX): position, attitude of the sensor frame, velocity with the lever arm's
/// rotation, specific force and rate in the sensor axes (`gnssins_core::sensor`).
#[pyfunction]
fn sbet_at_sensor<'py>(
    py: Python<'py>,
    records: PyReadonlyArray2<'py, f64>,
    lever_arm_m: [f64; 3],
    boresight_rad: [f64; 3],
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    use gnssins_core::sbet::SBET_FIELDS;
    use gnssins_core::sensor::{sbet_at_sensor as at_sensor, Mount};
    if records.shape()[1] != SBET_FIELDS {
        return Err(InputError::new_err(format!(
            "records: expected {SBET_FIELDS} columns, got {}",
            records.shape()[1]
        )));
    }
    let input = records
        .as_slice()
        .map_err(|_| InputError::new_err("records: not a contiguous array"))?;
    let mount = Mount::new(Vector3::from(lever_arm_m), Vector3::from(boresight_rad));
    let mut out = vec![0.0; input.len()];
    py.detach(|| at_sensor(input, &mount, &mut out));
    to_array2(py, out, SBET_FIELDS)
}

/// Rows of an (m, k) array as `[f64; K]`, refusing another width.
fn fixed_rows<const K: usize>(a: &PyReadonlyArray2<'_, f64>, name: &str) -> PyResult<Vec<[f64; K]>> {
    Ok(rows_of(a, K, name)?
        .chunks_exact(K)
        .map(|r| r.try_into().expect("K values"))
        .collect())
}

/// Sigma north, east, down (m) of a point at `lever_arm_m` on a body at (m, 3) roll,
/// pitch, heading `euler` (rad) with the body's (m, 3) position sigmas `sd_ned` (m) and
/// attitude sigmas `sd_euler` (rad) (`gnssins_core::geometry::point_position_sd`).
#[pyfunction]
fn point_position_sd<'py>(
    py: Python<'py>,
    euler: PyReadonlyArray2<'py, f64>,
    sd_ned: PyReadonlyArray2<'py, f64>,
    sd_euler: PyReadonlyArray2<'py, f64>,
    lever_arm_m: [f64; 3],
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (e, p, s) = (
        fixed_rows::<3>(&euler, "euler")?,
        fixed_rows::<3>(&sd_ned, "sd_ned")?,
        fixed_rows::<3>(&sd_euler, "sd_euler")?,
    );
    if p.len() != e.len() || s.len() != e.len() {
        return Err(InputError::new_err("euler, sd_ned, sd_euler: different lengths"));
    }
    let l = Vector3::from(lever_arm_m);
    let mut out = Vec::with_capacity(3 * e.len());
    for ((e, p), s) in e.iter().zip(&p).zip(&s) {
        let sd = geometry::point_position_sd(&Vector3::from(*e), &Vector3::from(*p), &Vector3::from(*s), &l);
        out.extend_from_slice(sd.as_slice());
    }
    to_array2(py, out, 3)
}

/// Sigmas (rad) of the angles (`"rph"`: roll, pitch, heading; `"opk"`: omega, phi, kappa)
/// of the attitudes `left_k c_nb(euler_k) right`: `left` (m, 9) row-major matrices,
/// `euler` and `sd_euler` (m, 3) the body's roll, pitch, heading and their sigmas (rad),
/// `right` (3, 3) (`gnssins_core::geometry::attitude_sd`).
#[pyfunction]
fn attitude_sd<'py>(
    py: Python<'py>,
    left: PyReadonlyArray2<'py, f64>,
    euler: PyReadonlyArray2<'py, f64>,
    sd_euler: PyReadonlyArray2<'py, f64>,
    right: [[f64; 3]; 3],
    angles: &str,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let kind = match angles {
        "rph" => geometry::Angles::RollPitchHeading,
        "opk" => geometry::Angles::OmegaPhiKappa,
        other => return Err(InputError::new_err(format!("angles: {other:?} (rph or opk)"))),
    };
    let (l, e, s) = (
        fixed_rows::<9>(&left, "left")?,
        fixed_rows::<3>(&euler, "euler")?,
        fixed_rows::<3>(&sd_euler, "sd_euler")?,
    );
    if l.len() != e.len() || s.len() != e.len() {
        return Err(InputError::new_err("left, euler, sd_euler: different lengths"));
    }
    let r = nalgebra::Matrix3::from_fn(|i, j| right[i][j]);
    let mut out = Vec::with_capacity(3 * e.len());
    for ((l, e), s) in l.iter().zip(&e).zip(&s) {
        let lm = nalgebra::Matrix3::from_row_slice(l);
        let sd = geometry::attitude_sd(&lm, &Vector3::from(*e), &Vector3::from(*s), &r, kind);
        out.extend_from_slice(sd.as_slice());
    }
    to_array2(py, out, 3)
}

/// Values (n, m), line numbers (n) and the partial records left out of a table read by
/// `read_table`.
type TableArrays<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<u32>>, Vec<(u32, String)>);

/// Reads a numeric text table fast: `delimiter` one ASCII character or None (runs of
/// whitespace), `skip_lines` header lines, lines starting with a character of `comments`
/// skipped, `columns` fields per line (None: as the first data line). Returns the (n, m)
/// values, the 1-based line number of every row and the partial first / last records
/// left out as (line, reason); raises `TableError(line, message)`. `calendar`: the first
/// two fields are a date and time `yyyy/mm/dd hh:mm:ss.f`, read as three values (days
/// since 1980-01-06, whole seconds of the day, microseconds).
#[pyfunction]
#[pyo3(signature = (path, delimiter = None, skip_lines = 0, comments = "#%", columns = None, calendar = false))]
fn read_table<'py>(
    py: Python<'py>,
    path: PathBuf,
    delimiter: Option<String>,
    skip_lines: usize,
    comments: &str,
    columns: Option<usize>,
    calendar: bool,
) -> PyResult<TableArrays<'py>> {
    let delimiter = match delimiter.as_deref() {
        None => None,
        Some(d) if d.len() == 1 && d.is_ascii() => Some(d.as_bytes()[0]),
        Some(d) => {
            return Err(InputError::new_err(format!(
                "delimiter must be one character, got {d:?}"
            )))
        }
    };
    let layout = text::Layout {
        delimiter,
        skip_lines,
        comments: comments.as_bytes(),
        columns,
        calendar,
    };
    let table = py
        .detach(|| text::read_table(&path, &layout))
        .map_err(|(line, msg)| TableError::new_err((line, msg)))?;
    let lines = PyArray1::from_vec(py, table.lines);
    Ok((to_array2(py, table.values, table.columns)?, lines, table.dropped))
}

/// Writes an (n, m) array as text, one row per line: `formats` one per column, `"f6"`
/// (fixed, 6 decimals), `"e15"` (scientific, 15 decimals), `"g6"` (as `%.6g`) or `"l"`
/// (the value an index into `labels`, the label written); `delimiter` one character;
/// `header` lines first (e.g. a CSV's column names).
#[pyfunction]
#[pyo3(signature = (path, array, formats, delimiter = " ", header = None, labels = Vec::new()))]
fn write_table(
    py: Python<'_>,
    path: PathBuf,
    array: PyReadonlyArray2<'_, f64>,
    formats: Vec<String>,
    delimiter: &str,
    header: Option<String>,
    labels: Vec<String>,
) -> PyResult<()> {
    let shape = array.shape();
    if formats.len() != shape[1] {
        return Err(InputError::new_err(format!(
            "write_table: {} formats for {} columns",
            formats.len(),
            shape[1]
        )));
    }
    let f: Vec<text::Format> = formats
        .iter()
        .map(|x| text::Format::parse(x).ok_or_else(|| InputError::new_err(format!("write_table: bad format {x:?}"))))
        .collect::<PyResult<_>>()?;
    let mut chars = delimiter.chars();
    let (Some(d), None) = (chars.next(), chars.next()) else {
        return Err(InputError::new_err("write_table: the delimiter must be one character"));
    };
    let owned;
    let flat = match array.as_slice() {
        Ok(s) => s,
        Err(_) => {
            owned = array.as_array().iter().copied().collect::<Vec<f64>>();
            &owned[..]
        }
    };
    py.detach(|| text::write_table(&path, flat, &f, d, header.as_deref(), &labels))
        .map_err(|e| pyo3::exceptions::PyOSError::new_err(format!("{}: {e}", path.display())))
}

/// Fills the C-contiguous (n, m) float64 array `out` from stored members of the zip file
/// `path`: `members` as (member start, member size, CRC-32, array offset in the member,
/// first column, width, is the time column), each array little-endian float64 of n rows.
/// Returns (index of the first member whose CRC-32 does not match or -1, first row with
/// a non-finite value or -1, first row whose time does not increase or -1).
#[pyfunction]
#[allow(clippy::type_complexity)]
fn fill_npz_columns(
    py: Python<'_>,
    path: PathBuf,
    mut out: PyReadwriteArray2<'_, f64>,
    members: Vec<(u64, u64, u32, u64, usize, usize, bool)>,
) -> PyResult<(i64, i64, i64)> {
    let columns = out.shape()[1];
    let slice = out
        .as_slice_mut()
        .map_err(|_| InputError::new_err("fill_npz_columns: out must be C-contiguous"))?;
    let members: Vec<npz::Member> = members
        .into_iter()
        .map(|(start, size, crc, array_offset, column, width, time)| npz::Member {
            start,
            size,
            crc,
            array_offset,
            column,
            width,
            time,
        })
        .collect();
    let found = py
        .detach(|| npz::fill_columns(&path, slice, columns, &members))
        .map_err(|e| pyo3::exceptions::PyOSError::new_err(format!("{}: {e}", path.display())))?;
    let index = |v: Option<usize>| v.map_or(-1, |k| k as i64);
    Ok((
        index(found.bad_crc),
        index(found.non_finite),
        index(found.not_increasing),
    ))
}

/// The private extension module `gnssins._core`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("GnssinsError", m.py().get_type::<GnssinsError>())?;
    m.add("InputError", m.py().get_type::<InputError>())?;
    m.add("TableError", m.py().get_type::<TableError>())?;
    m.add("InternalError", m.py().get_type::<InternalError>())?;
    m.add("WGS84_A", earth::WGS84_A)?;
    m.add("WGS84_F", earth::WGS84_F)?;
    m.add("OMEGA_IE", earth::OMEGA_IE)?;
    m.add_function(wrap_pyfunction!(measurement_names, m)?)?;
    m.add_function(wrap_pyfunction!(point_position_sd, m)?)?;
    m.add_function(wrap_pyfunction!(attitude_sd, m)?)?;
    m.add_function(wrap_pyfunction!(mechanize, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(run_filter, m)?)?;
    m.add_function(wrap_pyfunction!(filter_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(radii, m)?)?;
    m.add_function(wrap_pyfunction!(allan_deviation, m)?)?;
    m.add_function(wrap_pyfunction!(normal_gravity, m)?)?;
    m.add_function(wrap_pyfunction!(geodetic_to_ecef, m)?)?;
    m.add_function(wrap_pyfunction!(ecef_to_geodetic, m)?)?;
    m.add_function(wrap_pyfunction!(read_table, m)?)?;
    m.add_function(wrap_pyfunction!(write_table, m)?)?;
    m.add_function(wrap_pyfunction!(fill_npz_columns, m)?)?;
    m.add_function(wrap_pyfunction!(dcm_from_euler, m)?)?;
    m.add_function(wrap_pyfunction!(sbet_at_sensor, m)?)?;
    m.add_function(wrap_pyfunction!(raw::write_rinex_obs, m)?)?;
    Ok(())
}
