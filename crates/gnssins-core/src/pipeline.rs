//! A whole forward run: static periods, initial alignment, initial position from GNSS,
//! then the filter ([`crate::filter`]).

use crate::alignment::{coarse_align, detect_static, level_static, AlignmentSensor, CoarseAlignment, StaticDetector};
use crate::attitude::{dcm_from_quat, quat_from_euler};
use crate::earth::radii;
use crate::error_model::StateLayout;
use crate::filter::{
    run, validate_gnss, Decimated, Epoch, FilterConfig, FilterOutput, InitialUncertainty, Innovations, Inputs,
    Progress, Progressed, SolutionSink, SplitSolution, WithSolution,
};
use crate::imu::ImuSample;
use crate::measurements::baro::BaroHeight;
use crate::measurements::{GnssPosition, GnssVelocity, Heading};
use crate::mechanization::Direction;
use crate::mechanization::NavState;
use crate::motion::{carry_attitude, motion_alignment, rest_drift, MeasuredDrift, MotionAlignment, MotionSettings};
use crate::smoother::{is_knock_on, offload, Control, Handover, Meeting, Merge, PassHalf, PassStore, SmootherSettings};
use crate::CoreError;
use nalgebra::Vector3;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Largest gap (s) between the start of the record and the first static interval for a
/// static alignment: two detector windows.
const ALIGNMENT_START_WINDOWS: f64 = 2.0;
/// Shortest static period accepted for the alignment (s).
pub const MIN_ALIGNMENT_S: f64 = 30.0;
/// Velocity standard deviation at the start of a static alignment (m/s).
const STATIC_VELOCITY_SD_MPS: f64 = 0.01;

/// Aiding measurements besides the GNSS positions, all in increasing time.
#[derive(Debug, Clone, Copy, Default)]
pub struct Aiding<'a> {
    /// GNSS velocities.
    pub gnss_vel: &'a [GnssVelocity],
    /// Dual-antenna headings (body heading).
    pub heading: &'a [Heading],
    /// Barometric heights.
    pub baro: crate::measurements::baro::Input<'a>,
    /// The satellites' pseudoranges and range rates: tight coupling, in the filter in
    /// place of the GNSS positions, which then serve the alignment and the start alone.
    pub ranges: crate::measurements::ranging::Input<'a>,
}

/// Refuses non-finite or decreasing heading epochs and non-positive sigmas.
fn validate_heading(h: &[Heading]) -> Result<(), CoreError> {
    for (i, e) in h.iter().enumerate() {
        if !(e.time.is_finite() && e.heading.is_finite() && e.sd > 0.0 && e.sd.is_finite()) {
            return Err(CoreError::InvalidParameter {
                name: "heading",
                reason: format!("epoch {i} (t = {} s): needs finite values and a positive sigma", e.time),
            });
        }
        if i > 0 && !(e.time > h[i - 1].time) {
            return Err(CoreError::InvalidParameter {
                name: "heading",
                reason: format!("epoch {i} (t = {} s): time does not increase", e.time),
            });
        }
    }
    Ok(())
}

/// How a pass was aligned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AlignmentMethod {
    /// Levelling and gyrocompassing in a rest.
    Static,
    /// Heading from the GNSS course ([`crate::motion`]).
    InMotion,
    /// Levelling in the rest, heading from a dual-antenna measurement there.
    DualAntenna,
    /// The user's attitude.
    Given,
}

impl AlignmentMethod {
    /// Lower-case name (`"static"`, `"in_motion"`, `"dual_antenna"`, `"given"`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Static => "static",
            Self::InMotion => "in_motion",
            Self::DualAntenna => "dual_antenna",
            Self::Given => "given",
        }
    }
}

/// How the initial attitude is found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AttitudeInit {
    /// Static coarse alignment from the first rest period.
    Static(AlignmentSensor),
    /// In motion ([`crate::motion`]): heading from the GNSS course, roll and pitch from
    /// levelling in the starting rest if there is one, else from the specific force minus
    /// the GNSS acceleration; carried to the start of the pass by the gyros.
    InMotion(AlignmentSensor, MotionSettings),
    /// Static when gyrocompassing in the starting rest would give a heading sigma of at
    /// most `max_gyrocompass_sd` (rad), else in motion.
    Auto {
        /// The IMU's error magnitudes.
        sensor: AlignmentSensor,
        /// Settings of the in-motion alternative.
        motion: MotionSettings,
        /// Largest predicted gyrocompass heading sigma of a static alignment (rad).
        max_gyrocompass_sd: f64,
    },
    /// Given by the user: `[roll, pitch, heading]` and their standard deviations (rad).
    Given {
        /// Euler angles (rad).
        euler: Vector3<f64>,
        /// Standard deviations (rad).
        sd: Vector3<f64>,
    },
}

