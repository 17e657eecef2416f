//! The smoothed solution: the optimal combination of the forward and the reverse filter
//! (two-filter smoother, Fraser & Potter 1969; Gelb 1974, Ch. 5; Groves 2013, Ch. 3).
//!
//! At an IMU epoch `t` the forward pass has used the measurements up to `t`, the reverse
//! pass those after `t` (measurements never sit on IMU epochs: they are applied between
//! samples), so their errors `x_f`, `x_b` are independent with covariances `P_f`, `P_b`.
//! Their minimum-variance combination is
//!
//! `x_s = x_f - K (x_f - x_b)`, `K = P_f (P_f + P_b)^-1`, `P_s = (I - K) P_f`,
//!
//! and `x_f - x_b` is known without the truth: it is the difference of the two estimates
//! in error-state coordinates, `[est_f - est_b (position, velocity, attitude), b_b - b_f
//! (IMU errors)]`. The smoothed estimate is the forward one corrected by `K (x_f - x_b)`,
//! exactly like a filter feedback. `P_f` and `P_b` are the covariances the two passes carry
//! at the epoch; `K` is recomputed whenever one of them changes.
//!
//! Memory and threads: a pass that runs first stores its navigation state at every IMU
//! epoch and its covariance (upper triangle) and IMU error estimates once per change
//! ([`PassStore`], a [`crate::spill::SpillStack`] that keeps a memory budget and moves
//! the rest to a temporary file); the other pass combines epoch by epoch as it goes
//! ([`Merge`]), so neither the second pass nor the smoothed solution is ever held at the
//! full rate — the smoothed one streams to a [`SolutionSink`] (the SBET writer) and is
//! kept only decimated. Run at once, the two passes meet where their speeds bring them
//! together: each stores the epochs it claims from its end of the record, exchanges
//! stores with the other at the [`Meeting`] and combines the rest ([`PassHalf`]); the
//! combination does not depend on which pass was stored or on the order of the epochs,
//! so both schedules give the same numbers bit for bit. With a solution sink, a pass run
//! at once with the other hands the epochs it combines to a combining thread
//! ([`offload`]): the meeting leaves the faster pass less to combine, and its core then
//! takes the slower pass's combination.
//!
//! The forward-minus-reverse separation has the covariance `P_f + P_b`, and
//! `P_s = P_f P_b / (P_f + P_b) <= (P_f + P_b) / 4` for every scalar component, with
//! equality when both passes are equally good: the smoothed error is at most half the
//! separation (in the RMS sense).

use crate::blocks::{ImuCorrection, MAX_EXTRA};
use crate::error_model::{axpy, correct_nav_scaled, nav_error_scaled, LocalScale, StateLayout, ATT};
use crate::filter::{euler_sd, Decimated, Epoch, EpochView, PassSink, SolutionSample, SolutionSink, MAX_STATES};
use crate::imu::ImuSample;
use crate::mechanization::NavState;
use crate::spill::SpillStack;
use crate::CoreError;
use nalgebra::{Quaternion, SMatrix, SVector, UnitQuaternion, Vector3};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::{Condvar, Mutex};

/// Values of a stored epoch: time, latitude, longitude, height, `v_n`, `q_nb` (i, j, k, w),
/// and the ordinal of the covariance it carries.
const EPOCH_WIDTH: usize = 12;
/// Values of a stored correction's IMU part (five 3-vectors); its aiding sources' part
/// follows ([`PassStore`]).
const CORRECTION_WIDTH: usize = 15;
/// The error of a pass that stopped because the other pass failed or the run was
/// interrupted (not a failure of its own).
const KNOCK_ON: &str = "stopped: the other pass ended early";

/// Whether `e` is the error of a pass that stopped because the other pass failed or the
/// run was interrupted, rather than a failure of its own.
pub fn is_knock_on(e: &CoreError) -> bool {
    matches!(e, CoreError::Output(m) if m == KNOCK_ON)
}

/// Most epochs between two looks at the stop flag and two progress counts.
const PROGRESS_STEP: usize = 1 << 14;

/// How the two passes of a smoothed run are scheduled and stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SmootherSettings {
    /// Run the forward and the reverse pass at once on two threads (module docs); the
    /// result is bit for bit the one of the passes run one after the other.
    pub concurrent: bool,
    /// Bytes of stored pass states kept in memory; the rest waits in an anonymous
    /// temporary file ([`crate::spill`]).
    pub memory_bytes: usize,
}

impl Default for SmootherSettings {
    fn default() -> Self {
        Self {
            concurrent: true,
            memory_bytes: 256_000_000,
        }
    }
}

/// The upper triangle of `p` mirrored: the form in which both passes' covariances enter
/// the combination, stored or not, so that the result does not depend on which pass was
/// stored.
fn mirrored<const N: usize>(p: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    let mut s = *p;
    for r in 0..N {
        for c in r + 1..N {
            s[(c, r)] = p[(r, c)];
        }
    }
    s
}

/// The Cholesky factor of `a + b` (both symmetric), `L` by rows, and the reciprocals of
/// its diagonal; `None` unless `a + b` is positive definite. A state without variance in
/// both (an inactive one beyond the layout, [`crate::error_model::CAPACITIES`], whose row
/// and column are zero) is left out: its row of `L` and its reciprocal are zero, so it
/// gets no gain.
#[allow(clippy::type_complexity)]
fn cholesky<const N: usize>(a: &SMatrix<f64, N, N>, b: &SMatrix<f64, N, N>) -> Option<([[f64; N]; N], [f64; N])> {
    let mut l = [[0.0; N]; N];
    let mut inv = [0.0; N];
    for j in 0..N {
        if a[(j, j)] == 0.0 && b[(j, j)] == 0.0 {
            continue;
        }
        let mut d = a[(j, j)] + b[(j, j)];
        for x in &l[j][..j] {
            d -= x * x;
        }
        if !(d > 0.0) {
            return None;
        }
        let ljj = d.sqrt();
        l[j][j] = ljj;
        inv[j] = 1.0 / ljj;
        for i in j + 1..N {
            let mut v = a[(i, j)] + b[(i, j)];
            for (x, y) in l[i][..j].iter().zip(&l[j][..j]) {
                v -= x * y;
            }
            l[i][j] = v * inv[j];
        }
    }
    Some((l, inv))
}

