//! Flight profiles as smooth, analytic functions of time.
//!
//! Every channel (speed, heading rate, climb rate, attitude offsets) is a sum of steps
//! shaped by the septic smoothstep `S(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7`, whose first
//! three derivatives vanish at both ends: speed, heading and height are C^3, so
//! accelerations and angular rates are smooth and the IMU increments can be integrated
//! to machine precision by Gauss-Legendre quadrature. Heading and height are the exact
//! integrals of the heading-rate and climb-rate channels (piecewise polynomials).

use crate::CoreError;
use nalgebra::Vector3;

/// Coefficients of a piecewise polynomial segment: degree up to 8 (an integrated septic).
const NCOEF: usize = 9;
/// Septic smoothstep `S(u) = sum SMOOTHSTEP[i] u^i`, C^3 at both ends.
const SMOOTHSTEP: [f64; 8] = [0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0];
/// Peak of `S'(u)` (at u = 1/2): the peak rate of a step is `SMOOTHSTEP_PEAK_SLOPE * delta / T`.
pub const SMOOTHSTEP_PEAK_SLOPE: f64 = 35.0 / 16.0;

/// Standard gravity (m/s^2), BIPM SI Brochure (9th ed.), used only to shape the profile
/// (bank of a coordinated turn, pitch while accelerating), never in navigation.
pub const STANDARD_GRAVITY: f64 = 9.806_65;

/// A C^3 piecewise polynomial of time with value and first two derivatives.
#[derive(Debug, Clone)]
pub struct PiecewisePoly {
    starts: Vec<f64>,
    coeffs: Vec<[f64; NCOEF]>,
}

impl PiecewisePoly {
    /// A constant.
    pub fn constant(value: f64) -> Self {
        let mut c = [0.0; NCOEF];
        c[0] = value;
        Self {
            starts: vec![f64::NEG_INFINITY],
            coeffs: vec![c],
        }
    }

    /// Value and first two derivatives at `t`.
    #[inline]
    pub fn eval(&self, t: f64) -> [f64; 3] {
        let j = self.starts.partition_point(|&s| s <= t).saturating_sub(1);
        self.eval_segment(j, t)
    }

    /// Segment `j` evaluated at `t`. Segment 0 starts at minus infinity and is at most
    /// linear, in `t` itself; the others are polynomials in `t - start`.
    #[inline]
    fn eval_segment(&self, j: usize, t: f64) -> [f64; 3] {
        let c = &self.coeffs[j];
        if j == 0 {
            return [c[0] + c[1] * t, c[1], 0.0];
        }
        let tau = t - self.starts[j];
        let (mut v, mut d1, mut d2) = (0.0, 0.0, 0.0);
        for &ci in c.iter().rev() {
            d2 = d2 * tau + 2.0 * d1;
            d1 = d1 * tau + v;
            v = v * tau + ci;
        }
        [v, d1, d2]
    }

    fn last_start(&self) -> f64 {
        *self.starts.last().unwrap_or(&f64::NEG_INFINITY)
    }

    /// Adds a smooth step of size `delta` from `start` over `duration` (s). Steps of one
    /// channel must not overlap and must come in time order; only a constant (not a
    /// linear) tail can take a step.
    pub fn step(mut self, start: f64, duration: f64, delta: f64) -> Result<Self, CoreError> {
        if duration <= 0.0 || start < self.last_start() {
            return Err(CoreError::InvalidParameter {
                name: "profile",
                reason: format!("step at {start} s over {duration} s overlaps the previous one"),
            });
        }
        let [v0, slope, _] = self.eval(start);
        if slope != 0.0 {
            return Err(CoreError::InvalidParameter {
                name: "profile",
                reason: "a step needs a constant channel".into(),
            });
        }
        let mut c = [0.0; NCOEF];
        for (i, s) in SMOOTHSTEP.iter().enumerate() {
            c[i] = delta * s / duration.powi(i as i32);
        }
        c[0] += v0;
        self.starts.push(start);
        self.coeffs.push(c);
        let mut tail = [0.0; NCOEF];
        tail[0] = v0 + delta;
        self.starts.push(start + duration);
        self.coeffs.push(tail);
        Ok(self)
    }

    /// The integral of this channel over time, equal to `initial` at `t0`.
    pub fn integrate(&self, t0: f64, initial: f64) -> Self {
        // Integral segment by segment, continuous at each segment start; the leading
        // segment (from -inf) is constant, so its integral is linear in t.
        let mut out = Self {
            starts: self.starts.clone(),
            coeffs: Vec::with_capacity(self.coeffs.len()),
        };
        let c0 = self.coeffs[0][0];
        let mut lead = [0.0; NCOEF];
        lead[1] = c0;
        lead[0] = initial - c0 * t0;
        out.coeffs.push(lead);
        for j in 1..self.coeffs.len() {
            let mut c = [0.0; NCOEF];
            for i in 0..NCOEF - 1 {
                c[i + 1] = self.coeffs[j][i] / (i as f64 + 1.0);
            }
            debug_assert!(self.coeffs[j][NCOEF - 1] == 0.0, "integral would exceed degree 8");
            // Continuity: the integral's value where the previous segment ends.
            c[0] = out.eval_segment(j - 1, self.starts[j])[0];
            out.coeffs.push(c);
        }
        out
    }
}

/// What moves: the helicopter of the paper, a fixed-wing aircraft, a car on a flat road,
/// a walker carrying the IMU in the hand, or a multicopter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Vehicle {
    /// The survey flight: coordinated turns, nose down while accelerating.
    Helicopter,
    /// A car at the take-off height: 180-degree turns at the lateral acceleration
    /// `g tan(bank)`, a slow-down to half speed in the middle of every line; its body
    /// slips by `slip` per m/s^2 of lateral acceleration (the body heading is the path's
    /// minus `slip a_y`) and pitches by `pitch` per m/s^2 along the track (rad per m/s^2),
    /// the effects [`crate::measurements::nhc`] models.
    Car {
        /// Tyre slip angle per lateral acceleration (rad per m/s^2).
        slip_rad_per_mps2: f64,
        /// Suspension pitch per along-track acceleration (rad per m/s^2).
        pitch_rad_per_mps2: f64,
    },
    /// A walk with the IMU in the hand, at the take-off height: lines at `speed_mps`
    /// joined by tight 180-degree turns, a stop in the middle of each line long enough,
    /// the step's bounce and sway and the hand's swing while walking ([`Gait`]) and the
    /// hand's tremor throughout; the parked roll and pitch are the hand's tilt.
    Pedestrian,
    /// A multicopter: vertical climb to `survey_height_m`, lines at `speed_mps` (tilted
    /// into its accelerations), at each line's end a stop, a climb or descent of
    /// [`MULTICOPTER_STEP_HEIGHT_M`] and a 180-degree yaw in the hover, vertical descent.
    Multicopter,
    /// A fixed-wing survey aircraft: a take-off roll on the runway to `speed_mps`,
    /// lift-off halfway through it (rotation to [`WING_TRIM_RAD`] above the flight
    /// path), climb to `survey_height_m`, lines joined by coordinated 180-degree turns,
    /// an approach slowing to [`WING_APPROACH_SHARE`] of the speed, touch-down, roll-out
    /// and rest. Its heading is the path's and its pitch is the flight path's angle plus
    /// the trim, so, unlike a rotorcraft, it does not tilt into its accelerations; in a
    /// turn the bank `phi` moves the trim's share of the velocity sideways in the body
    /// (a slip of `asin(sin trim sin phi)`, 1 deg at 20 deg of bank).
    FixedWing,
}