/// Settings of a forward run.
#[derive(Debug, Clone)]
pub struct ProcessConfig {
    /// The filter settings; its static intervals are the user-given ones.
    pub filter: FilterConfig,
    /// Detect static periods automatically (in addition to the given ones).
    pub detector: Option<StaticDetector>,
    /// Initial attitude.
    pub attitude: AttitudeInit,
    /// Scheduling and storage of the two passes of a smoothed run.
    pub smoother: SmootherSettings,
    /// A known position of the antenna at the first IMU epoch (a surveyed point the
    /// vehicle stands on): the forward pass starts there instead of at the first GNSS
    /// epoch, and needs no GNSS position at all.
    pub start_position: Option<KnownPosition>,
    /// The same at the last IMU epoch, for the reverse pass.
    pub end_position: Option<KnownPosition>,
}

/// A known antenna position (a control point) with its standard deviations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KnownPosition {
    /// Latitude (rad).
    pub lat: f64,
    /// Longitude (rad).
    pub lon: f64,
    /// Ellipsoidal height (m).
    pub height: f64,
    /// Standard deviations north, east, up (m).
    pub sd_neu: Vector3<f64>,
}

impl KnownPosition {
    /// The point as a GNSS epoch at `time`, or the reason it cannot be one.
    fn at(&self, time: f64, which: &'static str) -> Result<GnssPosition, CoreError> {
        let fine = self.lat.abs() <= std::f64::consts::FRAC_PI_2
            && self.lon.is_finite()
            && self.height.is_finite()
            && self.sd_neu.iter().all(|s| s.is_finite() && *s > 0.0);
        if !fine {
            return Err(CoreError::InvalidParameter {
                name: which,
                reason: "needs a latitude within +-90 deg, a finite longitude and height, and positive sigmas".into(),
            });
        }
        Ok(GnssPosition {
            time,
            lat: self.lat,
            lon: self.lon,
            height: self.height,
            sd_neu: self.sd_neu,
            cov_ne_ed_dn: Vector3::zeros(),
        })
    }
}

/// Result of a forward run.
#[derive(Debug, Clone)]
pub struct ProcessOutput {
    /// The filter's solution.
    pub filter: FilterOutput,
    /// Static intervals used for the zero updates.
    pub static_intervals: Vec<(f64, f64)>,
    /// How the pass was aligned.
    pub method: AlignmentMethod,
    /// Coarse alignment, for a static alignment; the levelling in the starting rest, for an
    /// in-motion one.
    pub coarse: Option<CoarseAlignment>,
    /// The motion window, for an in-motion alignment.
    pub motion: Option<MotionAlignment>,
    /// The solution at the end of the first static period (the refined alignment).
    pub aligned: Option<Epoch>,
    /// Initial state the filter started from.
    pub initial: NavState,
    /// GNSS epochs outside the IMU time span, not used.
    pub gnss_outside: usize,
}

/// Runs the forward filter with alignment (first rest) and initialization (first GNSS
/// epoch).
pub fn process_forward(
    layout: &StateLayout,
    cfg: &ProcessConfig,
    imu: &[ImuSample],
    gnss: &[GnssPosition],
    aiding: Aiding<'_>,
) -> Result<ProcessOutput, CoreError> {
    process(Direction::Forward, layout, cfg, imu, gnss, aiding)
}

/// Runs the filter backward in time with alignment from the final rest and
/// initialization from the last GNSS epoch (reverse processing).
pub fn process_backward(
    layout: &StateLayout,
    cfg: &ProcessConfig,
    imu: &[ImuSample],
    gnss: &[GnssPosition],
    aiding: Aiding<'_>,
) -> Result<ProcessOutput, CoreError> {
    process(Direction::Backward, layout, cfg, imu, gnss, aiding)
}

/// One pass in either direction: the start of the pass is the first epoch (forward) or
/// the last (backward); "first" static period, GNSS epoch and so on are counted from
/// there.
pub fn process(
    direction: Direction,
    layout: &StateLayout,
    cfg: &ProcessConfig,
    imu: &[ImuSample],
    gnss: &[GnssPosition],
    aiding: Aiding<'_>,
) -> Result<ProcessOutput, CoreError> {
    let p = prepare(direction, layout, cfg, imu, gnss, aiding, None)?;
    with_states!(layout.capacity(), run_prepared(layout, imu, p, None, None))
}

/// The forward run of [`process_forward`], also handing every epoch to `solution` (when
/// given) and reporting to `progress`.
pub fn process_forward_with(
    layout: &StateLayout,
    cfg: &ProcessConfig,
    imu: &[ImuSample],
    gnss: &[GnssPosition],
    aiding: Aiding<'_>,
    solution: Option<&mut dyn SolutionSink>,
    progress: Option<&mut dyn Progress>,
) -> Result<ProcessOutput, CoreError> {
    let p = prepare(Direction::Forward, layout, cfg, imu, gnss, aiding, None)?;
    with_states!(layout.capacity(), run_prepared(layout, imu, p, solution, progress))
}