/// The states of the blocks the combination leaves out ([`crate::blocks::ErrorBlock::combined`]).
fn uncombined(layout: &StateLayout) -> Vec<usize> {
    layout
        .blocks()
        .filter(|(_, b)| !b.combined())
        .flat_map(|(o, b)| o..o + b.dim())
        .collect()
}

/// `p` with the rows and columns `states` zero: the covariance of the others' marginal,
/// in which the combination skips those states.
fn without<const N: usize>(p: &SMatrix<f64, N, N>, states: &[usize]) -> SMatrix<f64, N, N> {
    let mut q = *p;
    for &i in states {
        q.row_mut(i).fill(0.0);
        q.column_mut(i).fill(0.0);
    }
    q
}

/// `y *= a`.
fn scale<const N: usize>(y: &mut [f64; N], a: f64) {
    for y in y.iter_mut() {
        *y *= a;
    }
}

/// One pass at one epoch as the combination sees it.
struct Side<'a, const N: usize> {
    state: &'a NavState,
    /// Symmetric ([`mirrored`]).
    p: &'a SMatrix<f64, N, N>,
    correction: &'a ImuCorrection,
    /// Changes whenever `p` changes.
    key: u64,
}

/// One pass, stored epoch by epoch in the order it ran (a stack: the other pass, running
/// the other way, takes the epochs back newest first): its navigation state at every
/// epoch, and per change of the covariance its upper triangle and the IMU error
/// estimates.
#[derive(Debug)]
pub struct PassStore<const N: usize> {
    epochs: SpillStack,
    changes: SpillStack,
    /// Bytes the two stacks may hold in memory together.
    memory_bytes: usize,
    /// Index of the epoch stored first, and +1 (forward) or -1 (reverse) per epoch.
    first_index: usize,
    step: isize,
    last_version: Option<u64>,
    /// Changes stored so far (the ordinal of the newest).
    ordinal: u64,
    scratch: Vec<f64>,
    /// The change loaded for [`PassStore::pop`]: its ordinal, covariance, correction.
    loaded: Option<u64>,
    p: SMatrix<f64, N, N>,
    correction: ImuCorrection,
    state: NavState,
}

impl<const N: usize> PassStore<N> {
    const TRIANGLE: usize = N * (N + 1) / 2;
    /// The aiding sources' estimates stored per change: the room for them, or fewer where
    /// the state vector cannot hold as many.
    const EXTRA: usize = if N - crate::error_model::CORE_DIM < MAX_EXTRA {
        N - crate::error_model::CORE_DIM
    } else {
        MAX_EXTRA
    };

    /// An empty store for a pass whose first stored epoch is `first_index`, running
    /// forward in time (`forward`) or backward; about `memory_bytes` stay in memory.
    pub fn new(first_index: usize, forward: bool, memory_bytes: usize) -> Self {
        Self {
            epochs: SpillStack::new(EPOCH_WIDTH),
            changes: SpillStack::new(Self::TRIANGLE + CORRECTION_WIDTH + Self::EXTRA),
            memory_bytes,
            first_index,
            step: if forward { 1 } else { -1 },
            last_version: None,
            ordinal: 0,
            scratch: vec![0.0; Self::TRIANGLE + CORRECTION_WIDTH + Self::EXTRA],
            loaded: None,
            p: SMatrix::zeros(),
            correction: ImuCorrection::default(),
            state: NavState::default(),
        }
    }

    /// Number of epochs stored.
    pub fn len(&self) -> usize {
        self.epochs.len()
    }

    /// Whether no epoch is stored.
    pub fn is_empty(&self) -> bool {
        self.epochs.is_empty()
    }

    /// The most bytes that waited in the temporary file.
    pub fn peak_spilled_bytes(&self) -> usize {
        self.epochs.peak_spilled_bytes() + self.changes.peak_spilled_bytes()
    }

    /// Whether a stack may take another chunk of `chunk_bytes` within the budget.
    fn room(&self, chunk_bytes: usize) -> bool {
        self.epochs.memory_bytes() + self.changes.memory_bytes() + chunk_bytes <= self.memory_bytes
    }

    /// Index of the epoch `len` epochs after the first.
    fn index_at(&self, len: usize) -> Option<usize> {
        self.first_index.checked_add_signed(self.step * len as isize)
    }

    /// Stores the epoch `v`, which must follow the one stored before it.
    ///
    /// # Errors
    /// An epoch out of order; a failed write of the temporary file.
    pub fn push(&mut self, v: &EpochView<'_, N>) -> Result<(), CoreError> {
        if self.index_at(self.len()) != Some(v.index) {
            return Err(CoreError::InvalidParameter {
                name: "smoother",
                reason: format!("the pass store takes the epochs of one pass in order (got {})", v.index),
            });
        }
        if self.last_version != Some(v.p_version) {
            self.last_version = Some(v.p_version);
            self.ordinal += 1;
            let mut k = 0;
            for r in 0..N {
                for c in r..N {
                    self.scratch[k] = v.p[(r, c)];
                    k += 1;
                }
            }
            let c = v.correction;
            for f in [c.accel_bias, c.gyro_drift, c.accel_scale, c.gyro_scale, c.lever_arm] {
                self.scratch[k..k + 3].copy_from_slice(f.as_slice());
                k += 3;
            }
            self.scratch[k..k + Self::EXTRA].copy_from_slice(&c.extra[..Self::EXTRA]);
            let room = self.room(self.changes.chunk_bytes());
            self.changes.push(&self.scratch, room)?;
        }
        let s = v.state;
        let q = s.q_nb.coords;
        let rec = [
            s.time,
            s.lat,
            s.lon,
            s.height,
            s.v_n.x,
            s.v_n.y,
            s.v_n.z,
            q.x,
            q.y,
            q.z,
            q.w,
            self.ordinal as f64,
        ];
        let room = self.room(self.epochs.chunk_bytes());
        self.epochs.push(&rec, room)
    }