/// The walker's gait and hand (SI): amplitudes of the oscillations that ride on the
/// walk's path, scaled by the speed over the walking speed (none standing), and of the
/// hand's tremor, present throughout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gait {
    /// Step frequency (Hz).
    pub step_hz: f64,
    /// Vertical bounce at the step frequency (m).
    pub bounce_m: f64,
    /// Side-to-side sway at half the step frequency (one cycle per two steps) (m).
    pub sway_m: f64,
    /// The hand's swing: roll and heading at half the step frequency, pitch at the step
    /// frequency (rad).
    pub swing_rad: [f64; 3],
    /// Tremor frequency (Hz), its attitude (rad, each axis) and position (m, each axis)
    /// amplitudes.
    pub tremor_hz: f64,
    /// Attitude amplitude of the tremor per axis (rad).
    pub tremor_rad: f64,
    /// Position amplitude of the tremor per axis (m).
    pub tremor_m: f64,
}

/// Phases (rad) of the hand's swing (roll, pitch, heading) and of the tremor's attitude
/// and position axes: the axes must not move in step.
const SWING_PHASE: [f64; 3] = [0.7, 1.3, 2.0];
const TREMOR_PHASE_ATTITUDE: [f64; 3] = [0.5, 2.6, 4.7];
const TREMOR_PHASE_POSITION: [f64; 3] = [0.0, 2.1, 4.2];

impl Gait {
    /// The walk's kinematics `k` with the gait added at time `t`, `envelope` being the
    /// speed over the walking speed and its first two derivatives: each oscillation is
    /// `a e(t) sin(w t + p)`, differentiated exactly; the tremor's amplitude is constant.
    fn apply(&self, mut k: Kinematics, t: f64, envelope: [f64; 3]) -> Kinematics {
        let [e, de, dde] = envelope;
        let w = 2.0 * std::f64::consts::PI * self.step_hz;
        // Value, first and second derivative of a e(t) sin(om t + p).
        let osc = |a: f64, om: f64, p: f64| {
            let (s, c) = (om * t + p).sin_cos();
            [
                a * e * s,
                a * (de * s + e * om * c),
                a * (dde * s + 2.0 * de * om * c - e * om * om * s),
            ]
        };
        let [z, dz, ddz] = osc(self.bounce_m, w, 0.0);
        let [_, vl, al] = osc(self.sway_m, 0.5 * w, 0.0);
        // The sway across the path: along (-sin psi, cos psi), psi the path's heading.
        let (psi, dpsi) = (k.euler.z, k.euler_rate.z);
        let (sp, cp) = psi.sin_cos();
        k.v_n.x -= vl * sp;
        k.v_n.y += vl * cp;
        k.a_n.x -= al * sp + vl * dpsi * cp;
        k.a_n.y += al * cp - vl * dpsi * sp;
        k.height_rel += z;
        k.v_n.z -= dz;
        k.a_n.z -= ddz;
        let om = [0.5 * w, w, 0.5 * w];
        for i in 0..3 {
            let [x, dx, _] = osc(self.swing_rad[i], om[i], SWING_PHASE[i]);
            k.euler[i] += x;
            k.euler_rate[i] += dx;
        }
        let wt = 2.0 * std::f64::consts::PI * self.tremor_hz;
        for i in 0..3 {
            let (s, c) = (wt * t + TREMOR_PHASE_ATTITUDE[i]).sin_cos();
            k.euler[i] += self.tremor_rad * s;
            k.euler_rate[i] += self.tremor_rad * wt * c;
            let (s, c) = (wt * t + TREMOR_PHASE_POSITION[i]).sin_cos();
            // North, east, down offsets of the hand.
            k.v_n[i] += self.tremor_m * wt * c;
            k.a_n[i] -= self.tremor_m * wt * wt * s;
            if i == 2 {
                k.height_rel -= self.tremor_m * s;
            }
        }
        k
    }
}

/// A hand-held walk: 1.9 steps per second, 2 cm of bounce, 2.5 cm of sway, the hand
/// swinging 2 / 1.5 / 2.5 deg in roll / pitch / heading, a 7.3 Hz tremor of 0.01 deg and
/// 0.05 mm.
pub const HAND_HELD: Gait = Gait {
    step_hz: 1.9,
    bounce_m: 0.02,
    sway_m: 0.025,
    swing_rad: [0.034_906_585, 0.026_179_939, 0.043_633_231],
    tremor_hz: 7.3,
    tremor_rad: 1.745_329_252e-4,
    tremor_m: 5e-5,
};

/// Parameters of the survey flight or drive (SI units).
#[derive(Debug, Clone, PartialEq)]
pub struct SurveyProfileConfig {
    /// The vehicle and its pattern.
    pub vehicle: Vehicle,
    /// Length of the whole flight, rest periods included (s).
    pub duration_s: f64,
    /// Rest on the ground at the start and at the end (s).
    pub rest_s: f64,
    /// Ground speed along the survey lines (m/s).
    pub speed_mps: f64,
    /// Peak bank angle in the 180-degree turns (rad).
    pub bank_rad: f64,
    /// Flying height above the take-off point (m).
    pub survey_height_m: f64,
    /// Nominal duration of one straight survey line (s); adjusted so that the lines fill
    /// the flight exactly.
    pub line_s: f64,
    /// Heading on the ground and along the first line (rad).
    pub initial_heading_rad: f64,
    /// Roll and pitch while parked before take-off (rad).
    pub ground_roll_rad: f64,
    /// Pitch while parked before take-off (rad).
    pub ground_pitch_rad: f64,
}

impl Default for SurveyProfileConfig {
    fn default() -> Self {
        Self {
            vehicle: Vehicle::Helicopter,
            duration_s: 7200.0,
            rest_s: 600.0,
            speed_mps: 50.0,
            bank_rad: 25f64.to_radians(),
            survey_height_m: 300.0,
            line_s: 300.0,
            initial_heading_rad: 20f64.to_radians(),
            ground_roll_rad: 0.4f64.to_radians(),
            ground_pitch_rad: 1.5f64.to_radians(),
        }
    }
}

impl SurveyProfileConfig {
    /// The hand-held walk of `gnssins.sim.VEHICLE_DEFAULTS["pedestrian"]`: 300 s with
    /// 20 s rests, 1.3 m/s, turns at `g tan(10 deg)`, lines of 25 s, the hand tilted
    /// 3 / -12 deg.
    pub fn walk() -> Self {
        Self {
            vehicle: Vehicle::Pedestrian,
            duration_s: 300.0,
            rest_s: 20.0,
            speed_mps: 1.3,
            bank_rad: 10f64.to_radians(),
            line_s: 25.0,
            ground_roll_rad: 3f64.to_radians(),
            ground_pitch_rad: -12f64.to_radians(),
            ..Self::default()
        }
    }

    /// The fixed wing of `gnssins.sim.VEHICLE_DEFAULTS["fixed-wing"]`: 1200 s with 120 s
    /// rests, lines of 150 s at 60 m/s, 500 m up, banking 20 deg, parked at 0.3 / 1 deg.
    pub fn fixed_wing() -> Self {
        Self {
            vehicle: Vehicle::FixedWing,
            duration_s: 1200.0,
            rest_s: 120.0,
            speed_mps: 60.0,
            bank_rad: 20f64.to_radians(),
            survey_height_m: 500.0,
            line_s: 150.0,
            ground_roll_rad: 0.3f64.to_radians(),
            ground_pitch_rad: 1f64.to_radians(),
            ..Self::default()
        }
    }

    /// The multicopter of `gnssins.sim.VEHICLE_DEFAULTS["multicopter"]`: 600 s with 30 s
    /// rests, lines of 60 s at 10 m/s, 40 m up, the IMU tilted 0.3 / -0.5 deg.
    pub fn multicopter() -> Self {
        Self {
            vehicle: Vehicle::Multicopter,
            duration_s: 600.0,
            rest_s: 30.0,
            speed_mps: 10.0,
            survey_height_m: 40.0,
            line_s: 60.0,
            ground_roll_rad: 0.3f64.to_radians(),
            ground_pitch_rad: -0.5f64.to_radians(),
            ..Self::default()
        }
    }
}