/// Runs a prepared pass: its decimated output, and every epoch to `solution` when given.
fn run_prepared<const N: usize>(
    layout: &StateLayout,
    imu: &[ImuSample],
    p: Prepared<'_>,
    solution: Option<&mut dyn SolutionSink>,
    progress: Option<&mut dyn Progress>,
) -> Result<ProcessOutput, CoreError> {
    let (epochs, innovations) = match solution {
        Some(solution) => {
            let mut sink = WithSolution::new(imu.len(), p.fcfg.decimation, solution);
            let innovations = p.run::<N, _>(layout, imu, &mut sink, progress)?;
            (sink.decimated.into_epochs(), innovations)
        }
        None => {
            let mut sink = Decimated::new(imu.len(), p.fcfg.decimation);
            let innovations = p.run::<N, _>(layout, imu, &mut sink, progress)?;
            (sink.into_epochs(), innovations)
        }
    };
    Ok(p.finish(layout.dim(), epochs, innovations))
}

/// Everything a pass needs, worked out before it runs.
struct Prepared<'a> {
    direction: Direction,
    inside: Vec<GnssPosition>,
    vel: Vec<GnssVelocity>,
    heading: Vec<Heading>,
    baro: Vec<BaroHeight>,
    baro_interval_s: f64,
    ranges: crate::measurements::ranging::Input<'a>,
    intervals: Vec<(f64, f64)>,
    initial: NavState,
    init_sd: InitialUncertainty,
    coarse: Option<CoarseAlignment>,
    method: AlignmentMethod,
    motion: Option<MotionAlignment>,
    /// The rest the pass starts in (for the refined alignment).
    rest: Option<(f64, f64)>,
    fcfg: FilterConfig,
    gnss_outside: usize,
}

impl Prepared<'_> {
    fn run<const N: usize, S: crate::filter::PassSink<N>>(
        &self,
        layout: &StateLayout,
        imu: &[ImuSample],
        sink: &mut S,
        progress: Option<&mut dyn Progress>,
    ) -> Result<crate::filter::Innovations, CoreError> {
        let tight = !self.ranges.epochs.is_empty();
        let input = Inputs {
            gnss: if tight { &[] } else { &self.inside },
            gnss_vel: &self.vel,
            heading: &self.heading,
            baro: crate::measurements::baro::Input {
                epochs: &self.baro,
                interval_s: self.baro_interval_s,
            },
            ranges: self.ranges,
        };
        match progress {
            None => run::<N, S>(
                self.direction,
                layout,
                &self.fcfg,
                imu,
                &input,
                &self.initial,
                &self.init_sd,
                sink,
            ),
            Some(p) => {
                let mut wrapped = Progressed::new(sink, p, self.direction, imu.len());
                run::<N, _>(
                    self.direction,
                    layout,
                    &self.fcfg,
                    imu,
                    &input,
                    &self.initial,
                    &self.init_sd,
                    &mut wrapped,
                )
            }
        }
    }

    fn finish(self, n_states: usize, epochs: Vec<Epoch>, innovations: crate::filter::Innovations) -> ProcessOutput {
        // The refined alignment: the solution where the starting rest ends.
        let aligned = self.rest.and_then(|(a, b)| {
            if self.direction == Direction::Backward {
                let i = epochs.partition_point(|e| e.state.time < a);
                epochs.get(i).copied()
            } else {
                let i = epochs.partition_point(|e| e.state.time <= b);
                i.checked_sub(1).map(|i| epochs[i])
            }
        });
        ProcessOutput {
            filter: FilterOutput {
                n_states,
                epochs,
                innovations,
            },
            static_intervals: self.intervals,
            method: self.method,
            coarse: self.coarse,
            motion: self.motion,
            aligned,
            initial: self.initial,
            gnss_outside: self.gnss_outside,
        }
    }
}