    /// Takes back the newest epoch, which must be `index`: afterwards [`PassStore::side`]
    /// shows it.
    ///
    /// # Errors
    /// An empty store or another epoch; a failed read of the temporary file.
    fn pop(&mut self, index: usize) -> Result<(), CoreError> {
        let newest = self.len().checked_sub(1).and_then(|l| self.index_at(l));
        let mut rec = [0.0; EPOCH_WIDTH];
        if newest != Some(index) || !self.epochs.pop(&mut rec)? {
            return Err(CoreError::InvalidParameter {
                name: "smoother",
                reason: format!("the stored pass has no epoch {index} to combine"),
            });
        }
        self.state = NavState {
            time: rec[0],
            lat: rec[1],
            lon: rec[2],
            height: rec[3],
            v_n: Vector3::new(rec[4], rec[5], rec[6]),
            q_nb: UnitQuaternion::new_unchecked(Quaternion::new(rec[10], rec[7], rec[8], rec[9])),
        };
        let ordinal = rec[11] as u64;
        if self.loaded != Some(ordinal) {
            let mut scratch = std::mem::take(&mut self.scratch);
            let found = self.changes.pop(&mut scratch)?;
            if !found || ordinal != self.changes.len() as u64 + 1 {
                return Err(CoreError::InvalidParameter {
                    name: "smoother",
                    reason: format!("the stored pass lost its covariance of epoch {index}"),
                });
            }
            let mut k = 0;
            for r in 0..N {
                for c in r..N {
                    self.p[(r, c)] = scratch[k];
                    self.p[(c, r)] = scratch[k];
                    k += 1;
                }
            }
            let f = |k: usize| Vector3::new(scratch[k], scratch[k + 1], scratch[k + 2]);
            let mut extra = [0.0; MAX_EXTRA];
            extra[..Self::EXTRA].copy_from_slice(&scratch[k + 15..k + 15 + Self::EXTRA]);
            self.correction = ImuCorrection {
                accel_bias: f(k),
                gyro_drift: f(k + 3),
                accel_scale: f(k + 6),
                gyro_scale: f(k + 9),
                lever_arm: f(k + 12),
                extra,
            };
            self.scratch = scratch;
            self.loaded = Some(ordinal);
        }
        Ok(())
    }

    fn side(&self) -> Side<'_, N> {
        Side {
            state: &self.state,
            p: &self.p,
            correction: &self.correction,
            key: self.loaded.unwrap_or(0),
        }
    }
}

impl<const N: usize> PassSink<N> for PassStore<N> {
    fn epoch(&mut self, v: &EpochView<'_, N>) -> Result<(), CoreError> {
        self.push(v)
    }
}

/// The combination for one pair of covariances: with `S = P_f + P_b = L L^T` (Cholesky)
/// and `W = L^-1 P_f`, the gain is `K = P_f S^-1 = W^T L^-1` and `P_s = P_f - P_f S^-1 P_f
/// = P_f - W^T W` (only its diagonal and attitude block are needed). `K` is formed once
/// per change of either covariance (a factorization and two triangular solves), so each
/// epoch costs one matrix-vector product. Nothing in it depends on the epoch it was
/// computed at, so the result does not depend on the order of the epochs.
struct Gain<const N: usize> {
    keys: (u64, u64),
    k: SMatrix<f64, N, N>,
    sd: [f64; MAX_STATES],
    p_att: nalgebra::Matrix3<f64>,
}

impl<const N: usize> Gain<N> {
    fn new(f: &Side<'_, N>, b: &Side<'_, N>) -> Result<Self, CoreError> {
        let Some((l, inv)) = cholesky(f.p, b.p) else {
            return Err(CoreError::InvalidParameter {
                name: "smoother",
                reason: format!(
                    "forward plus reverse covariance is not positive definite at {} s",
                    f.state.time
                ),
            });
        };
        // Both substitutions take all N right-hand sides at once, a row at a time (the
        // rows of W and of K^T as arrays: the inner loops run over contiguous memory).
        // W = L^-1 P_f.
        let mut w = [[0.0; N]; N];
        for i in 0..N {
            let mut row = [0.0; N];
            for (c, x) in row.iter_mut().enumerate() {
                *x = f.p[(i, c)];
            }
            for k in 0..i {
                axpy(&mut row, -l[i][k], &w[k]);
            }
            scale(&mut row, inv[i]);
            w[i] = row;
        }
        // The diagonal and the attitude block of W^T W, every element summed over the rows
        // of W in order (as `Iterator::sum` does, from -0.0), all elements side by side.
        let mut ww = [-0.0; N];
        let mut ww_att = [[-0.0; 3]; 3];
        for row in &w {
            for (acc, x) in ww.iter_mut().zip(row) {
                *acc += x * x;
            }
            for (r, acc) in ww_att.iter_mut().enumerate() {
                for (c, a) in acc.iter_mut().enumerate() {
                    *a += row[ATT + r] * row[ATT + c];
                }
            }
        }
        let mut sd = [f64::NAN; MAX_STATES];
        for (i, x) in sd.iter_mut().enumerate().take(N) {
            *x = (f.p[(i, i)] - ww[i]).max(0.0).sqrt();
        }
        let p_att = nalgebra::Matrix3::from_fn(|r, c| f.p[(ATT + r, ATT + c)] - ww_att[r][c]);
        // K^T = L^-T W, by rows from the last; K's column c is the row c of K^T.
        let mut kt = [[0.0; N]; N];
        for i in (0..N).rev() {
            let mut row = w[i];
            for j in i + 1..N {
                axpy(&mut row, -l[j][i], &kt[j]);
            }
            scale(&mut row, inv[i]);
            kt[i] = row;
        }
        let k = SMatrix::<f64, N, N>::from_fn(|r, c| kt[c][r]);
        Ok(Self {
            keys: (f.key, b.key),
            k,
            sd,
            p_att,
        })
    }

    /// `K d`.
    fn apply(&self, d: &SVector<f64, N>) -> SVector<f64, N> {
        self.k * d
    }
}