/// Lift-off: vertical climb to hover height (m) at this climb rate (m/s).
const HOVER_HEIGHT_M: f64 = 20.0;
const HOVER_CLIMB_RATE_MPS: f64 = 2.0;
/// Climb and descent rate between hover and survey height (m/s).
const CRUISE_CLIMB_RATE_MPS: f64 = 5.0;
/// Duration of a climb-rate step, of an attitude-offset step (s).
const CLIMB_STEP_S: f64 = 4.0;
const ATTITUDE_STEP_S: f64 = 4.0;
/// Duration of the acceleration to (and deceleration from) survey speed (s).
const SPEED_STEP_S: f64 = 60.0;
/// Duration of the roll-in and roll-out of a turn (s).
const TURN_ROLL_S: f64 = 8.0;
/// Shortest time from the end of the rest to the first survey line, and from the last
/// line to the start of the final rest (s); longer when the climb to survey height takes
/// longer.
const TAKEOFF_S: f64 = 90.0;
const LANDING_S: f64 = 90.0;
/// Start of the acceleration and cruise climb after the end of the rest (s): lift-off and
/// hover climb take 20 s.
const TRANSITION_START_S: f64 = 20.0;
/// Hover at 20 m between the descent to it and the vertical descent (s).
const HOVER_BEFORE_LANDING_S: f64 = 6.0;
/// Time the helicopter settles on the ground before the final rest starts (s).
const SETTLE_S: f64 = 2.0;
/// Shortest survey line the profile accepts (s).
const MIN_LINE_S: f64 = 10.0;
/// Roll and pitch the helicopter settles to after landing, minus those before take-off
/// (rad): the final rest differs from the first, as on a real apron.
const LANDING_ATTITUDE_CHANGE_RAD: [f64; 2] = [-0.0105, -0.0087];
/// The timing of a pattern on the ground (s): a pause after the rest, speeding up from
/// it and stopping into the final one, the turn-in and turn-out, and the slow-down in
/// the middle of a line (by `slow_share` of the speed and up again, the lower speed held
/// in between; only on lines long enough for it and a margin of the same length at
/// either end).
struct GroundTiming {
    pause_s: f64,
    speed_step_s: f64,
    turn_in_s: f64,
    slow_step_s: f64,
    slow_hold_s: f64,
    slow_share: f64,
}

/// The car: 2 s of pause, 8 s to speed, 3 s turn-in, braking to half speed over 5 s and
/// holding it for 4 s.
const CAR_TIMING: GroundTiming = GroundTiming {
    pause_s: 2.0,
    speed_step_s: 8.0,
    turn_in_s: 3.0,
    slow_step_s: 5.0,
    slow_hold_s: 4.0,
    slow_share: 0.5,
};

/// The walker: walking off and stopping in 2 s, 1 s turn-in, a stop in the middle of a
/// line (1.5 s slowing down, 3 s standing, 1.5 s walking off).
const WALK_TIMING: GroundTiming = GroundTiming {
    pause_s: 0.0,
    speed_step_s: 2.0,
    turn_in_s: 1.0,
    slow_step_s: 1.5,
    slow_hold_s: 3.0,
    slow_share: 1.0,
};
/// The multicopter: climb and descent rate (m/s) and the step of its climb-rate channel
/// (s); the acceleration to and from line speed (s), each hover (s), the yaw (s, its
/// rate ramping up for half of it and down for the other half); the height it climbs at
/// every other line's end and descends at the others (m).
const MULTICOPTER_CLIMB_RATE_MPS: f64 = 2.0;
const MULTICOPTER_CLIMB_STEP_S: f64 = 2.0;
const MULTICOPTER_SPEED_STEP_S: f64 = 6.0;
const MULTICOPTER_HOVER_S: f64 = 2.0;
const MULTICOPTER_YAW_S: f64 = 4.0;
/// The height a multicopter climbs or descends between two lines (m).
pub const MULTICOPTER_STEP_HEIGHT_M: f64 = 10.0;

/// The fixed wing: the take-off roll from rest to `speed_mps` (s), lifting off halfway
/// through it; the rotation to trim before lift-off and the lowering of the nose after
/// touch-down (s); climb and descent rates (m/s) and the steps of the climb-rate channel
/// (s); the slow-down to the approach speed (s), started with the descent; the roll-out
/// from the approach speed to rest (s); the level flight between the climb's end (or the
/// end of the take-off roll) and the first line (s).
const WING_ROLL_S: f64 = 40.0;
const WING_ROTATION_S: f64 = 4.0;
const WING_CLIMB_RATE_MPS: f64 = 4.0;
const WING_DESCENT_RATE_MPS: f64 = 3.0;
const WING_CLIMB_STEP_S: f64 = 8.0;
const WING_SLOW_S: f64 = 60.0;
const WING_ROLLOUT_S: f64 = 30.0;
const WING_LEVEL_S: f64 = 10.0;
/// The fixed wing's pitch above its flight path in the air (its trim angle of attack,
/// rad), 3 deg.
pub const WING_TRIM_RAD: f64 = 0.052_359_878;
/// The fixed wing's approach and touch-down speed as a share of `speed_mps`.
pub const WING_APPROACH_SHARE: f64 = 0.6;
/// The fixed wing's lowest survey height (m): the climb and the descent each need more
/// than their two steps.
const WING_MIN_HEIGHT_M: f64 = 50.0;

/// The `i`-th turn of a lawn-mower pattern (left after even lines, right after odd ones)
/// added to the heading-rate channel `ch`: from `start` the rate ramps to `rate` over
/// `ramp_s`, holds for `hold_s` and ramps back.
fn alternating_turn(
    ch: PiecewisePoly,
    i: usize,
    start: f64,
    ramp_s: f64,
    hold_s: f64,
    rate: f64,
) -> Result<PiecewisePoly, CoreError> {
    let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
    ch.step(start, ramp_s, sign * rate)?
        .step(start + hold_s + ramp_s, ramp_s, -sign * rate)
}

/// A flight's survey lines: the heading-rate channel of their turns, each line's start
/// and end, and the end of the last one (s).
struct FlightLines {
    turn_rate: PiecewisePoly,
    lines: Vec<(f64, f64)>,
    end: f64,
}

/// The lines of a flight from `first`: `n` lines of `line` s joined by alternating
/// coordinated turns ([`turn_timing`]'s rate, hold and whole turn, [`TURN_ROLL_S`] roll-in).
fn flight_lines(
    first: f64,
    n: usize,
    line: f64,
    (rate, hold, turn_s): (f64, f64, f64),
) -> Result<FlightLines, CoreError> {
    let mut turn_rate = PiecewisePoly::constant(0.0);
    let mut lines = Vec::with_capacity(n);
    let mut t = first;
    for i in 0..n {
        lines.push((t, t + line));
        t += line;
        if i + 1 < n {
            turn_rate = alternating_turn(turn_rate, i, t, TURN_ROLL_S, hold, rate)?;
            t += turn_s;
        }
    }
    Ok(FlightLines {
        turn_rate,
        lines,
        end: t,
    })
}

/// The roll and pitch offsets stepped at `touch` over `duration` from `from` (roll,
/// pitch: the flying ones) to the parked attitude after landing (the parked one plus
/// [`LANDING_ATTITUDE_CHANGE_RAD`]).
fn settle(
    cfg: &SurveyProfileConfig,
    (roll, pitch): (PiecewisePoly, PiecewisePoly),
    touch: f64,
    duration: f64,
    from: [f64; 2],
) -> Result<(PiecewisePoly, PiecewisePoly), CoreError> {
    let parked = [cfg.ground_roll_rad, cfg.ground_pitch_rad];
    Ok((
        roll.step(touch, duration, parked[0] + LANDING_ATTITUDE_CHANGE_RAD[0] - from[0])?,
        pitch.step(touch, duration, parked[1] + LANDING_ATTITUDE_CHANGE_RAD[1] - from[1])?,
    ))
}