/// Prepares a pass; `known_intervals` are the static intervals of the other pass over the
/// same record (the detection does not depend on the direction).
fn prepare<'a>(
    direction: Direction,
    layout: &StateLayout,
    cfg: &ProcessConfig,
    imu: &[ImuSample],
    gnss: &[GnssPosition],
    aiding: Aiding<'a>,
    known_intervals: Option<&[(f64, f64)]>,
) -> Result<Prepared<'a>, CoreError> {
    let backward = direction == Direction::Backward;
    validate_gnss(gnss)?;
    crate::imu::check_record(imu)?;
    let (t0, t1) = (imu[0].time, imu[imu.len() - 1].time);
    let inside: Vec<GnssPosition> = gnss.iter().copied().filter(|g| g.time >= t0 && g.time <= t1).collect();
    let vel: Vec<GnssVelocity> = aiding
        .gnss_vel
        .iter()
        .copied()
        .filter(|g| g.time >= t0 && g.time <= t1)
        .collect();
    let heading: Vec<Heading> = aiding
        .heading
        .iter()
        .copied()
        .filter(|g| g.time >= t0 && g.time <= t1)
        .collect();
    validate_heading(&heading)?;
    // The start of the pass, the GNSS epoch nearest to it, or the known point there.
    let t_start = if backward { t1 } else { t0 };
    let known = if backward {
        cfg.end_position.map(|p| p.at(t1, "end_position")).transpose()?
    } else {
        cfg.start_position.map(|p| p.at(t0, "start_position")).transpose()?
    };
    let first = match (known, backward) {
        (Some(k), _) => k,
        (None, false) if !inside.is_empty() => inside[0],
        (None, true) if !inside.is_empty() => inside[inside.len() - 1],
        (None, _) => {
            return Err(CoreError::InvalidParameter {
                name: "gnss",
                reason: format!(
                    "no GNSS epoch within the IMU time span {t0} .. {t1} s and no known {} position",
                    if backward { "end" } else { "start" }
                ),
            })
        }
    };
    let intervals = match known_intervals {
        Some(known) => known.to_vec(),
        None => {
            let mut v = cfg.filter.static_intervals.clone();
            if let Some(det) = &cfg.detector {
                // Every GNSS epoch, those just outside the IMU record too: at its edges
                // they tell whether the antenna moved (a 30 s solution has few inside).
                v.extend(detect_static(imu, gnss, &vel, det));
            }
            v.sort_by(|a, b| a.0.total_cmp(&b.0));
            v
        }
    };
    // The rest period the pass starts in.
    let start_rest = |window: f64| {
        let near = |&&(a, b): &&(f64, f64)| {
            let gap = if backward { t1 - b } else { a - t0 };
            gap <= ALIGNMENT_START_WINDOWS * window + 1.0
        };
        if backward {
            intervals.iter().rev().find(near).copied()
        } else {
            intervals.iter().find(near).copied()
        }
    };

    // Detector window length: the starting rest may begin this far into the record.
    let window = cfg.detector.map(|d| d.window_s).unwrap_or(1.0);
    // Auto: static when the gyros can gyrocompass well enough in a starting rest. The
    // motion window auto weighed, kept for the in-motion alignment it then chooses.
    let mut weighed: Option<MotionAlignment> = None;
    let attitude = match cfg.attitude {
        AttitudeInit::Auto {
            sensor,
            motion,
            max_gyrocompass_sd,
        } => {
            let gyrocompass = start_rest(window)
                .filter(|(a, b)| b - a >= MIN_ALIGNMENT_S)
                .and_then(|r| coarse_align(imu, r, first.lat, &sensor).ok());
            // Static where the gyros gyrocompass well enough, and also where they do not
            // but the track gives no better heading: no window in motion (a receiver
            // that never moves beyond its GNSS noise), or one whose heading is known
            // worse than the gyrocompass's (the slower, honest start).
            let static_ = gyrocompass.as_ref().is_some_and(|c| {
                if c.sd_euler.z <= max_gyrocompass_sd {
                    return true;
                }
                match motion_alignment(imu, &inside, &sensor, &motion, backward) {
                    Ok(m) => {
                        weighed = Some(m);
                        m.sd_euler.z >= c.sd_euler.z
                    }
                    Err(_) => true,
                }
            });
            if static_ {
                AttitudeInit::Static(sensor)
            } else {
                AttitudeInit::InMotion(sensor, motion)
            }
        }
        other => other,
    };
    // A dual-antenna heading inside the starting rest aligns the heading at once.
    let dual_antenna = start_rest(window).and_then(|(a, b)| {
        let inside_rest = |h: &&Heading| h.time >= a && h.time <= b;
        let h = if backward {
            heading.iter().rev().find(inside_rest)
        } else {
            heading.iter().find(inside_rest)
        };
        h.map(|h| ((a, b), *h))
    });
    let mut motion = None;
    let mut drift: Option<MeasuredDrift> = None;
    let (euler, mut sd_euler, coarse, at_rest) = match attitude {
        AttitudeInit::Auto { .. } => unreachable!("resolved above"),
        AttitudeInit::InMotion(sensor, _) if dual_antenna.is_some() => {
            // Levelled in the starting rest, the heading measured there.
            let ((a, b), h) = dual_antenna.expect("checked");
            let l = level_static(imu, (a, b), first.lat, &sensor)?;
            let target = if backward { imu.len() - 1 } else { 0 };
            let e = Vector3::new(l.euler.x, l.euler.y, h.heading);
            let sd = Vector3::new(l.sd_euler.x, l.sd_euler.y, h.sd);
            let (euler, sd) = carry_attitude(
                imu,
                &e,
                &sd,
                h.time,
                target,
                first.lat,
                &sensor,
                &MeasuredDrift::unmeasured(&sensor),
            );
            (
                euler,
                sd,
                Some(CoarseAlignment {
                    euler,
                    sd_euler: sd,
                    interval: (a, b),
                }),
                true,
            )
        }
        AttitudeInit::InMotion(..) if inside.len() < 2 => {
            return Err(CoreError::InvalidParameter {
                name: "alignment",
                reason: format!(
                    "in motion: needs the GNSS track, and {} GNSS position(s) lie within the IMU record; \
                     start in a rest (static alignment) or give the attitude",
                    inside.len()
                ),
            })
        }
        AttitudeInit::InMotion(sensor, settings) => {
            let m = match weighed {
                Some(m) => m,
                None => motion_alignment(imu, &inside, &sensor, &settings, backward)?,
            };
            let target = if backward { imu.len() - 1 } else { 0 };
            let carry = |drift: &MeasuredDrift| {
                carry_attitude(imu, &m.euler, &m.sd_euler, m.time(), target, first.lat, &sensor, drift)
            };
            let (mut euler, mut sd) = carry(&MeasuredDrift::unmeasured(&sensor));
            let rest = start_rest(window);
            let mut levelled = None;
            if let Some(r) = rest {
                // Roll and pitch from the rest: better than from the motion window.
                let l = level_static(imu, r, first.lat, &sensor)?;
                // The gyro drift measured in the rest, and the carry repeated without it
                // (motion module docs).
                let seen = Vector3::new(l.euler.x, l.euler.y, euler.z);
                let d = rest_drift(imu, r, &seen, sd.z, first.lat, &sensor)?;
                (euler, sd) = carry(&d);
                drift = Some(d);
                euler.x = l.euler.x;
                euler.y = l.euler.y;
                sd.x = l.sd_euler.x;
                sd.y = l.sd_euler.y;
                levelled = Some(CoarseAlignment {
                    euler,
                    sd_euler: sd,
                    interval: r,
                });
            }
            motion = Some(m);
            (euler, sd, levelled, rest.is_some())
        }
        AttitudeInit::Static(sensor) => {
            let (a, b) = start_rest(window).ok_or_else(|| CoreError::InvalidParameter {
                name: "alignment",
                reason: format!(
                    "no rest period at the {} of the record: give the initial attitude",
                    if backward { "end" } else { "start" }
                ),
            })?;
            if b - a < MIN_ALIGNMENT_S {
                return Err(CoreError::InvalidParameter {
                    name: "alignment",
                    reason: format!(
                        "the {} rest lasts {:.1} s, at least {MIN_ALIGNMENT_S} s needed",
                        if backward { "final" } else { "initial" },
                        b - a
                    ),
                });
            }
            let c = coarse_align(imu, (a, b), first.lat, &sensor)?;
            (c.euler, c.sd_euler, Some(c), true)
        }
        AttitudeInit::Given { .. } if backward => {
            return Err(CoreError::InvalidParameter {
                name: "alignment",
                reason: "the reverse pass needs a static alignment in a rest at the end of the record; \
                         the given attitude is that of the start"
                    .into(),
            })
        }
        AttitudeInit::Given { euler, sd } => (euler, sd, None, start_rest(1.0).is_some()),
    };

    // Position of the IMU from the first GNSS epoch (or the known point) through the lever
    // arm; velocity zero at rest, otherwise from the first GNSS epochs.
    let q_nb = quat_from_euler(&euler);
    let (mut lat, mut lon, mut height) = crate::geometry::point_position(
        first.lat,
        first.lon,
        first.height,
        &dcm_from_quat(&q_nb),
        &(-cfg.filter.lever_arm_b),
    );
    let (mut v_n, mut v_sd) = (Vector3::zeros(), Vector3::repeat(STATIC_VELOCITY_SD_MPS));
    let mut pos_sd = first.sd_neu;
    if !at_rest {
        // The next GNSS epoch in the direction of the pass, at least 0.5 s away.
        let second = if backward {
            inside.iter().rev().find(|g| first.time - g.time >= 0.5)
        } else {
            inside.iter().find(|g| g.time - first.time >= 0.5)
        }
        .ok_or_else(|| CoreError::InvalidParameter {
            name: "gnss",
            reason: "moving start: needs two GNSS epochs at least 0.5 s apart (without GNSS, start in a rest)".into(),
        })?;
        let (m, n) = radii(first.lat);
        let dt = second.time - first.time;
        v_n = Vector3::new(
            (second.lat - first.lat) * (m + first.height) / dt,
            (second.lon - first.lon) * (n + first.height) * first.lat.cos() / dt,
            -(second.height - first.height) / dt,
        );
        v_sd = (first.sd_neu + second.sd_neu) / dt.abs() + Vector3::repeat(0.5);
    }
    // Bring the position from the GNSS epoch to the start of the pass.
    let back = first.time - t_start;
    let (m, n) = radii(lat);
    lat -= v_n.x * back / (m + height);
    lon -= v_n.y * back / ((n + height) * lat.cos());
    height += v_n.z * back;
    pos_sd += v_sd * back.abs();
    let initial = NavState {
        time: t_start,
        lat,
        lon,
        height,
        v_n,
        q_nb,
    };
    // After a static alignment, the attitude error is the biases seen through gravity and
    // earth rate: where the layout has bias blocks, that part goes into correlations and
    // only the white-noise part stays independent.
    let mut coupling = None;
    if let (AttitudeInit::InMotion(sensor, _), Some(c)) = (attitude, coarse) {
        // Levelled in the rest: the tilt error is the accelerometer bias over gravity; the
        // heading (from the course) is independent of the biases.
        let g = crate::earth::normal_gravity(first.lat, first.height);
        if layout.offset(crate::error_model::BlockKind::AccelBias).is_some() {
            let (mut a_acc, _) = crate::alignment::alignment_coupling(&dcm_from_quat(&q_nb), first.lat, g);
            a_acc.set_row(2, &nalgebra::RowVector3::zeros());
            coupling = Some((a_acc, nalgebra::Matrix3::zeros()));
            let span = c.interval.1 - c.interval.0;
            let tilt_noise = sensor.velocity_random_walk / span.sqrt() / g;
            sd_euler.x = tilt_noise;
            sd_euler.y = tilt_noise;
        }
    }
    if let (AttitudeInit::Static(sensor), Some(c)) = (attitude, coarse) {
        let g = crate::earth::normal_gravity(first.lat, first.height);
        let span = c.interval.1 - c.interval.0;
        let has_acc = layout.offset(crate::error_model::BlockKind::AccelBias).is_some();
        let has_gyr = layout.offset(crate::error_model::BlockKind::GyroDrift).is_some();
        if has_acc && has_gyr {
            coupling = Some(crate::alignment::alignment_coupling(
                &dcm_from_quat(&q_nb),
                first.lat,
                g,
            ));
            let tilt_noise = sensor.velocity_random_walk / span.sqrt() / g;
            let heading_noise = sensor.angle_random_walk / span.sqrt() / (crate::earth::OMEGA_IE * first.lat.cos());
            sd_euler = Vector3::new(tilt_noise, tilt_noise, heading_noise);
        }
    }
    let init_sd = InitialUncertainty {
        position_m: pos_sd,
        velocity_mps: v_sd,
        // Tilt errors about north and east, heading error about down.
        attitude_rad: Vector3::new(sd_euler.x.max(sd_euler.y), sd_euler.x.max(sd_euler.y), sd_euler.z),
        alignment_coupling: coupling,
        gyro_drift: drift.map(|d| (d.drift, d.sd)),
        position_from_antenna: Some(dcm_from_quat(&q_nb)),
    };
    let mut fcfg = cfg.filter.clone();
    fcfg.static_intervals = intervals.clone();
    let method = match attitude {
        AttitudeInit::Static(_) => AlignmentMethod::Static,
        AttitudeInit::InMotion(..) if dual_antenna.is_some() => AlignmentMethod::DualAntenna,
        AttitudeInit::InMotion(..) => AlignmentMethod::InMotion,
        _ => AlignmentMethod::Given,
    };
    Ok(Prepared {
        direction,
        method,
        motion,
        rest: if at_rest { start_rest(window) } else { None },
        gnss_outside: gnss.len() - inside.len(),
        inside,
        vel,
        heading,
        baro: aiding.baro.epochs.to_vec(),
        baro_interval_s: aiding.baro.interval_s,
        ranges: aiding.ranges,
        intervals,
        initial,
        init_sd,
        coarse,
        fcfg,
    })
}