/// The combining end of one pass: it takes that pass's epochs as they come, takes the
/// other pass's epochs back from its [`PassStore`], and combines the two into the
/// smoothed solution (kept decimated, and every epoch to an optional [`SolutionSink`]).
pub struct Merge<const N: usize> {
    stored: PassStore<N>,
    /// Whether the live epochs are the forward pass's.
    live_is_forward: bool,
    live_key: Option<u64>,
    live_p: SMatrix<f64, N, N>,
    gain: Option<Gain<N>>,
    /// The states the combination leaves out ([`uncombined`]), found at the first
    /// combination.
    apart: Option<Vec<usize>>,
    /// The smoothed solution, decimated.
    pub smoothed: Decimated,
    solution: Option<Box<dyn SolutionSink + Send>>,
}

impl<const N: usize> Merge<N> {
    /// Combines the live pass (the forward one when `live_is_forward`) with `stored`;
    /// `smoothed` keeps the decimated solution.
    pub fn new(
        stored: PassStore<N>,
        live_is_forward: bool,
        smoothed: Decimated,
        solution: Option<Box<dyn SolutionSink + Send>>,
    ) -> Self {
        Self {
            stored,
            live_is_forward,
            live_key: None,
            apart: None,
            live_p: SMatrix::zeros(),
            gain: None,
            smoothed,
            solution,
        }
    }

    /// Whether every stored epoch has been combined.
    pub fn is_complete(&self) -> bool {
        self.stored.is_empty()
    }

    /// The most bytes of the stored pass that waited in the temporary file.
    pub fn peak_spilled_bytes(&self) -> usize {
        self.stored.peak_spilled_bytes()
    }

    /// Whether the combination feeds a solution sink (every epoch then costs a full
    /// combination, worth a thread of its own: [`offload`]).
    pub fn has_solution(&self) -> bool {
        self.solution.is_some()
    }

    /// Finishes the solution sink ([`SolutionSink::finish`]), if there is one.
    ///
    /// # Errors
    /// The sink's.
    pub fn finish_solution(&mut self) -> Result<(), CoreError> {
        self.solution.as_mut().map_or(Ok(()), |s| s.finish())
    }

    /// Combines the live epoch `v` with the stored one of the same index.
    fn combine(&mut self, layout: &StateLayout, v: &EpochView<'_, N>) -> Result<(), CoreError> {
        let k = v.index;
        self.stored.pop(k)?;
        let wants_sigmas = self.solution.as_ref().is_some_and(|s| s.wants_sigmas(k));
        if !self.smoothed.keeps(k) && self.solution.is_none() {
            return Ok(());
        }
        if self.live_key != Some(v.p_version) {
            self.live_key = Some(v.p_version);
            self.live_p = mirrored(v.p);
        }
        let live = Side {
            state: v.state,
            p: &self.live_p,
            correction: v.correction,
            key: v.p_version,
        };
        let stored = self.stored.side();
        let (f, b) = if self.live_is_forward {
            (live, stored)
        } else {
            (stored, live)
        };
        if self.gain.as_ref().is_none_or(|g| g.keys != (f.key, b.key)) {
            let apart = self.apart.get_or_insert_with(|| uncombined(layout));
            self.gain = Some(if apart.is_empty() {
                Gain::new(&f, &b)?
            } else {
                let (pf, pb) = (without(f.p, apart), without(b.p, apart));
                Gain::new(&Side { p: &pf, ..f }, &Side { p: &pb, ..b })?
            });
        }
        let g = self.gain.as_ref().expect("computed above");
        // x_f - x_b in the filter's error coordinates, at the forward state's scale.
        let scale = LocalScale::at(f.state);
        let mut d = SVector::<f64, N>::zeros();
        d.fixed_rows_mut::<9>(0)
            .copy_from(&nav_error_scaled(f.state, b.state, &scale));
        for (i, (o, n)) in layout.block_sizes().enumerate() {
            let diff = layout.estimate(b.correction, i) - layout.estimate(f.correction, i);
            match n {
                3 => d.fixed_rows_mut::<3>(o).copy_from(&diff),
                n => d.rows_mut(o, n).copy_from(&diff.rows(0, n)),
            }
        }
        let c = g.apply(&d);
        let mut state = *f.state;
        correct_nav_scaled(&mut state, &c.fixed_rows::<9>(0).into_owned(), &scale);
        let mut correction = *f.correction;
        layout.feed_back_imu(&c, &mut correction);
        let keep = self.smoothed.keeps(k);
        // Euler-angle sigmas at the smoothed attitude, where they are used.
        let sd_euler = if keep || wants_sigmas {
            euler_sd(&state.q_nb, &g.p_att)
        } else {
            Vector3::repeat(f64::NAN)
        };
        let sd = g.sd;
        if let Some(sink) = self.solution.as_deref_mut() {
            let (f_b, w_b) = v.body_rates(&correction);
            sink.sample(&SolutionSample {
                index: k,
                state: &state,
                specific_force_b: f_b,
                angular_rate_b: w_b,
                sd: &sd,
                sd_euler: &sd_euler,
            })?;
        }
        if keep {
            self.smoothed.push(
                k,
                Epoch {
                    state,
                    sd,
                    sd_euler,
                    correction,
                },
            );
        }
        Ok(())
    }
}

/// Live epochs handed to a combining thread at a time.
const OFFLOAD_EPOCHS: usize = 4096;
/// Batches on their way to a combining thread, at most.
const OFFLOAD_IN_FLIGHT: usize = 4;

/// A live epoch as the combining thread gets it; its covariance and IMU error estimates
/// come once per change, in [`Batch::changes`], its raw sample from the record (a pass
/// shows the sample `index` at epoch `index`).
#[derive(Clone, Copy)]
struct LiveEpoch {
    index: usize,
    state: NavState,
    dt: f64,
    version: u64,
}

/// A covariance of the live pass and the IMU error estimates that go with it.
#[derive(Clone, Copy)]
struct Change<const N: usize> {
    version: u64,
    p: SMatrix<f64, N, N>,
    correction: ImuCorrection,
}

/// Consecutive live epochs and the changes of covariance among them, in order.
struct Batch<const N: usize> {
    epochs: Vec<LiveEpoch>,
    changes: Vec<Change<N>>,
}