/// The 180-degree turns at the lateral acceleration `g tan(bank)`: the turn rate, how
/// long it is held between the ramps of `ramp_s` (heading change = rate x (hold + ramp)
/// = pi) and the whole turn; refused when the ramps alone would turn further.
fn turn_timing(cfg: &SurveyProfileConfig, ramp_s: f64, ramp: &str) -> Result<(f64, f64, f64), CoreError> {
    let rate = STANDARD_GRAVITY * cfg.bank_rad.tan() / cfg.speed_mps;
    let hold = std::f64::consts::PI / rate - ramp_s;
    if hold < 0.0 {
        return Err(CoreError::InvalidParameter {
            name: "bank",
            reason: format!("turns too tight for the {ramp} time"),
        });
    }
    Ok((rate, hold, hold + 2.0 * ramp_s))
}

/// The number of lines and their length, near `line_s`, that fill the time the rests
/// and `ends_s` (before the first line, after the last) leave, with turns of `turn_s`
/// between them; refused when a line would be shorter than [`MIN_LINE_S`].
fn line_layout(cfg: &SurveyProfileConfig, ends_s: [f64; 2], turn_s: f64) -> Result<(usize, f64), CoreError> {
    let survey = cfg.duration_s - 2.0 * cfg.rest_s - ends_s[0] - ends_s[1];
    let n = (((survey + turn_s) / (cfg.line_s + turn_s)).round() as usize).max(1);
    let line = (survey - (n as f64 - 1.0) * turn_s) / n as f64;
    if !(line >= MIN_LINE_S) {
        let min = 2.0 * cfg.rest_s + ends_s[0] + ends_s[1] + MIN_LINE_S;
        return Err(CoreError::InvalidParameter {
            name: "duration_s",
            reason: format!("{} s is too short for this profile: at least {min} s", cfg.duration_s),
        });
    }
    Ok((n, line))
}

/// Kinematics of the profile at one time, relative to the take-off point.
#[derive(Debug, Clone, Copy)]
pub struct Kinematics {
    /// Velocity in NED (m/s).
    pub v_n: Vector3<f64>,
    /// Time derivative of `v_n` in the n frame (m/s^2).
    pub a_n: Vector3<f64>,
    /// Height above the take-off point (m).
    pub height_rel: f64,
    /// ZYX Euler angles `[roll, pitch, heading]` (rad), heading not wrapped.
    pub euler: Vector3<f64>,
    /// Time derivatives of the Euler angles (rad/s).
    pub euler_rate: Vector3<f64>,
}

/// How a vehicle's attitude follows its path, besides the attitude offsets' channels.
#[derive(Debug, Clone, Copy)]
enum AttitudeLaw {
    /// A rotorcraft: banked by the coordinated turn, nose down while accelerating.
    Rotor,
    /// On the ground (a car, a walker): heading along the path, minus the slip per
    /// lateral acceleration, and pitched by the suspension per along-track acceleration
    /// (rad per m/s^2; zero for a walker).
    Ground { slip: f64, squat: f64 },
    /// A fixed wing: banked by the coordinated turn, the nose along the flight path.
    Wing,
}

/// The helicopter survey flight: rest, lift-off, climb and acceleration, straight lines
/// joined by alternating 180-degree turns, deceleration and descent, landing, rest.
#[derive(Debug, Clone)]
pub struct SurveyProfile {
    speed: PiecewisePoly,
    heading: PiecewisePoly,
    height: PiecewisePoly,
    roll_offset: PiecewisePoly,
    pitch_offset: PiecewisePoly,
    /// How the body's attitude follows the path.
    attitude: AttitudeLaw,
    /// The walker's gait and hand.
    gait: Option<Gait>,
    /// The configuration it was built from.
    pub config: SurveyProfileConfig,
    /// Start and end of every straight survey line (s from the profile start).
    pub lines: Vec<(f64, f64)>,
}

impl SurveyProfile {
    /// Builds the profile; refuses durations too short for take-off, one line and landing.
    pub fn new(cfg: &SurveyProfileConfig) -> Result<Self, CoreError> {
        let bad = |name: &'static str, reason: String| Err(CoreError::InvalidParameter { name, reason });
        if !(cfg.speed_mps > 0.0 && cfg.speed_mps.is_finite()) {
            return bad("speed_mps", format!("must be positive, got {}", cfg.speed_mps));
        }
        if !(cfg.bank_rad > 0.0 && cfg.bank_rad < 60f64.to_radians()) {
            return bad("bank", "must be between 0 and 60 deg".into());
        }
        if !(cfg.rest_s >= 0.0) {
            return bad("rest_s", format!("must not be negative, got {}", cfg.rest_s));
        }
        if !(cfg.line_s >= MIN_LINE_S) {
            return bad("line_s", format!("must be at least {MIN_LINE_S} s"));
        }
        match cfg.vehicle {
            Vehicle::Helicopter => Self::flight(cfg),
            Vehicle::Car {
                slip_rad_per_mps2,
                pitch_rad_per_mps2,
            } => {
                if !(slip_rad_per_mps2.abs() < 0.1 && pitch_rad_per_mps2.abs() < 0.1) {
                    return bad("car", "slip and pitch must be below 0.1 rad per m/s^2".into());
                }
                Self::drive(cfg, (slip_rad_per_mps2, pitch_rad_per_mps2))
            }
            Vehicle::Pedestrian => Self::walk(cfg),
            Vehicle::Multicopter => Self::multicopter(cfg),
            Vehicle::FixedWing => Self::fixed_wing(cfg),
        }
    }

    /// The multicopter: rest, vertical climb, hover, lines joined by stop, hover, climb
    /// or descent, yaw, hover; after the last line a stop, hover, vertical descent, rest.
    fn multicopter(cfg: &SurveyProfileConfig) -> Result<Self, CoreError> {
        let bad = |name: &'static str, reason: String| Err(CoreError::InvalidParameter { name, reason });
        let climb_step = MULTICOPTER_CLIMB_STEP_S;
        if !(cfg.survey_height_m >= MULTICOPTER_CLIMB_RATE_MPS * climb_step) {
            return bad(
                "survey_height_m",
                format!("must be at least {} m", MULTICOPTER_CLIMB_RATE_MPS * climb_step),
            );
        }
        let (v, rate) = (cfg.speed_mps, MULTICOPTER_CLIMB_RATE_MPS);
        let climb_s = cfg.survey_height_m / rate;
        let step_climb_s = MULTICOPTER_STEP_HEIGHT_M / rate;
        let (acc, hover) = (MULTICOPTER_SPEED_STEP_S, MULTICOPTER_HOVER_S);
        // Before the first line: climb, hover, accelerate; after the last: the same back.
        let ends = climb_s + climb_step + hover + acc;
        let turn_s = acc + hover + step_climb_s + climb_step + MULTICOPTER_YAW_S + hover + acc;
        let (n_lines, line) = line_layout(cfg, [ends; 2], turn_s)?;
        let t0 = cfg.rest_s;
        let mut climb =
            PiecewisePoly::constant(0.0)
                .step(t0, climb_step, rate)?
                .step(t0 + climb_s, climb_step, -rate)?;
        let mut t = t0 + climb_s + climb_step + hover;
        let mut speed = PiecewisePoly::constant(0.0).step(t, acc, v)?;
        t += acc;
        let mut turn_rate_ch = PiecewisePoly::constant(0.0);
        let mut lines = Vec::with_capacity(n_lines);
        let half_yaw = 0.5 * MULTICOPTER_YAW_S;
        for i in 0..n_lines {
            lines.push((t, t + line));
            t += line;
            speed = speed.step(t, acc, -v)?;
            t += acc + hover;
            if i + 1 == n_lines {
                break;
            }
            let up = if i % 2 == 0 { rate } else { -rate };
            climb = climb.step(t, climb_step, up)?.step(t + step_climb_s, climb_step, -up)?;
            t += step_climb_s + climb_step;
            turn_rate_ch = alternating_turn(turn_rate_ch, i, t, half_yaw, 0.0, std::f64::consts::PI / half_yaw)?;
            t += MULTICOPTER_YAW_S + hover;
            speed = speed.step(t, acc, v)?;
            t += acc;
        }
        // An odd number of climbs leaves the last line one step higher.
        let top = cfg.survey_height_m
            + if n_lines % 2 == 0 {
                MULTICOPTER_STEP_HEIGHT_M
            } else {
                0.0
            };
        climb = climb
            .step(t, climb_step, -rate)?
            .step(t + top / rate, climb_step, rate)?;
        Ok(Self {
            heading: turn_rate_ch.integrate(0.0, cfg.initial_heading_rad),
            height: climb.integrate(0.0, 0.0),
            speed,
            roll_offset: PiecewisePoly::constant(cfg.ground_roll_rad),
            pitch_offset: PiecewisePoly::constant(cfg.ground_pitch_rad),
            attitude: AttitudeLaw::Rotor,
            gait: None,
            config: cfg.clone(),
            lines,
        })
    }