/// Forward pass, reverse pass and their smoothed combination.
#[derive(Debug, Clone)]
pub struct SmoothedOutput {
    /// The forward pass.
    pub forward: ProcessOutput,
    /// The reverse pass.
    pub reverse: ProcessOutput,
    /// The smoothed solution at the output epochs.
    pub smoothed: Vec<Epoch>,
    /// The most bytes of stored pass states that waited in the temporary file.
    pub spilled_bytes: usize,
}

/// Runs both passes and combines them ([`crate::smoother`]); the smoothed solution at
/// every IMU epoch also goes to `solution`, when given, and both passes report to
/// `progress`. Both passes are prepared (static periods, alignments) before either runs,
/// so a record without a final rest is refused at once. With
/// [`SmootherSettings::concurrent`] the passes run at once on two threads, each storing
/// its half of the record and combining the other half with the other pass's store:
/// the same numbers as one after the other.
pub fn process_smoothed(
    layout: &StateLayout,
    cfg: &ProcessConfig,
    imu: &[ImuSample],
    gnss: &[GnssPosition],
    aiding: Aiding<'_>,
    solution: Option<&mut dyn SplitSolution>,
    progress: Option<&mut dyn Progress>,
) -> Result<SmoothedOutput, CoreError> {
    let pf = prepare(Direction::Forward, layout, cfg, imu, gnss, aiding, None)?;
    let pb = prepare(Direction::Backward, layout, cfg, imu, gnss, aiding, Some(&pf.intervals))?;
    with_states!(
        layout.capacity(),
        smoothed(layout, imu, pf, pb, cfg.smoother, solution, progress)
    )
}