impl<const N: usize> Batch<N> {
    fn new() -> Self {
        Self {
            epochs: Vec::with_capacity(OFFLOAD_EPOCHS),
            changes: Vec::new(),
        }
    }
}

/// What a pass sends its combining thread: the combination once, at the meeting, then
/// its live epochs.
enum ToCombiner<const N: usize> {
    Start(Box<Merge<N>>),
    Epochs(Batch<N>),
}

/// The pass's end of a combining thread ([`offload`]).
pub struct Offload<const N: usize> {
    tx: SyncSender<ToCombiner<N>>,
    /// Batches the combining thread has emptied, for reuse.
    emptied: Receiver<Batch<N>>,
    batch: Batch<N>,
    last_version: Option<u64>,
}

impl<const N: usize> Offload<N> {
    fn send(&self, m: ToCombiner<N>) -> Result<(), CoreError> {
        // A combining thread that has hung up has failed: its error is the one reported.
        self.tx.send(m).map_err(|_| CoreError::Output(KNOCK_ON.into()))
    }

    fn push(&mut self, v: &EpochView<'_, N>) -> Result<(), CoreError> {
        if self.last_version != Some(v.p_version) {
            self.last_version = Some(v.p_version);
            self.batch.changes.push(Change {
                version: v.p_version,
                p: *v.p,
                correction: *v.correction,
            });
        }
        self.batch.epochs.push(LiveEpoch {
            index: v.index,
            state: *v.state,
            dt: v.dt,
            version: v.p_version,
        });
        if self.batch.epochs.len() == OFFLOAD_EPOCHS {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), CoreError> {
        if self.batch.epochs.is_empty() {
            return Ok(());
        }
        let next = self.emptied.try_recv().unwrap_or_else(|_| Batch::new());
        let full = std::mem::replace(&mut self.batch, next);
        self.send(ToCombiner::Epochs(full))
    }
}

/// The combining thread's end ([`offload`]).
pub struct Combiner<const N: usize> {
    rx: Receiver<ToCombiner<N>>,
    emptied: SyncSender<Batch<N>>,
}

impl<const N: usize> Combiner<N> {
    /// Combines what the pass sends until it hangs up: the combination then, or `None`
    /// when the pass never reached the meeting. On an error or a panic it tells
    /// `meeting`, so that both passes stop.
    ///
    /// # Errors
    /// The combination's ([`Merge`]).
    pub fn run(
        self,
        layout: &StateLayout,
        imu: &[ImuSample],
        meeting: &Meeting<N>,
    ) -> Result<Option<Merge<N>>, CoreError> {
        let _release = meeting.release_on_panic(None);
        let r = self.combine_all(layout, imu);
        if r.is_err() {
            meeting.fail();
        }
        r
    }

    fn combine_all(self, layout: &StateLayout, imu: &[ImuSample]) -> Result<Option<Merge<N>>, CoreError> {
        let mut merge = None;
        // The change the last batch ended with: its first epochs may still be under it.
        let mut carried: Option<Change<N>> = None;
        for m in self.rx.iter() {
            let mut batch = match m {
                ToCombiner::Start(m) => {
                    merge = Some(m);
                    continue;
                }
                ToCombiner::Epochs(b) => b,
            };
            let m = merge
                .as_deref_mut()
                .ok_or_else(|| CoreError::Output("smoother: live epochs before the combination".into()))?;
            // The batch's changes by reference: a covariance is copied once per batch, not
            // once per change.
            let mut changes = batch.changes.iter();
            let mut current = carried.as_ref();
            for e in &batch.epochs {
                if current.is_none_or(|c| c.version != e.version) {
                    current = changes.next();
                }
                let c = current
                    .filter(|c| c.version == e.version)
                    .ok_or_else(|| CoreError::Output(format!("smoother: no covariance for epoch {}", e.index)))?;
                let sample = imu
                    .get(e.index)
                    .ok_or_else(|| CoreError::Output(format!("smoother: no IMU sample {}", e.index)))?;
                m.combine(
                    layout,
                    &EpochView {
                        index: e.index,
                        state: &e.state,
                        correction: &c.correction,
                        p: &c.p,
                        p_version: e.version,
                        sample,
                        dt: e.dt,
                    },
                )?;
            }
            let last = current.copied();
            carried = last;
            batch.epochs.clear();
            batch.changes.clear();
            // The pass may have finished: then the batch is not needed.
            let _ = self.emptied.try_send(batch);
        }
        Ok(merge.map(|m| *m))
    }
}

/// A pass's end and a combining thread's end: a pass given the first
/// ([`PassHalf::offloading`]) sends the epochs it combines, from the meeting on, to the
/// thread that runs the second ([`Combiner::run`]), so that the filter and the
/// combination of one pass share the machine's cores — the pass that finishes first
/// leaves its core to the other's combination. The epochs are combined exactly as
/// the pass would have combined them itself.
pub fn offload<const N: usize>() -> (Offload<N>, Combiner<N>) {
    let (tx, rx) = sync_channel(OFFLOAD_IN_FLIGHT);
    let (emptied_tx, emptied) = sync_channel(OFFLOAD_IN_FLIGHT + 1);
    (
        Offload {
            tx,
            emptied,
            batch: Batch::new(),
            last_version: None,
        },
        Combiner {
            rx,
            emptied: emptied_tx,
        },
    )
}

/// Epochs a concurrent pass claims at a time: the passes meet within this many epochs of
/// where their speeds bring them together.
pub const CLAIM_EPOCHS: usize = 16_384;

/// Where the two passes of a concurrent run meet and hand their stores over. Each pass
/// claims the epochs it stores in blocks of [`CLAIM_EPOCHS`] from its end of the record
/// (the forward pass from the start up, the reverse pass from the end down) until the
/// claims touch: that epoch is the meeting, wherever the passes' speeds put it. There each
/// waits for the other's store and for its part of the solution sink (split at the
/// meeting by the thread that started the passes, [`Meeting::split_request`]), then
/// combines the rest of its pass with the other's store.
pub struct Meeting<const N: usize> {
    slots: Mutex<Slots<N>>,
    ready: Condvar,
}

struct Slots<const N: usize> {
    forward: Option<PassStore<N>>,
    reverse: Option<PassStore<N>>,
    failed: bool,
    /// The forward pass stores the epochs below `lo`, the reverse pass those from `hi` up.
    lo: usize,
    hi: usize,
    /// The meeting epoch, once the claims touch.
    met: Option<usize>,
    split: Split,
    /// The solution's parts: below the meeting (the reverse pass's), from it up.
    parts: [Option<Box<dyn SolutionSink + Send>>; 2],
}

/// Where the split of the solution sink stands.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Split {
    /// No sink: nothing to split.
    None,
    /// To be split at the meeting.
    Wanted,
    /// Asked of the starting thread.
    Asked,
    /// The parts are in the slots.
    Done,
}