    /// The fixed wing: rest on the runway, the take-off roll with rotation and lift-off,
    /// the climb, lines joined by alternating coordinated 180-degree turns, the approach
    /// (slowing down while descending), touch-down, roll-out, rest. Roll and pitch are the
    /// parked ones on the ground, level (and trimmed) in the air.
    fn fixed_wing(cfg: &SurveyProfileConfig) -> Result<Self, CoreError> {
        if !(cfg.survey_height_m >= WING_MIN_HEIGHT_M) {
            return Err(CoreError::InvalidParameter {
                name: "survey_height_m",
                reason: format!("must be at least {WING_MIN_HEIGHT_M} m for a fixed wing"),
            });
        }
        let (v, step) = (cfg.speed_mps, WING_CLIMB_STEP_S);
        let (turn_rate, turn_hold, turn_s) = turn_timing(cfg, TURN_ROLL_S, "roll-in")?;
        let climb_s = cfg.survey_height_m / WING_CLIMB_RATE_MPS;
        let descent_s = cfg.survey_height_m / WING_DESCENT_RATE_MPS;
        // From the end of the rest: lift-off halfway through the roll, the first line once
        // the climb and the roll are over.
        let lift_s = 0.5 * WING_ROLL_S;
        let takeoff_s = WING_ROLL_S.max(lift_s + climb_s + step) + WING_LEVEL_S;
        // From the end of the last line: the descent (late enough to finish the slow-down
        // before touch-down), touch-down, the roll-out or the lowering of the nose.
        let descent_start_s = (WING_SLOW_S - descent_s - step).max(0.0);
        let touch_s = descent_start_s + descent_s + step;
        let landing_s = touch_s + WING_ROLLOUT_S.max(WING_ROTATION_S) + SETTLE_S;
        let (n_lines, line) = line_layout(cfg, [takeoff_s, landing_s], turn_s)?;

        let t0 = cfg.rest_s;
        let lift = t0 + lift_s;
        let mut speed = PiecewisePoly::constant(0.0).step(t0, WING_ROLL_S, v)?;
        let mut climb = PiecewisePoly::constant(0.0)
            .step(lift, step, WING_CLIMB_RATE_MPS)?
            .step(lift + climb_s, step, -WING_CLIMB_RATE_MPS)?;
        let rotate = lift - WING_ROTATION_S;
        let roll_offset =
            PiecewisePoly::constant(cfg.ground_roll_rad).step(rotate, WING_ROTATION_S, -cfg.ground_roll_rad)?;
        let pitch_offset = PiecewisePoly::constant(cfg.ground_pitch_rad).step(
            rotate,
            WING_ROTATION_S,
            WING_TRIM_RAD - cfg.ground_pitch_rad,
        )?;
        let FlightLines {
            turn_rate: turn_rate_ch,
            lines,
            end: t,
        } = flight_lines(t0 + takeoff_s, n_lines, line, (turn_rate, turn_hold, turn_s))?;
        let share = WING_APPROACH_SHARE;
        speed = speed.step(t, WING_SLOW_S, -(1.0 - share) * v)?;
        let down = t + descent_start_s;
        climb = climb
            .step(down, step, -WING_DESCENT_RATE_MPS)?
            .step(down + descent_s, step, WING_DESCENT_RATE_MPS)?;
        let touch = t + touch_s;
        // To rest exactly: a speed a rounding below zero would turn the flight path.
        let touch_speed = speed.eval(touch)[0];
        speed = speed.step(touch, WING_ROLLOUT_S, -touch_speed)?;
        let (roll_offset, pitch_offset) = settle(
            cfg,
            (roll_offset, pitch_offset),
            touch,
            WING_ROTATION_S,
            [0.0, WING_TRIM_RAD],
        )?;
        Ok(Self {
            heading: turn_rate_ch.integrate(0.0, cfg.initial_heading_rad),
            height: climb.integrate(0.0, 0.0),
            speed,
            roll_offset,
            pitch_offset,
            attitude: AttitudeLaw::Wing,
            gait: None,
            config: cfg.clone(),
            lines,
        })
    }

    /// The car: rest, pull-away, lines joined by alternating 180-degree turns (each line
    /// with a slow-down in its middle), stop, rest; at the take-off height, the parked
    /// roll and pitch kept throughout (the IMU's tilt in the car).
    fn drive(cfg: &SurveyProfileConfig, car: (f64, f64)) -> Result<Self, CoreError> {
        Self::ground(cfg, &CAR_TIMING, car, None)
    }

    /// The walk: rest, walking off, lines joined by tight alternating 180-degree turns
    /// (each line long enough with a stop in its middle), stop, rest; at the take-off
    /// height with the gait of [`HAND_HELD`].
    fn walk(cfg: &SurveyProfileConfig) -> Result<Self, CoreError> {
        Self::ground(cfg, &WALK_TIMING, (0.0, 0.0), Some(HAND_HELD))
    }

    /// A pattern on the ground at the take-off height (the car's, the walker's): rest, a
    /// pause, speeding up to `speed_mps`, lines joined by alternating 180-degree turns,
    /// in the middle of each line long enough a slow-down by a share of the speed and
    /// back, stop, rest; the parked roll and pitch kept throughout.
    fn ground(
        cfg: &SurveyProfileConfig,
        timing: &GroundTiming,
        car: (f64, f64),
        gait: Option<Gait>,
    ) -> Result<Self, CoreError> {
        let v = cfg.speed_mps;
        let (turn_rate, turn_hold, turn_s) = turn_timing(cfg, timing.turn_in_s, "turn-in")?;
        let ends = timing.pause_s + timing.speed_step_s;
        let (n_lines, line) = line_layout(cfg, [ends; 2], turn_s)?;
        let slow_s = 2.0 * timing.slow_step_s + timing.slow_hold_s;
        let mut speed = PiecewisePoly::constant(0.0).step(cfg.rest_s + timing.pause_s, timing.speed_step_s, v)?;
        let mut turn_rate_ch = PiecewisePoly::constant(0.0);
        let mut lines = Vec::with_capacity(n_lines);
        let mut t = cfg.rest_s + ends;
        for i in 0..n_lines {
            lines.push((t, t + line));
            if line >= 3.0 * slow_s {
                let a = t + 0.5 * (line - slow_s);
                speed = speed.step(a, timing.slow_step_s, -timing.slow_share * v)?.step(
                    a + timing.slow_step_s + timing.slow_hold_s,
                    timing.slow_step_s,
                    timing.slow_share * v,
                )?;
            }
            t += line;
            if i + 1 < n_lines {
                turn_rate_ch = alternating_turn(turn_rate_ch, i, t, timing.turn_in_s, turn_hold, turn_rate)?;
                t += turn_s;
            }
        }
        speed = speed.step(t, timing.speed_step_s, -v)?;
        Ok(Self {
            heading: turn_rate_ch.integrate(0.0, cfg.initial_heading_rad),
            height: PiecewisePoly::constant(0.0),
            speed,
            roll_offset: PiecewisePoly::constant(cfg.ground_roll_rad),
            pitch_offset: PiecewisePoly::constant(cfg.ground_pitch_rad),
            attitude: AttitudeLaw::Ground {
                slip: car.0,
                squat: car.1,
            },
            gait,
            config: cfg.clone(),
            lines,
        })
    }

