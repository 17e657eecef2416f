//! Time-differenced carrier phase (TDCP): each satellite's carrier phase at an epoch
//! minus its phase at the pass's previous epoch, a measurement of the antenna's
//! displacement along the line of sight to millimetres, without the ambiguity (constant
//! while the receiver keeps lock) and with the slowly changing orbit, clock and
//! atmospheric errors nearly cancelled (Groves 2013, Sec. 9.2.7 and 14.3.3; Wendel et al.
//! 2006).
//!
//! The carrier phase in metres is `Phi = rho + b + b_sys - c dt_s - I + T + lambda N + e`
//! (the ionosphere advances the phase as much as it delays the code). Between the pass's
//! previous epoch `p` and this one `k`, with `N` unchanged,
//! `Phi_k - Phi_p = (m_k + b_k) - (m_p + b_p)`, `m = rho - c dt_s - I + T` the
//! satellite's model at the antenna of that epoch (as for the pseudorange,
//! [`super::ranging`]) and `b_sys` taken as constant over the interval.
//!
//! The difference depends on the errors of two epochs. Rather than approximating the
//! earlier by the later less the velocity error times the interval, which misses the
//! receiver clock's white frequency noise (4 cm in 0.2 s for a crystal clock) and every
//! update between the two epochs, the filter keeps a copy of the antenna position's and
//! the clock bias's errors at the previous epoch as states of their own (stochastic
//! cloning, Roumeliotis and Burdick 2002, [`crate::kalman::Kalman::copy_into`]): after the
//! last update of each epoch the copies are set to the combinations
//! `c_r = -H_r x` (the antenna position, NED at that epoch, truth minus estimate like
//! every block) and `c_b = x_b`, and stay constant until the next. The measurement's
//! Jacobian is then exact: `-e_n^T H_r` on the present state, `-1` on the clock bias,
//! `-e_p^T` on the position copy and `+1` on the clock copy, `e_n` and `e_p` the lines
//! of sight in NED at the two epochs. The copies' estimates (their feedback since the
//! copy) move the previous antenna and clock to where the later updates say they were.
//!
//! Noise: `sd / sin(el)` per epoch, both epochs' variances summed. The differences are
//! taken between the two ends of disjoint spans of epochs, about [`SPAN_S`] long (epochs
//! 0 and 5, 6 and 11, ... at 5 Hz; 0 and 1, 2 and 3, ... at 1 Hz), not each epoch with
//! the one before: differences that share an epoch share its noise (correlated by
//! -1/2), and a filter that took them as independent would think their sum, whose noise
//! is only that of its two ends, as noisy as all of them (its sigmas were 0.72 of its
//! errors on the simulated flights so). Between the spans the inertial navigation
//! carries the displacement, over one epoch interval, and a cycle slip there costs
//! nothing.
//!
//! Cycle slips are found by the inertial prediction: with the receiver clock's increment
//! common to all satellites, a satellite whose innovation is further than
//! `max(5 sd, lambda / 4)` from the median of the epoch's innovations (a quarter cycle,
//! 5 cm at L1: far beyond the noise and the inertial prediction's error over an epoch,
//! well below the smallest slip of a cycle) has slipped: its difference is refused
//! ([`crate::kalman::LinearizedAny::refused`]) and recorded as such. A satellite the
//! receiver flags (loss of lock, RINEX LLI bit 0) or does not track at any epoch after
//! the span's first up to its last gives no difference. With two satellites
//! a slip in one refuses both (the median cannot tell which); one satellite alone gives
//! no difference.

use super::ranging::{label, median, per_satellite, see, Antenna, Input, CLOCK};
use super::{Aiding, Context, Linearization, Snapshot};
use crate::blocks::ErrorBlock;
use crate::error_model::BlockKind;
use crate::gnss::ephemeris::C_LIGHT;
use nalgebra::{Matrix3, SMatrix, Vector3};

/// The kind of the block of the antenna position's copy.
pub const PREVIOUS_POSITION: BlockKind = BlockKind::Aiding("carrier_previous_position");
/// The kind of the block of the clock bias's copy.
pub const PREVIOUS_CLOCK: BlockKind = BlockKind::Aiding("carrier_previous_clock");

/// Epochs further apart than this (s) are not differenced: a gap in tracking.
pub const MAX_INTERVAL_S: f64 = 3.0;
/// The time a difference spans (s), about: that many typical epoch intervals, at least
/// one.
pub const SPAN_S: f64 = 1.0;

/// A copy of error states at the pass's previous carrier epoch: no dynamics, no noise,
/// zero until the first copy, and left out of the smoother's combination (its meaning is
/// an earlier epoch in the forward pass, a later one in the reverse).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochCopy {
    kind: BlockKind,
    dim: usize,
}

impl EpochCopy {
    /// The copy of the antenna position (NED, m).
    pub fn position() -> Self {
        Self::new(PREVIOUS_POSITION, 3)
    }

    /// The copy of the receiver clock's bias (m).
    pub fn clock() -> Self {
        Self::new(PREVIOUS_CLOCK, 1)
    }