impl<const N: usize> Meeting<N> {
    /// The meeting of passes over `n` epochs; `split`: a solution sink is to be split at
    /// the meeting.
    pub fn new(n: usize, split: bool) -> Self {
        Self {
            slots: Mutex::new(Slots {
                forward: None,
                reverse: None,
                failed: false,
                lo: 0,
                hi: n,
                met: None,
                split: if split { Split::Wanted } else { Split::None },
                parts: [None, None],
            }),
            ready: Condvar::new(),
        }
    }

    /// For a pass at epoch `index`, just past what it has claimed: its new claim's end
    /// (forward: the first epoch it does not store; reverse: the last it stores), or
    /// `None` when the claims touch (the passes meet); the knock-on error when the other
    /// pass has failed.
    fn claim(&self, index: usize, forward: bool) -> Result<Option<usize>, CoreError> {
        let mut s = self.slots.lock().map_err(|_| CoreError::Output(KNOCK_ON.into()))?;
        if s.failed {
            return Err(CoreError::Output(KNOCK_ON.into()));
        }
        if s.met.is_none() {
            if forward && index < s.hi {
                s.lo = s.hi.min(index + CLAIM_EPOCHS);
                return Ok(Some(s.lo));
            }
            if !forward && index >= s.lo {
                s.hi = s.lo.max((index + 1).saturating_sub(CLAIM_EPOCHS));
                return Ok(Some(s.hi));
            }
            let k = if forward { s.hi } else { s.lo };
            (s.lo, s.hi, s.met) = (k, k, Some(k));
            self.ready.notify_all();
        }
        Ok(None)
    }

    /// Leaves `mine` (the forward pass's store when `forward`) and waits for the other's
    /// store and for this pass's part of the solution sink.
    fn exchange(
        &self,
        mine: PassStore<N>,
        forward: bool,
    ) -> Result<(PassStore<N>, Option<Box<dyn SolutionSink + Send>>), CoreError> {
        let stopped = || CoreError::Output(KNOCK_ON.into());
        let mut s = self.slots.lock().map_err(|_| stopped())?;
        if forward {
            s.forward = Some(mine);
        } else {
            s.reverse = Some(mine);
        }
        self.ready.notify_all();
        loop {
            if s.failed {
                return Err(stopped());
            }
            let other = if forward { &s.reverse } else { &s.forward };
            if other.is_some() && matches!(s.split, Split::None | Split::Done) {
                let part = s.parts[usize::from(forward)].take();
                let other = if forward { s.reverse.take() } else { s.forward.take() };
                return Ok((other.expect("checked above"), part));
            }
            s = self.ready.wait(s).map_err(|_| stopped())?;
        }
    }

    /// For the thread that started the passes: waits up to `timeout` and returns the
    /// meeting epoch once, when the solution sink is to be split there (then hand the
    /// parts over with [`Meeting::provide`]).
    pub fn split_request(&self, timeout: std::time::Duration) -> Option<usize> {
        let due = |s: &Slots<N>| s.split == Split::Wanted && !s.failed && s.met.is_some();
        let mut s = self.slots.lock().ok()?;
        if !due(&s) {
            s = self.ready.wait_timeout(s, timeout).ok()?.0;
        }
        if !due(&s) {
            return None;
        }
        s.split = Split::Asked;
        s.met
    }

    /// The solution sink's parts, below the meeting and from it up.
    pub fn provide(&self, parts: [Box<dyn SolutionSink + Send>; 2]) {
        if let Ok(mut s) = self.slots.lock() {
            let [lower, upper] = parts;
            s.parts = [Some(lower), Some(upper)];
            s.split = Split::Done;
        }
        self.ready.notify_all();
    }

    /// For a pass that has come to the end of its epochs still storing (its claims reached
    /// the far end of the record before the other pass claimed any): the passes meet
    /// there, unless they have met already, so that the other pass hands over at its first
    /// epoch and the split is asked for.
    fn reach_end(&self, forward: bool) -> Result<(), CoreError> {
        let mut s = self.slots.lock().map_err(|_| CoreError::Output(KNOCK_ON.into()))?;
        if s.failed {
            return Err(CoreError::Output(KNOCK_ON.into()));
        }
        if s.met.is_none() {
            let k = if forward { s.hi } else { s.lo };
            (s.lo, s.hi, s.met) = (k, k, Some(k));
            self.ready.notify_all();
        }
        Ok(())
    }

    /// Tells a waiting pass that the other will not come (also when a thread panicked
    /// holding the lock: the flag is set all the same).
    pub fn fail(&self) {
        let mut s = self.slots.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        s.failed = true;
        drop(s);
        self.ready.notify_all();
    }

    /// A guard for a thread that takes part in the meeting: when the thread unwinds from a
    /// panic it tells the meeting (and sets `stop`, when given), so that no other thread
    /// waits for it.
    pub fn release_on_panic<'a>(&'a self, stop: Option<&'a AtomicBool>) -> ReleaseOnPanic<'a, N> {
        ReleaseOnPanic { meeting: self, stop }
    }
}

/// Fails the [`Meeting`] when the thread that holds it panics ([`Meeting::release_on_panic`]).
pub struct ReleaseOnPanic<'a, const N: usize> {
    meeting: &'a Meeting<N>,
    stop: Option<&'a AtomicBool>,
}

impl<const N: usize> Drop for ReleaseOnPanic<'_, N> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            if let Some(stop) = self.stop {
                stop.store(true, Ordering::Relaxed);
            }
            self.meeting.fail();
        }
    }
}