    /// The helicopter survey flight.
    fn flight(cfg: &SurveyProfileConfig) -> Result<Self, CoreError> {
        let bad = |name: &'static str, reason: String| Err(CoreError::InvalidParameter { name, reason });
        if !(cfg.survey_height_m > HOVER_HEIGHT_M + 2.0 * CRUISE_CLIMB_RATE_MPS * CLIMB_STEP_S) {
            return bad("survey_height_m", format!("must exceed {} m", HOVER_HEIGHT_M + 40.0));
        }
        let (turn_rate, turn_hold, turn_s) = turn_timing(cfg, TURN_ROLL_S, "roll-in")?;
        let hover_climb_s = HOVER_HEIGHT_M / HOVER_CLIMB_RATE_MPS;
        let cruise_climb_s = (cfg.survey_height_m - HOVER_HEIGHT_M) / CRUISE_CLIMB_RATE_MPS;
        // Climb-out: acceleration and cruise climb, both finished before the first line.
        let takeoff_s = TAKEOFF_S.max(TRANSITION_START_S + (cruise_climb_s + CLIMB_STEP_S).max(SPEED_STEP_S));
        // Descent: cruise descent, hover, vertical descent, touch-down, settling.
        let descent_s = cruise_climb_s + CLIMB_STEP_S + HOVER_BEFORE_LANDING_S + hover_climb_s + CLIMB_STEP_S;
        let landing_s = LANDING_S.max(descent_s.max(SPEED_STEP_S) + ATTITUDE_STEP_S + SETTLE_S);
        let (n_lines, line) = line_layout(cfg, [takeoff_s, landing_s], turn_s)?;

        let t0 = cfg.rest_s;
        // Lift-off and hover climb, attitude from parked to flying trim.
        let accel_start = t0 + TRANSITION_START_S;
        let first_line = t0 + takeoff_s;
        let mut climb = PiecewisePoly::constant(0.0)
            .step(t0, CLIMB_STEP_S, HOVER_CLIMB_RATE_MPS)?
            .step(t0 + hover_climb_s, CLIMB_STEP_S, -HOVER_CLIMB_RATE_MPS)?
            .step(accel_start, CLIMB_STEP_S, CRUISE_CLIMB_RATE_MPS)?
            .step(accel_start + cruise_climb_s, CLIMB_STEP_S, -CRUISE_CLIMB_RATE_MPS)?;
        let mut speed = PiecewisePoly::constant(0.0).step(accel_start, SPEED_STEP_S, cfg.speed_mps)?;
        let roll_offset =
            PiecewisePoly::constant(cfg.ground_roll_rad).step(t0, ATTITUDE_STEP_S, -cfg.ground_roll_rad)?;
        let pitch_offset =
            PiecewisePoly::constant(cfg.ground_pitch_rad).step(t0, ATTITUDE_STEP_S, -cfg.ground_pitch_rad)?;

        // Lines and turns, alternating left and right: a lawn-mower pattern.
        let FlightLines {
            turn_rate: turn_rate_ch,
            lines,
            end: td,
        } = flight_lines(first_line, n_lines, line, (turn_rate, turn_hold, turn_s))?;
        // Deceleration, descent, hover descent, touch-down, settle.
        speed = speed.step(td, SPEED_STEP_S, -cfg.speed_mps)?;
        climb = climb.step(td, CLIMB_STEP_S, -CRUISE_CLIMB_RATE_MPS)?.step(
            td + cruise_climb_s,
            CLIMB_STEP_S,
            CRUISE_CLIMB_RATE_MPS,
        )?;
        let hover_down = td + cruise_climb_s + CLIMB_STEP_S + HOVER_BEFORE_LANDING_S;
        climb = climb.step(hover_down, CLIMB_STEP_S, -HOVER_CLIMB_RATE_MPS)?.step(
            hover_down + hover_climb_s,
            CLIMB_STEP_S,
            HOVER_CLIMB_RATE_MPS,
        )?;
        let touch_down = hover_down + hover_climb_s + CLIMB_STEP_S;
        debug_assert!(touch_down + ATTITUDE_STEP_S <= td + landing_s);
        let (roll_offset, pitch_offset) = settle(
            cfg,
            (roll_offset, pitch_offset),
            touch_down,
            ATTITUDE_STEP_S,
            [0.0, 0.0],
        )?;

        Ok(Self {
            heading: turn_rate_ch.integrate(0.0, cfg.initial_heading_rad),
            height: climb.integrate(0.0, 0.0),
            speed,
            roll_offset,
            pitch_offset,
            attitude: AttitudeLaw::Rotor,
            gait: None,
            config: cfg.clone(),
            lines,
        })
    }

    /// Kinematics at profile time `t` (s from the profile start).
    #[inline]
    pub fn kinematics(&self, t: f64) -> Kinematics {
        let k = self.path_kinematics(t);
        match self.gait {
            None => k,
            Some(g) => {
                let [v, dv, ddv] = self.speed.eval(t);
                let vn = self.config.speed_mps;
                g.apply(k, t, [v / vn, dv / vn, ddv / vn])
            }
        }
    }