    fn new(kind: BlockKind, dim: usize) -> Self {
        Self { kind, dim }
    }
}

impl ErrorBlock for EpochCopy {
    fn name(&self) -> &'static str {
        match self.kind {
            BlockKind::Aiding(name) => name,
            _ => unreachable!("a copy is an aiding block"),
        }
    }
    fn kind(&self) -> BlockKind {
        self.kind
    }
    fn dim(&self) -> usize {
        self.dim
    }
    fn state_names(&self) -> Vec<String> {
        match self.dim {
            3 => ["n", "e", "d"].iter().map(|a| format!("{}_{a}", self.name())).collect(),
            _ => vec![self.name().to_string()],
        }
    }
    fn dynamics(&self) -> Matrix3<f64> {
        Matrix3::zeros()
    }
    fn noise_psd(&self) -> Vector3<f64> {
        Vector3::zeros()
    }
    fn initial_sd(&self) -> Vector3<f64> {
        Vector3::zeros()
    }
    fn combined(&self) -> bool {
        false
    }
}

/// One satellite at the previous epoch.
#[derive(Debug, Clone, Copy)]
struct Then {
    label: u32,
    /// Carrier phase (m).
    phase: f64,
    /// The model `rho - c dt_s - I + T` at the antenna then (m).
    model: f64,
    /// Line of sight, ECEF.
    e: Vector3<f64>,
    /// The factor on the zenith sigma ([`super::ranging::Weighting::factor`]).
    weight: f64,
}

/// The pass's previous epoch.
#[derive(Debug, Clone)]
struct Previous {
    epoch: usize,
    time: f64,
    /// ECEF to NED at the antenna then.
    c_ne: Matrix3<f64>,
    /// The clock bias's estimate then (m).
    bias: f64,
    sats: Vec<Then>,
}

/// The satellites' carrier phases of a pass, differenced between the ends of spans of
/// epochs.
#[derive(Debug, Clone)]
pub struct Source<'a> {
    input: Input<'a>,
    previous: Option<Previous>,
    /// Epoch intervals per span.
    span: usize,
}

impl<'a> Source<'a> {
    /// The carrier phases of `input` (none when its settings leave the carrier out).
    pub fn new(input: Input<'a>) -> Self {
        let mut dt: Vec<f64> = input.epochs.windows(2).map(|w| w[1].time.sow - w[0].time.sow).collect();
        let typical = median(&mut dt).unwrap_or(SPAN_S);
        Self {
            input,
            previous: None,
            span: ((SPAN_S / typical).round() as usize).max(1),
        }
    }

    /// The ends of the span of epochs that `epoch` ends, if it ends one.
    fn span(&self, epoch: usize) -> Option<(usize, usize)> {
        let lo = epoch / (self.span + 1) * (self.span + 1);
        let hi = lo + self.span;
        (epoch == lo || epoch == hi).then_some((lo, hi))
    }

    fn sd(&self) -> Option<f64> {
        self.input.settings.carrier_sd_m
    }

    /// Whether satellite `label` kept lock from epoch `lo` to `hi`: it has a carrier
    /// phase at every epoch after `lo` up to `hi` without the loss-of-lock flag (a
    /// receiver flags the first epoch after it lost lock, which may lie inside the span).
    fn tracked(&self, label_: u32, lo: usize, hi: usize) -> bool {
        self.input.epochs[lo + 1..=hi].iter().all(|e| {
            e.satellites
                .iter()
                .find(|s| label(s.system, s.prn) == label_)
                .is_some_and(|s| s.carrier_m.is_some() && !s.slip)
        })
    }

    /// The satellites of epoch `epoch` with a carrier phase above the mask, at `ctx`:
    /// each with its model and line of sight; and the antenna.
    fn look<const N: usize>(&self, epoch: usize, ctx: &Context<'_>, bias: f64) -> (Antenna<N>, Vec<Then>) {
        let e = &self.input.epochs[epoch];
        let s = &self.input.settings;
        let a = Antenna::<N>::at(ctx).at_arrival(bias);
        let mut out = Vec::with_capacity(e.satellites.len());
        for sat in &e.satellites {
            let Some(phase) = sat.carrier_m else { continue };
            if !s.systems.contains(&sat.system) {
                continue;
            }
            let seen = see(&a, sat, e.time.sow, s, true);
            if seen.el < s.elevation_mask {
                continue;
            }
            out.push(Then {
                label: label(sat.system, sat.prn),
                phase,
                model: seen.rho - sat.clock_m - seen.iono + seen.tropo,
                e: seen.e,
                weight: s.weighting.factor(seen.el, sat.cn0),
            });
        }
        (a, out)
    }
}