/// What a pass thread shares with the thread that started it.
#[derive(Clone, Copy)]
pub struct Control<'a> {
    /// Set to stop the pass (it ends with an error at its next look).
    pub stop: &'a AtomicBool,
    /// Epochs the pass has processed, updated every 1 % of a record of `total` epochs
    /// (and at least every 16 384 epochs).
    pub done: &'a AtomicUsize,
    /// Epochs in the record.
    pub total: usize,
}

impl Control<'_> {
    fn step(&self) -> usize {
        (self.total / 100).clamp(1, PROGRESS_STEP)
    }
}

/// The combination a storing pass takes up at the meeting: where it meets the other pass
/// (and gets its part of the solution sink).
pub struct Handover<'a, const N: usize> {
    /// The meeting.
    pub meeting: &'a Meeting<N>,
    /// Keeps the smoothed solution decimated.
    pub smoothed: Decimated,
}

/// What a pass's sink does at an epoch (boxed parts: their matrices are large).
enum Phase<const N: usize> {
    /// Stores the epochs until `until` (exclusive, in the pass's direction), then claims
    /// more at the [`Meeting`] or, the claims touching, hands the store over there (or
    /// keeps it, without one).
    Store { store: Box<PassStore<N>>, until: usize },
    /// Combines with the other pass.
    Merge(Box<Merge<N>>),
    /// Sends the epochs to a combining thread.
    Offloaded(Box<Offload<N>>),
    /// Between the two (a failed hand-over), or offloaded and finished.
    Done,
}

/// The sink of one pass of a smoothed run: its own decimated output, the store of its
/// first part and the combination of the rest (module docs).
pub struct PassHalf<'a, const N: usize> {
    layout: &'a StateLayout,
    forward: bool,
    /// The pass's own solution, decimated.
    pub own: Decimated,
    phase: Phase<N>,
    handover: Option<Handover<'a, N>>,
    /// Where the combination goes at the hand-over, when it feeds a solution sink.
    offload: Option<Offload<N>>,
    control: Control<'a>,
    count: usize,
    /// Count at which `done` is next updated.
    next_mark: usize,
}

impl<'a, const N: usize> PassHalf<'a, N> {
    /// A pass (forward in time when `forward`) that stores its epochs up to `until`
    /// (exclusive: forward the epochs below it, backward those from it up), then claims
    /// more at `handover`'s meeting until the passes meet, and combines the rest. Without a
    /// hand-over the pass only stores (`until` is then the record's end; with one, the
    /// start of the pass: the claims decide).
    pub fn storing(
        layout: &'a StateLayout,
        forward: bool,
        own: Decimated,
        store: PassStore<N>,
        until: usize,
        handover: Option<Handover<'a, N>>,
        control: Control<'a>,
    ) -> Self {
        let phase = Phase::Store {
            store: Box::new(store),
            until,
        };
        Self::with_phase(layout, forward, own, phase, handover, control)
    }

    /// A pass that combines every epoch with `merge` at once.
    pub fn merging(
        layout: &'a StateLayout,
        forward: bool,
        own: Decimated,
        merge: Merge<N>,
        control: Control<'a>,
    ) -> Self {
        Self::with_phase(layout, forward, own, Phase::Merge(Box::new(merge)), None, control)
    }

    fn with_phase(
        layout: &'a StateLayout,
        forward: bool,
        own: Decimated,
        phase: Phase<N>,
        handover: Option<Handover<'a, N>>,
        control: Control<'a>,
    ) -> Self {
        Self {
            layout,
            forward,
            own,
            phase,
            handover,
            offload: None,
            next_mark: control.step(),
            control,
            count: 0,
        }
    }

    /// The same pass, combining on the thread of `offload`'s combiner from the hand-over
    /// on, when the combination feeds a solution sink ([`offload`]); `None`: on its own.
    pub fn offloading(mut self, offload: Option<Offload<N>>) -> Self {
        self.offload = offload;
        self
    }

    /// Runs a pass of a concurrent pair on this sink (`pass` shows it every epoch, in the
    /// pass's order) and ends it (`finish`: a pass still storing hands over there): the
    /// pass's result and the sink.
    /// Whatever ends the pass — its own error, the other side's, a panic — is told to
    /// `meeting`, so that no thread waits for this one.
    ///
    /// # Errors
    /// The pass's error, or the knock-on error when the other side failed first.
    pub fn run<T>(
        mut self,
        meeting: &Meeting<N>,
        pass: impl FnOnce(&mut Self) -> Result<T, CoreError>,
    ) -> Result<(T, Self), CoreError> {
        let _release = meeting.release_on_panic(Some(self.control.stop));
        match pass(&mut self).and_then(|t| self.finish().map(|_| t)) {
            Ok(t) => Ok((t, self)),
            Err(e) => {
                meeting.fail();
                Err(e)
            }
        }
    }

    /// Ends the pass after its last epoch: a pass still storing there (its claims reached
    /// the far end of the record before the other pass claimed anything) meets the other
    /// pass at that end and hands its store over, so that the other pass, waiting or yet
    /// to come, combines every epoch with it; then the combining thread, if any, gets the
    /// last epochs.
    ///
    /// # Errors
    /// The knock-on error when the other pass or the combining thread has failed.
    fn finish(&mut self) -> Result<(), CoreError> {
        if matches!(self.phase, Phase::Store { .. }) {
            if let Some(h) = &self.handover {
                h.meeting.reach_end(self.forward)?;
                self.hand_over()?;
            }
        }
        self.finish_offload()
    }

    /// Sends the last epochs to the combining thread, if the pass has one, and lets it
    /// finish (its [`Combiner::run`] returns the combination).
    ///
    /// # Errors
    /// The knock-on error when the combining thread has failed.
    fn finish_offload(&mut self) -> Result<(), CoreError> {
        self.offload = None;
        match std::mem::replace(&mut self.phase, Phase::Done) {
            // Flushed, then dropped: the combining thread sees the pass hang up.
            Phase::Offloaded(mut o) => o.flush(),
            other => {
                self.phase = other;
                Ok(())
            }
        }
    }