    /// Kinematics of the path and the vehicle's attitude law, without the gait.
    #[inline]
    fn path_kinematics(&self, t: f64) -> Kinematics {
        let g0 = STANDARD_GRAVITY;
        let [v, dv, ddv] = self.speed.eval(t);
        let [psi, dpsi, ddpsi] = self.heading.eval(t);
        let [h, dh, ddh] = self.height.eval(t);
        let [r0, dr0, _] = self.roll_offset.eval(t);
        let [p0, dp0, _] = self.pitch_offset.eval(t);
        let (sp, cp) = psi.sin_cos();
        let v_n = Vector3::new(v * cp, v * sp, -dh);
        let a_n = Vector3::new(dv * cp - v * dpsi * sp, dv * sp + v * dpsi * cp, -ddh);
        if let AttitudeLaw::Ground { slip, squat } = self.attitude {
            // Body heading = path heading - slip a_y, pitch = parked + squat a_x, with
            // a_y = v psi' and a_x = v' the path's lateral and along-track acceleration.
            let a_y = v * dpsi;
            let da_y = dv * dpsi + v * ddpsi;
            return Kinematics {
                v_n,
                a_n,
                height_rel: h,
                euler: Vector3::new(r0, p0 + squat * dv, psi - slip * a_y),
                euler_rate: Vector3::new(dr0, dp0 + squat * ddv, dpsi - slip * da_y),
            };
        }
        // Coordinated turn: tan(bank) = v psi' / g0.
        let x = v * dpsi / g0;
        let roll = r0 + x.atan();
        let droll = dr0 + (dv * dpsi + v * ddpsi) / g0 / (1.0 + x * x);
        let (pitch, dpitch) = if let AttitudeLaw::Wing = self.attitude {
            // The nose along the flight path: tan(gamma) = h' / v, the speed positive
            // whenever the height changes (none on the ground).
            if dh == 0.0 && ddh == 0.0 {
                (p0, dp0)
            } else {
                (p0 + dh.atan2(v), dp0 + (ddh * v - dh * dv) / (v * v + dh * dh))
            }
        } else {
            // Nose down while accelerating: tan(pitch) = -v' / g0.
            let y = dv / g0;
            (p0 - y.atan(), dp0 - ddv / g0 / (1.0 + y * y))
        };
        Kinematics {
            v_n,
            a_n,
            height_rel: h,
            euler: Vector3::new(roll, pitch, psi),
            euler_rate: Vector3::new(droll, dpitch, dpsi),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_is_smooth_and_reaches_its_target() {
        let p = PiecewisePoly::constant(1.0).step(10.0, 4.0, 2.0).unwrap();
        assert_eq!(p.eval(0.0), [1.0, 0.0, 0.0]);
        assert!((p.eval(12.0)[0] - 2.0).abs() < 1e-12);
        assert!((p.eval(12.0)[1] - SMOOTHSTEP_PEAK_SLOPE * 2.0 / 4.0).abs() < 1e-12);
        let end = p.eval(14.0);
        assert!((end[0] - 3.0).abs() < 1e-12 && end[1].abs() < 1e-12 && end[2].abs() < 1e-12);
        let before = p.eval(14.0 - 1e-9);
        assert!((before[0] - 3.0).abs() < 1e-9 && before[1].abs() < 1e-9);
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let p = PiecewisePoly::constant(0.0)
            .step(1.0, 3.0, 5.0)
            .unwrap()
            .integrate(0.0, 2.0);
        for &t in &[-1.0, 0.5, 1.7, 2.5, 3.9, 6.0] {
            let h = 1e-5;
            let [v, d1, d2] = p.eval(t);
            let (vp, vm) = (p.eval(t + h), p.eval(t - h));
            assert!(((vp[0] - vm[0]) / (2.0 * h) - d1).abs() < 1e-6, "t {t}");
            assert!(((vp[1] - vm[1]) / (2.0 * h) - d2).abs() < 1e-6, "t {t}");
            assert!(v.is_finite());
        }
        // Integral of a 5-unit step over 3 s, then 5 per second: at t = 6 it is
        // 2 + 5 * (6 - 1 - 1.5) (the step's centre is at 2.5 s).
        assert!((p.eval(6.0)[0] - (2.0 + 5.0 * 3.5)).abs() < 1e-9);
    }

    #[test]
    fn overlapping_steps_are_refused() {
        let p = PiecewisePoly::constant(0.0).step(1.0, 3.0, 5.0).unwrap();
        assert!(p.step(2.0, 1.0, 1.0).is_err());
    }

    #[test]
    fn default_profile_shape() {
        let p = SurveyProfile::new(&SurveyProfileConfig::default()).unwrap();
        let cfg = &p.config;
        assert!(p.lines.len() >= 10);
        let (a, b) = p.lines[0];
        let k = p.kinematics(0.5 * (a + b));
        assert!((k.v_n.xy().norm() - cfg.speed_mps).abs() < 1e-9);
        assert!((k.height_rel - cfg.survey_height_m).abs() < 1e-9);
        assert!((k.euler.z - cfg.initial_heading_rad).abs() < 1e-12);
        // Mid-turn: bank close to the configured one, heading turned by 90 deg.
        let (_, end0) = p.lines[0];
        let (start1, _) = p.lines[1];
        let k = p.kinematics(0.5 * (end0 + start1));
        assert!(
            (k.euler.x - cfg.bank_rad).abs() < 1e-6,
            "bank {}",
            k.euler.x.to_degrees()
        );
        assert!((k.euler.z - cfg.initial_heading_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        // After the turn: reversed heading.
        let k = p.kinematics(start1 + 1.0);
        assert!((k.euler.z - cfg.initial_heading_rad - std::f64::consts::PI).abs() < 1e-9);
        // Back on the ground, at rest, at the end.
        let k = p.kinematics(cfg.duration_s - 1.0);
        assert!(k.v_n.norm() < 1e-12 && k.height_rel.abs() < 1e-9);
        let k = p.kinematics(1.0);
        assert!((k.euler.y - cfg.ground_pitch_rad).abs() < 1e-15);
    }

    #[test]
    fn a_high_survey_lengthens_climb_and_descent() {
        let cfg = SurveyProfileConfig {
            survey_height_m: 900.0,
            ..Default::default()
        };
        let p = SurveyProfile::new(&cfg).unwrap();
        let (a, b) = p.lines[0];
        assert!((p.kinematics(a + 1.0).height_rel - 900.0).abs() < 1e-9);
        assert!((p.kinematics(0.5 * (a + b)).v_n.z).abs() < 1e-12);
        let end = p.kinematics(cfg.duration_s - cfg.rest_s + 0.5);
        assert!(end.height_rel.abs() < 1e-9 && end.v_n.norm() < 1e-12);
    }

    #[test]
    fn a_car_slips_in_turns_and_squats_when_it_speeds_up() {
        let (slip, squat) = (-0.004, 0.006);
        let cfg = SurveyProfileConfig {
            vehicle: Vehicle::Car {
                slip_rad_per_mps2: slip,
                pitch_rad_per_mps2: squat,
            },
            duration_s: 900.0,
            rest_s: 60.0,
            speed_mps: 15.0,
            bank_rad: 0.25,
            line_s: 90.0,
            ground_roll_rad: 0.0,
            ground_pitch_rad: 0.0,
            ..Default::default()
        };
        let p = SurveyProfile::new(&cfg).unwrap();
        assert!(p.lines.len() >= 4);
        let mut seen = [false; 2];
        for i in 0..9000 {
            let k = p.kinematics(0.1 * i as f64);
            assert_eq!(k.height_rel, 0.0);
            // The body-frame velocity: with the path's along-track and lateral
            // acceleration a_x = v', a_y = v psi' and the angles d = slip a_y,
            // t = squat a_x, v_b = Ry(t)^T Rz(-d)^T (v, 0, 0): sideways v sin d, down
            // v cos d sin t; the filter's expected values (forward speed x coefficient x
            // body-frame acceleration) to first order.
            let c_bn = crate::attitude::dcm_from_euler(&k.euler).transpose();
            let v_b = c_bn * k.v_n;
            let v = k.v_n.norm();
            let u = if v > 0.0 { k.v_n / v } else { Vector3::x() };
            let a = Vector3::new(k.a_n.dot(&u), u.x * k.a_n.y - u.y * k.a_n.x, 0.0);
            let (d, t) = (slip * a.y, squat * a.x);
            assert!((v_b.y - v * d.sin()).abs() < 1e-9, "t {}", 0.1 * i as f64);
            assert!((v_b.z - v * d.cos() * t.sin()).abs() < 1e-9, "t {}", 0.1 * i as f64);
            let a_b = c_bn * k.a_n;
            assert!((v_b.y - slip * v_b.x * a_b.y).abs() <= 2e-4 * v, "t {}", 0.1 * i as f64);
            assert!(
                (v_b.z - squat * v_b.x * a_b.x).abs() <= 2e-4 * v,
                "t {}",
                0.1 * i as f64
            );
            seen[0] |= a.y.abs() > 2.0 && v > 10.0;
            seen[1] |= a.x.abs() > 1.0 && v > 5.0;
        }
        assert!(
            seen[0] && seen[1],
            "{seen:?}: turns at 2 m/s^2 and slow-downs at 1 m/s^2 expected"
        );
        let end = p.kinematics(cfg.duration_s - 1.0);
        assert!(end.v_n.norm() < 1e-12);
    }

    /// Velocity against the central difference of position (height), acceleration
    /// against that of velocity, Euler rates against that of the angles.
    fn consistent(p: &SurveyProfile, t: f64) {
        let h = 1e-5;
        let (k, kp, km) = (p.kinematics(t), p.kinematics(t + h), p.kinematics(t - h));
        let d = |a: f64, b: f64| (a - b) / (2.0 * h);
        assert!((d(kp.height_rel, km.height_rel) + k.v_n.z).abs() < 1e-6, "t {t}");
        for i in 0..3 {
            assert!((d(kp.v_n[i], km.v_n[i]) - k.a_n[i]).abs() < 1e-5, "t {t} axis {i}");
            assert!(
                (d(kp.euler[i], km.euler[i]) - k.euler_rate[i]).abs() < 1e-6,
                "t {t} axis {i}"
            );
        }
    }

    #[test]
    fn a_walk_stops_turns_tightly_and_bounces_only_while_walking() {
        let cfg = SurveyProfileConfig::walk();
        let p = SurveyProfile::new(&cfg).unwrap();
        assert!(p.lines.len() >= 8);
        // The tremor alone moves the hand by at most sqrt(3) 0.05 mm x 2 pi 7.3 Hz.
        let tremor = 3f64.sqrt() * HAND_HELD.tremor_m * 2.0 * std::f64::consts::PI * HAND_HELD.tremor_hz;
        let (mut bounce, mut turn_rate) = (0.0f64, 0.0f64);
        for i in 0..30_000 {
            let t = 0.01 * i as f64;
            let k = p.kinematics(t);
            consistent(&p, t);
            let rest = t < cfg.rest_s || t > cfg.duration_s - cfg.rest_s;
            if rest {
                assert!(k.v_n.norm() <= tremor + 1e-12, "t {t}");
            }
            bounce = bounce.max(k.a_n.z.abs());
            turn_rate = turn_rate.max(p.path_kinematics(t).euler_rate.z.abs());
        }
        // Standing in the middle of every line: the tremor only.
        for &(a, b) in &p.lines {
            let k = p.kinematics(0.5 * (a + b));
            assert!(k.v_n.norm() <= tremor + 1e-12, "line {a}..{b}");
        }
        // The bounce: 2 cm at 1.9 Hz, 2.85 m/s^2; the turns: 180 deg in about 3 s.
        let w = 2.0 * std::f64::consts::PI * HAND_HELD.step_hz;
        assert!(bounce > 0.9 * HAND_HELD.bounce_m * w * w && bounce < 1.2 * HAND_HELD.bounce_m * w * w);
        let gap = p.lines[1].0 - p.lines[0].1;
        assert!(
            gap < 4.0 && turn_rate > std::f64::consts::PI / gap,
            "{gap} s, {turn_rate} rad/s"
        );
        let end = p.kinematics(cfg.duration_s - 1.0);
        assert!(end.v_n.norm() <= tremor && end.height_rel.abs() <= HAND_HELD.tremor_m);
    }

    #[test]
    fn a_multicopter_hovers_yaws_and_climbs_between_its_lines() {
        let cfg = SurveyProfileConfig::multicopter();
        let p = SurveyProfile::new(&cfg).unwrap();
        assert!(p.lines.len() >= 5);
        for i in 0..60_000 {
            consistent(&p, 0.01 * i as f64);
        }
        // Each line at speed and at its height: 40 m, then 10 m up and down in turn.
        for (i, &(a, b)) in p.lines.iter().enumerate() {
            for t in [a, 0.5 * (a + b), b] {
                let k = p.kinematics(t);
                assert!((k.v_n.norm() - cfg.speed_mps).abs() < 1e-9, "line {i}");
                let h = cfg.survey_height_m + if i % 2 == 1 { MULTICOPTER_STEP_HEIGHT_M } else { 0.0 };
                assert!((k.height_rel - h).abs() < 1e-9, "line {i}: {} m", k.height_rel);
            }
            // Back along the line: the heading turned by 180 deg.
            let psi = p.kinematics(a).euler.z - cfg.initial_heading_rad;
            assert!((psi.abs() - if i % 2 == 1 { std::f64::consts::PI } else { 0.0 }).abs() < 1e-9);
        }
        // The yaw in the hover: standing still, level but for the parked tilt.
        let (_, end0) = p.lines[0];
        let turn = end0 + MULTICOPTER_SPEED_STEP_S + MULTICOPTER_HOVER_S + 5.0 + MULTICOPTER_CLIMB_STEP_S;
        let k = p.kinematics(turn + 0.5 * MULTICOPTER_YAW_S);
        assert!(k.v_n.norm() < 1e-12 && k.euler_rate.z.abs() > 0.5);
        assert!((k.euler.x - cfg.ground_roll_rad).abs() < 1e-12);
        // Landed again at the end.
        let end = p.kinematics(cfg.duration_s - 1.0);
        assert!(end.v_n.norm() < 1e-12 && end.height_rel.abs() < 1e-9);
    }

    #[test]
    fn a_fixed_wing_rolls_lifts_off_along_its_path_and_lands() {
        let cfg = SurveyProfileConfig::fixed_wing();
        let p = SurveyProfile::new(&cfg).unwrap();
        assert!(p.lines.len() >= 3);
        let (mut rolled, mut lift) = (false, None);
        for i in 0..120_000 {
            let t = 0.01 * i as f64;
            consistent(&p, t);
            let k = p.kinematics(t);
            let v = k.v_n.xy().norm();
            let aloft = k.height_rel > 1e-6;
            if aloft {
                // Flying: never below the lift-off speed (half the speed), the nose at
                // trim above the flight path, which the velocity points along.
                assert!(v >= 0.5 * cfg.speed_mps - 1e-9, "t {t}: {v} m/s");
                let gamma = (-k.v_n.z).atan2(v);
                assert!((k.euler.y - WING_TRIM_RAD - gamma).abs() < 1e-9, "t {t}");
                // The velocity in the body: the trim below the nose, and in a turn
                // sideways by its share the bank turns out of the body's x-z plane.
                let c_bn = crate::attitude::dcm_from_euler(&k.euler).transpose();
                let v_b = c_bn * k.v_n;
                let speed = k.v_n.norm();
                let side = speed * WING_TRIM_RAD.sin() * k.euler.x.sin();
                assert!((v_b.y - side).abs() < 1e-9 * speed, "t {t}: sideways {}", v_b.y);
                assert!((v_b.z - speed * WING_TRIM_RAD.sin() * k.euler.x.cos()).abs() < 1e-9 * speed);
                lift.get_or_insert(t);
            } else if v > 1.0 && t <= cfg.rest_s + 0.5 * WING_ROLL_S {
                // The take-off roll: on the wheels, at the parked attitude but for the
                // rotation just before lift-off.
                rolled = true;
                assert!(k.v_n.z == 0.0 && k.euler.x.abs() <= cfg.ground_roll_rad.abs() + 1e-12);
            }
        }
        // Lift-off halfway through the roll, at half the speed (the first micrometre of
        // height a few tenths of a second later: the climb rate rises as u^4).
        let lift = lift.unwrap() - cfg.rest_s - 0.5 * WING_ROLL_S;
        assert!(rolled && (0.0..0.5).contains(&lift), "{lift}");
        // Each line level at its height and speed; mid-turn at the configured bank.
        for &(a, b) in &p.lines {
            let k = p.kinematics(0.5 * (a + b));
            assert!((k.height_rel - cfg.survey_height_m).abs() < 1e-9);
            assert!((k.v_n.norm() - cfg.speed_mps).abs() < 1e-9 && k.v_n.z == 0.0);
            assert!((k.euler.y - WING_TRIM_RAD).abs() < 1e-12);
        }
        let k = p.kinematics(0.5 * (p.lines[0].1 + p.lines[1].0));
        assert!(
            (k.euler.x - cfg.bank_rad).abs() < 1e-6,
            "bank {}",
            k.euler.x.to_degrees()
        );
        // Landed and stopped for the final rest.
        let end = p.kinematics(cfg.duration_s - cfg.rest_s + 0.5);
        assert!(end.v_n.norm() < 1e-12 && end.height_rel.abs() < 1e-9);
        assert!((end.euler.y - cfg.ground_pitch_rad - LANDING_ATTITUDE_CHANGE_RAD[1]).abs() < 1e-12);
    }

    #[test]
    fn too_short_a_flight_is_refused() {
        let cfg = SurveyProfileConfig {
            duration_s: 100.0,
            ..Default::default()
        };
        let e = SurveyProfile::new(&cfg).unwrap_err();
        assert!(e.to_string().contains("too short"), "{e}");
    }
}