impl<const N: usize> Aiding<N> for Source<'_> {
    fn name(&self) -> &'static str {
        "gnss_carrier_delta"
    }
    fn epochs(&mut self, _t0: f64, _t1: f64) -> Vec<f64> {
        self.previous = None;
        if self.sd().is_none() {
            return Vec::new();
        }
        self.input.epochs.iter().map(|e| e.time.sow).collect()
    }
    fn check(&self) -> Result<(), crate::CoreError> {
        match self.sd() {
            Some(sd) if !(sd > 0.0 && sd.is_finite()) => Err(crate::CoreError::InvalidParameter {
                name: "carrier_sd_m",
                reason: format!("{sd} m: the carrier phase's sigma must be positive"),
            }),
            _ => Ok(()),
        }
    }
    fn wants_settle(&self) -> bool {
        true
    }
    fn linearize(&mut self, epoch: usize, ctx: &Context<'_>) -> Option<Linearization<N>> {
        let sd = self.sd()?;
        let prev = self.previous.as_ref()?;
        let (clock, clock_slot) = (ctx.layout.offset(CLOCK)?, ctx.layout.extra_slot(CLOCK)?);
        let (copy_r, copy_r_slot) = (
            ctx.layout.offset(PREVIOUS_POSITION)?,
            ctx.layout.extra_slot(PREVIOUS_POSITION)?,
        );
        let (copy_b, copy_b_slot) = (
            ctx.layout.offset(PREVIOUS_CLOCK)?,
            ctx.layout.extra_slot(PREVIOUS_CLOCK)?,
        );
        let t = self.input.epochs[epoch].time.sow;
        // In either direction the end of a span the pass meets first is the previous
        // epoch of the other.
        let (lo, hi) = self.span(epoch)?;
        let other = if epoch == lo { hi } else { lo };
        if prev.epoch != other || (t - prev.time).abs() > MAX_INTERVAL_S {
            return None;
        }
        let extra = &ctx.correction.extra;
        let bias = extra[clock_slot];
        let (a, now) = self.look::<N>(epoch, ctx, bias);
        // Where the updates since say the antenna and the clock were then.
        let moved =
            prev.c_ne.transpose() * Vector3::new(extra[copy_r_slot], extra[copy_r_slot + 1], extra[copy_r_slot + 2]);
        let bias_then = prev.bias + extra[copy_b_slot];
        let mut rows: Vec<(f64, SMatrix<f64, 1, N>, f64, u32)> = Vec::with_capacity(now.len());
        for s in &now {
            let Some(p) = prev.sats.iter().find(|p| p.label == s.label) else {
                continue;
            };
            if !self.tracked(s.label, lo, hi) {
                continue;
            }
            let predicted = (s.model + bias) - (p.model - p.e.dot(&moved) + bias_then);
            let z = predicted - (s.phase - p.phase);
            let e_now = a.c_ne * s.e;
            let e_then = prev.c_ne * p.e;
            let mut h = -(e_now.transpose() * a.h_pos);
            h[(0, clock)] = -1.0;
            for i in 0..3 {
                h[(0, copy_r + i)] = -e_then[i];
            }
            h[(0, copy_b)] = 1.0;
            let var = sd * sd * (s.weight * s.weight + p.weight * p.weight);
            rows.push((z, h, var, s.label));
        }
        if rows.len() < 2 {
            return None;
        }
        let mut zs: Vec<f64> = rows.iter().map(|r| r.0).collect();
        let median = median(&mut zs)?;
        let wavelength = C_LIGHT / self.input.epochs[epoch].satellites[0].frequency;
        let refused = rows
            .iter()
            .map(|r| (r.0 - median).abs() > (5.0 * r.2.sqrt()).max(wavelength / 4.0))
            .collect();
        Some(per_satellite(&rows, refused))
    }
    fn settle(&mut self, epoch: usize, ctx: &Context<'_>) -> Vec<Snapshot<N>> {
        let (Some(clock), Some(clock_slot), Some(_), Some(_)) = (
            ctx.layout.offset(CLOCK),
            ctx.layout.extra_slot(CLOCK),
            ctx.layout.offset(PREVIOUS_POSITION),
            ctx.layout.offset(PREVIOUS_CLOCK),
        ) else {
            return Vec::new();
        };
        let Some((lo, hi)) = self.span(epoch).filter(|_| self.sd().is_some()) else {
            return Vec::new();
        };
        // The second end of a span the pass meets closes its difference: nothing to keep.
        let other = if epoch == lo { hi } else { lo };
        if self.previous.as_ref().is_some_and(|p| p.epoch == other) {
            self.previous = None;
            return Vec::new();
        }
        let bias = ctx.correction.extra[clock_slot];
        let (a, sats) = self.look::<N>(epoch, ctx, bias);
        self.previous = Some(Previous {
            epoch,
            time: self.input.epochs[epoch].time.sow,
            c_ne: a.c_ne,
            bias,
            sats,
        });
        let mut unit = SMatrix::<f64, 1, N>::zeros();
        unit[clock] = 1.0;
        vec![
            Snapshot {
                block: PREVIOUS_POSITION,
                rows: (0..3).map(|i| -a.h_pos.row(i)).collect(),
            },
            Snapshot {
                block: PREVIOUS_CLOCK,
                rows: vec![unit],
            },
        ]
    }
}