    /// The pass's own output, and its store (a pass without a hand-over) or its
    /// combination (none when offloaded: the combining thread returns it).
    pub fn into_parts(self) -> (Decimated, Option<PassStore<N>>, Option<Merge<N>>) {
        match self.phase {
            Phase::Store { store, .. } => (self.own, Some(*store), None),
            Phase::Merge(m) => (self.own, None, Some(*m)),
            Phase::Offloaded(_) | Phase::Done => (self.own, None, None),
        }
    }

    fn hand_over(&mut self) -> Result<(), CoreError> {
        let Some(h) = self.handover.take() else {
            return Ok(());
        };
        let Phase::Store { store, .. } = std::mem::replace(&mut self.phase, Phase::Done) else {
            return Ok(());
        };
        let (other, part) = h.meeting.exchange(*store, self.forward)?;
        let merge = Box::new(Merge::new(other, self.forward, h.smoothed, part));
        self.phase = match self.offload.take() {
            Some(o) if merge.has_solution() => {
                o.send(ToCombiner::Start(merge))?;
                Phase::Offloaded(Box::new(o))
            }
            _ => Phase::Merge(merge),
        };
        Ok(())
    }
}

impl<const N: usize> PassSink<N> for PassHalf<'_, N> {
    fn epoch(&mut self, v: &EpochView<'_, N>) -> Result<(), CoreError> {
        self.count += 1;
        if self.count >= self.next_mark || self.count == self.control.total {
            self.next_mark = self.count + self.control.step();
            self.control.done.store(self.count, Ordering::Relaxed);
            if self.control.stop.load(Ordering::Relaxed) {
                return Err(CoreError::Output(KNOCK_ON.into()));
            }
        }
        PassSink::<N>::epoch(&mut self.own, v)?;
        if let Phase::Store { until, .. } = &mut self.phase {
            let stores = if self.forward {
                v.index < *until
            } else {
                v.index >= *until
            };
            if !stores {
                match self.handover.as_ref().map(|h| h.meeting.claim(v.index, self.forward)) {
                    Some(Ok(Some(end))) => *until = end,
                    Some(Err(e)) => return Err(e),
                    _ => self.hand_over()?,
                }
            }
        }
        match &mut self.phase {
            Phase::Store { store, .. } => store.push(v),
            Phase::Merge(m) => m.combine(self.layout, v),
            Phase::Offloaded(o) => o.push(v),
            Phase::Done => Err(CoreError::Output(KNOCK_ON.into())),
        }
    }
}

#[cfg(test)]
mod endings;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn claims_meet_where_the_passes_have_come() {
        const C: usize = CLAIM_EPOCHS;
        let n = 6 * C + 1000;
        let m = Meeting::<9>::new(n, false);
        // The forward pass runs three times as fast: four claims to the reverse pass's one.
        for k in 0..4 {
            assert_eq!(m.claim(k * C, true).unwrap(), Some((k + 1) * C));
        }
        assert_eq!(m.claim(n - 1, false).unwrap(), Some(n - C));
        // Up to the reverse pass's claim: a whole claim, a short one, then the meeting.
        assert_eq!(m.claim(4 * C, true).unwrap(), Some(5 * C));
        assert_eq!(m.claim(5 * C, true).unwrap(), Some(n - C));
        assert_eq!(m.claim(n - C, true).unwrap(), None);
        assert_eq!(m.claim(n - C - 1, false).unwrap(), None);
        assert_eq!(m.split_request(std::time::Duration::ZERO), None, "no sink to split");
        // The reverse pass first: it takes what is left of a short record at once.
        let m = Meeting::<9>::new(C / 2, true);
        assert_eq!(m.claim(C / 2 - 1, false).unwrap(), Some(0));
        assert_eq!(m.claim(0, true).unwrap(), None);
        assert_eq!(m.split_request(std::time::Duration::ZERO), Some(0));
        assert_eq!(m.split_request(std::time::Duration::ZERO), None, "asked once");
        // A pass that fails stops the other at its next claim.
        let m = Meeting::<9>::new(4 * C, true);
        assert_eq!(m.claim(0, true).unwrap(), Some(C));
        m.fail();
        assert!(m.claim(C, true).is_err_and(|e| is_knock_on(&e)));
        assert_eq!(m.split_request(std::time::Duration::ZERO), None);
    }

    /// A symmetric positive definite matrix with variances over several decades.
    fn spd(seed: f64) -> SMatrix<f64, 15, 15> {
        let a = SMatrix::<f64, 15, 15>::from_fn(|r, c| ((r * 31 + c * 17) as f64 * seed).sin());
        let d = SMatrix::<f64, 15, 15>::from_diagonal(&SVector::from_fn(|i, _| 10f64.powi(-(i as i32) / 3)));
        d * (a * a.transpose() + SMatrix::identity() * 0.1) * d
    }

    #[test]
    fn gain_is_the_two_filter_combination() {
        let (pf, pb) = (spd(0.37), spd(0.91) * 3.0);
        let state = NavState::default();
        let correction = ImuCorrection::default();
        let side = |p| Side {
            state: &state,
            p,
            correction: &correction,
            key: 1,
        };
        let g = Gain::new(&side(&pf), &side(&pb)).unwrap();
        // K = P_f (P_f + P_b)^-1 and P_s = P_f - K P_f, by nalgebra's own inverse.
        let k = pf * (pf + pb).try_inverse().unwrap();
        let ps = pf - k * pf;
        assert!(
            (g.k - k).abs().max() <= 1e-10 * k.abs().max(),
            "{}",
            (g.k - k).abs().max()
        );
        for i in 0..15 {
            assert!((g.sd[i] - ps[(i, i)].sqrt()).abs() <= 1e-9 * g.sd[i], "{i}");
        }
        let p_att = ps.fixed_view::<3, 3>(ATT, ATT);
        assert!((g.p_att - p_att).abs().max() <= 1e-9 * p_att.abs().max());
        // Not positive definite: refused with the epoch's time.
        let bad = -pf - pb;
        let e = Gain::new(&side(&pf), &side(&bad)).err().unwrap();
        assert!(e.to_string().contains("not positive definite"), "{e}");
    }
}