/// Whether the passes run at once (a record of a few epochs runs them one after the other).
fn runs_concurrently(n: usize, concurrent: bool) -> bool {
    concurrent && n >= 4
}

/// What one pass thread brings back: its innovations and its sink.
type PassResult<'a, const N: usize> = Result<(Innovations, PassHalf<'a, N>), CoreError>;

/// Runs a pass on its own thread's sink ([`PassHalf::run`]: however it ends, the other
/// pass at `meeting` is told).
fn run_half<'a, const N: usize>(
    p: &Prepared<'_>,
    layout: &StateLayout,
    imu: &[ImuSample],
    sink: PassHalf<'a, N>,
    meeting: &Meeting<N>,
) -> PassResult<'a, N> {
    sink.run(meeting, |s| p.run::<N, _>(layout, imu, s, None))
}

/// A thread's panic as gnssins' own error: what panicked and the panic's message.
pub fn panic_error(what: &str, payload: &(dyn std::any::Any + Send)) -> CoreError {
    let message = payload
        .downcast_ref::<&str>()
        .copied()
        .or_else(|| payload.downcast_ref::<String>().map(String::as_str))
        .unwrap_or("no message");
    CoreError::Internal(format!("{what} panicked: {message}"))
}

/// The result of a pass thread, a panic as an error.
fn joined<'a, const N: usize>(h: std::thread::ScopedJoinHandle<'_, PassResult<'a, N>>) -> PassResult<'a, N> {
    h.join()
        .unwrap_or_else(|p| Err(panic_error("a filter pass", p.as_ref())))
}

/// The combination a combining thread brings back (none without one), a panic as an error.
fn combined<const N: usize>(h: Option<std::thread::ScopedJoinHandle<'_, CombinerResult<N>>>) -> CombinerResult<N> {
    h.map_or(Ok(None), |h| {
        h.join()
            .unwrap_or_else(|p| Err(panic_error("a combining thread", p.as_ref())))
    })
}

/// What a combining thread brings back: the combination, if its pass reached the meeting.
type CombinerResult<const N: usize> = Result<Option<Merge<N>>, CoreError>;

fn smoothed<const N: usize>(
    layout: &StateLayout,
    imu: &[ImuSample],
    pf: Prepared<'_>,
    pb: Prepared<'_>,
    settings: SmootherSettings,
    solution: Option<&mut dyn SplitSolution>,
    mut progress: Option<&mut dyn Progress>,
) -> Result<SmoothedOutput, CoreError> {
    let n = imu.len();
    let concurrent = runs_concurrently(n, settings.concurrent);
    let stop = AtomicBool::new(false);
    let (done_f, done_b) = (AtomicUsize::new(0), AtomicUsize::new(0));
    let control_f = Control {
        stop: &stop,
        done: &done_f,
        total: n,
    };
    let control_b = Control {
        stop: &stop,
        done: &done_b,
        total: n,
    };
    let dec = pf.fcfg.decimation;
    let meeting = Meeting::<N>::new(n, solution.is_some());
    // The combinations, the reverse pass's part (the epochs below the meeting) first.
    let (inn_f, own_f, inn_b, own_b, merges) = if !concurrent {
        // One after the other: the forward pass stores every epoch, the reverse pass
        // combines every epoch with it; the solution's upper part is empty.
        let (lower, upper) = match solution {
            Some(s) => {
                let [a, b] = s.split(n)?;
                (Some(a), Some(b))
            }
            None => (None, None),
        };
        let store = PassStore::<N>::new(0, true, settings.memory_bytes);
        let mut fwd = PassHalf::storing(layout, true, Decimated::new(n, dec), store, n, None, control_f);
        let inn_f = pf.run::<N, _>(
            layout,
            imu,
            &mut fwd,
            progress.as_mut().map(|p| &mut **p as &mut dyn Progress),
        )?;
        let (own_f, store, _) = fwd.into_parts();
        let store = store.expect("a pass without a hand-over keeps its store");
        let merge = Merge::new(store, false, Decimated::new(n, dec), lower);
        let mut rev = PassHalf::merging(layout, false, Decimated::new(n, dec), merge, control_b);
        let inn_b = pb.run::<N, _>(layout, imu, &mut rev, progress)?;
        if let Some(mut empty) = upper {
            empty.finish()?;
        }
        let (own_b, _, merge_b) = rev.into_parts();
        (inn_f, own_f, inn_b, own_b, vec![merge_b])
    } else {
        let half = settings.memory_bytes / 2;
        let handover = || Handover {
            meeting: &meeting,
            smoothed: Decimated::new(n, dec),
        };
        // With a solution sink every epoch costs a full combination: each pass hands its
        // epochs to a combining thread from the meeting on (the pass that finishes first
        // then leaves its core to the other's combination).
        let (off_f, comb_f) = solution.is_some().then(offload::<N>).unzip();
        let (off_b, comb_b) = solution.is_some().then(offload::<N>).unzip();
        let fwd = PassHalf::storing(
            layout,
            true,
            Decimated::new(n, dec),
            PassStore::new(0, true, half),
            0,
            Some(handover()),
            control_f,
        )
        .offloading(off_f);
        let rev = PassHalf::storing(
            layout,
            false,
            Decimated::new(n, dec),
            PassStore::new(n - 1, false, half),
            n,
            Some(handover()),
            control_b,
        )
        .offloading(off_b);
        let mut solution = solution;
        let ((inn_f, fwd, comb_f), (inn_b, rev, comb_b)) = std::thread::scope(|scope| -> Result<_, CoreError> {
            let (pf, pb, meeting) = (&pf, &pb, &meeting);
            // A panic on this thread must not leave a pass waiting for its split.
            let _release = meeting.release_on_panic(Some(&stop));
            let cf = comb_f.map(|c| scope.spawn(move || c.run(layout, imu, meeting)));
            let cb = comb_b.map(|c| scope.spawn(move || c.run(layout, imu, meeting)));
            let hf = scope.spawn(move || run_half(pf, layout, imu, fwd, meeting));
            let hb = scope.spawn(move || run_half(pb, layout, imu, rev, meeting));
            let mut interrupted = None;
            let mut shown = (usize::MAX, usize::MAX);
            while !(hf.is_finished() && hb.is_finished()) {
                // Sleeps 20 ms, or less when the passes meet: the solution sink is split
                // there, on this thread.
                if let Some(k) = meeting.split_request(std::time::Duration::from_millis(20)) {
                    match solution.as_deref_mut().map(|s| s.split(k)) {
                        Some(Ok(parts)) => meeting.provide(parts),
                        Some(Err(e)) => {
                            meeting.fail();
                            interrupted.get_or_insert(e);
                        }
                        None => unreachable!("a split is asked only of a sink"),
                    }
                }
                let now = (done_f.load(Ordering::Relaxed), done_b.load(Ordering::Relaxed));
                if let (Some(p), None) = (progress.as_deref_mut(), &interrupted) {
                    if now != shown {
                        shown = now;
                        let r = p
                            .advance(Direction::Forward, now.0, n)
                            .and_then(|_| p.advance(Direction::Backward, now.1, n));
                        if let Err(e) = r {
                            stop.store(true, Ordering::Relaxed);
                            meeting.fail();
                            interrupted = Some(e);
                        }
                    }
                }
            }
            let (a, b) = (joined(hf), joined(hb));
            let (ca, cb) = (combined(cf), combined(cb));
            if let Some(e) = interrupted {
                return Err(e);
            }
            if let Some(p) = progress {
                p.advance(Direction::Forward, n, n)?;
                p.advance(Direction::Backward, n, n)?;
            }
            match (a, b, ca, cb) {
                (Ok((ia, fa)), Ok((ib, fb)), Ok(ma), Ok(mb)) => Ok(((ia, fa, ma), (ib, fb, mb))),
                // A thread's own error, not another's knock-on "ended early".
                (a, b, ca, cb) => {
                    let mut errors: Vec<CoreError> =
                        [a.err(), b.err(), ca.err(), cb.err()].into_iter().flatten().collect();
                    let own = errors.iter().position(|e| !is_knock_on(e)).unwrap_or(0);
                    Err(errors.swap_remove(own))
                }
            }
        })?;
        let (own_f, _, merge_f) = fwd.into_parts();
        let (own_b, _, merge_b) = rev.into_parts();
        (inn_f, own_f, inn_b, own_b, vec![merge_b.or(comb_b), merge_f.or(comb_f)])
    };
    let mut spilled_bytes = 0;
    let mut smoothed = Vec::new();
    for merge in merges {
        let mut merge = merge.ok_or_else(|| CoreError::Output("a pass did not reach the meeting".into()))?;
        if !merge.is_complete() {
            return Err(CoreError::InvalidParameter {
                name: "smoother",
                reason: "the passes did not cover the record".into(),
            });
        }
        merge.finish_solution()?;
        spilled_bytes += merge.peak_spilled_bytes();
        smoothed.extend(merge.smoothed.into_epochs());
    }
    Ok(SmoothedOutput {
        forward: pf.finish(layout.dim(), own_f.into_epochs(), inn_f),
        reverse: pb.finish(layout.dim(), own_b.into_epochs(), inn_b),
        smoothed,
        spilled_bytes,
    })
}
