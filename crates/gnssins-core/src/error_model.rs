//! The error-state model (the paper's eq. 2-6): layout of the state vector from blocks,
//! the continuous dynamics `dx/dt = F x + G w`, and their discretization.
//!
//! # Error definitions (estimate minus truth)
//!
//! * position `dr_n = [dlat (M + h), dlon (N + h) cos(lat), -dh]` (m, NED);
//! * velocity `dv_n` (m/s);
//! * attitude `eps` (rad, n frame), `c_nb_est = (I - [eps x]) c_nb_true`;
//! * IMU error blocks (see [`crate::blocks`]): what remains of each sensor error after
//!   the current compensation, e.g. `b_true - b_est` for a bias.
//!
//! # Core dynamics
//!
//! The 9 x 9 core of `F` is the local-level (NED) psi-angle error model in the form of
//! Shin (2001, Ch. 3) and Groves (2013, Ch. 14): transport-rate and curvature terms in
//! `F_rr`, `F_rv = I`; gravity gradient, Coriolis and centripetal terms in `F_vr`, `F_vv`;
//! `F_veps = [f_n x]`; the rotation of the n frame in `F_epsr`, `F_epsv`,
//! `F_epseps = -[omega_in_n x]`. White noise: velocity random walk on `dv_n` and angle
//! random walk on `eps`, per body axis and turned into the n frame,
//! `C_nb diag(n_x^2, n_y^2, n_z^2) C_bn` ([`CoreNoise`]; equal axes: `n^2 I`).
//!
//! # Discretization
//!
//! Over an interval `T` with `F` held at its value for the interval, the series of the
//! matrix exponential and of the van Loan integral `Q_d = int_0^T Phi(s) Q_c Phi(s)^T ds`
//! truncated after the terms that make a white velocity noise exact in position:
//! `Phi = I + F T + (F T)^2 / 2` and
//! `Q_d = Q_c T + (F Q_c + Q_c F^T) T^2 / 2 + F Q_c F^T T^3 / 3`
//! (van Loan 1978; Groves 2013, Ch. 3). At T = 0.05 s they agree with a 1000-step
//! integration to 1e-7 (`Phi`) and 1e-6 (`Q_d`) relative.

use crate::blocks::{ErrorBlock, ImuCorrection, MAX_BLOCK_DIM, MAX_EXTRA};
use crate::earth::{normal_gravity_from_sin, omega_en_n_from, omega_ie_n_from, radii_from_sin, OMEGA_IE};
use crate::kalman::Kalman;
use crate::mechanization::NavState;
use crate::CoreError;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// Number of core error states: position, velocity, attitude.
pub const CORE_DIM: usize = 9;
/// Index of the position error in the state vector.
pub const POS: usize = 0;
/// Index of the velocity error.
pub const VEL: usize = 3;
/// Index of the attitude error.
pub const ATT: usize = 6;

/// Which error a block models; used by measurements that see one directly.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BlockKind {
    /// Accelerometer bias (m/s^2).
    AccelBias,
    /// Gyro drift (rad/s).
    GyroDrift,
    /// Accelerometer scale factor.
    AccelScale,
    /// Gyro scale factor.
    GyroScale,
    /// A state of an aiding source (a barometer's bias), by the source's name for it: its
    /// estimate is kept in [`ImuCorrection::extra`].
    Aiding(&'static str),
    /// Antenna lever arm (m).
    LeverArm,
}

/// White noise of the core states: the sensors' random walks, per body axis x, y, z
/// (accelerometer and gyro triads whose axes differ, or a vehicle whose vibration does).
/// Their spectral densities `C_nb diag(n^2) C_bn` drive the velocity and attitude errors;
/// equal axes give `n^2 I` in any attitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoreNoise {
    /// Velocity random walk per body axis (m/s/sqrt(s)).
    pub velocity_random_walk: Vector3<f64>,
    /// Angle random walk per body axis (rad/sqrt(s)).
    pub angle_random_walk: Vector3<f64>,
}

impl CoreNoise {
    /// The same random walks on every axis.
    pub fn isotropic(velocity_random_walk: f64, angle_random_walk: f64) -> Self {
        Self {
            velocity_random_walk: Vector3::repeat(velocity_random_walk),
            angle_random_walk: Vector3::repeat(angle_random_walk),
        }
    }

    /// Whether all axes have the same random walks (the noise does not turn with the body).
    fn is_isotropic(&self) -> bool {
        let v = &self.velocity_random_walk;
        let a = &self.angle_random_walk;
        v.x == v.y && v.y == v.z && a.x == a.y && a.y == a.z
    }
}

/// Nominal quantities over one propagation interval, on which `F` depends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nominal {
    /// Navigation state.
    pub state: NavState,
    /// Rotation body to NED.
    pub c_nb: Matrix3<f64>,
    /// Mean compensated specific force over the interval, body frame (m/s^2).
    pub f_b: Vector3<f64>,
    /// Mean compensated angular rate over the interval, body frame (rad/s).
    pub omega_ib_b: Vector3<f64>,
}

/// The state vector: 9 core states then the error blocks, each of its own size.
pub struct StateLayout {
    blocks: Vec<Box<dyn ErrorBlock>>,
    /// First index of each block.
    offsets: Vec<usize>,
    /// Of an aiding source's block, where its estimates start in `ImuCorrection::extra`.
    extra: Vec<Option<usize>>,
    /// Each block's kind and size (no dynamic call where the smoother needs them at every
    /// epoch).
    kinds: Vec<(BlockKind, usize)>,
    dim: usize,
}

impl std::fmt::Debug for StateLayout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.blocks.iter().map(|b| b.name())).finish()
    }
}

/// The sizes of the state vector the filter is compiled for: a layout of another
/// dimension runs at the next larger one, the states beyond its own inactive (no
/// covariance, no dynamics, never measured).
pub const CAPACITIES: [usize; 10] = [9, 12, 15, 18, 21, 24, 27, 30, 33, 36];

impl StateLayout {
    /// A layout of the core states followed by `blocks` in the given order.
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] if a kind appears twice, a block's size is not 1 to
    /// [`MAX_BLOCK_DIM`], or the states exceed [`crate::filter::MAX_STATES`].
    pub fn new(blocks: Vec<Box<dyn ErrorBlock>>) -> Result<Self, CoreError> {
        let bad = |reason: String| Err(CoreError::InvalidParameter { name: "states", reason });
        let mut offsets = Vec::with_capacity(blocks.len());
        let mut extra = Vec::with_capacity(blocks.len());
        let mut slots = 0;
        let mut dim = CORE_DIM;
        for (i, b) in blocks.iter().enumerate() {
            if blocks[..i].iter().any(|o| o.kind() == b.kind()) {
                return bad(format!("block {} given twice", b.name()));
            }
            if !(1..=MAX_BLOCK_DIM).contains(&b.dim()) {
                return bad(format!(
                    "block {} has {} states (1 to {MAX_BLOCK_DIM})",
                    b.name(),
                    b.dim()
                ));
            }
            offsets.push(dim);
            dim += b.dim();
            if let BlockKind::Aiding(_) = b.kind() {
                extra.push(Some(slots));
                slots += b.dim();
            } else {
                extra.push(None);
            }
        }
        if slots > MAX_EXTRA {
            return bad(format!(
                "{slots} states of aiding sources are more than the {MAX_EXTRA} supported"
            ));
        }
        if dim > crate::filter::MAX_STATES {
            let names: Vec<String> = blocks.iter().map(|b| format!("{} {}", b.name(), b.dim())).collect();
            return bad(format!(
                "{dim} error states are more than the {} supported (9 core, {}): leave a block out",
                crate::filter::MAX_STATES,
                names.join(", ")
            ));
        }
        let kinds = blocks.iter().map(|b| (b.kind(), b.dim())).collect();
        Ok(Self {
            blocks,
            offsets,
            extra,
            kinds,
            dim,
        })
    }

    /// Total number of error states.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The size of the state vector the filter runs this layout at: the smallest of
    /// [`CAPACITIES`] that holds it.
    pub fn capacity(&self) -> usize {
        CAPACITIES.iter().copied().find(|&c| c >= self.dim).unwrap_or(self.dim)
    }

    /// The first index and the size of every block.
    pub fn block_sizes(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.offsets.iter().copied().zip(self.kinds.iter().map(|k| k.1))
    }

    /// The blocks with their first index.
    pub fn blocks(&self) -> impl Iterator<Item = (usize, &dyn ErrorBlock)> {
        self.offsets.iter().copied().zip(self.blocks.iter().map(|b| b.as_ref()))
    }

    /// Where the estimates of the aiding source's block `kind` start in
    /// [`ImuCorrection::extra`], if the layout has it.
    pub fn extra_slot(&self, kind: BlockKind) -> Option<usize> {
        self.blocks
            .iter()
            .zip(&self.extra)
            .find(|(b, _)| b.kind() == kind)
            .and_then(|(_, s)| *s)
    }

    /// First index of the block of `kind`, if the layout has one.
    pub fn offset(&self, kind: BlockKind) -> Option<usize> {
        self.blocks().find(|(_, b)| b.kind() == kind).map(|(o, _)| o)
    }

    /// Names of all states, in order (e.g. `"pos_n"`, `"accel_bias_x"`).
    pub fn state_names(&self) -> Vec<String> {
        let mut v: Vec<String> = [
            "pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d", "att_n", "att_e", "att_d",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        for (_, b) in self.blocks() {
            v.extend(b.state_names());
        }
        v
    }

    /// The estimated errors of `x` fed back (closed loop): the IMU blocks' into the
    /// compensation, the aiding sources' into [`ImuCorrection::extra`].
    pub fn feed_back_imu<const N: usize>(&self, x: &SVector<f64, N>, corr: &mut ImuCorrection) {
        for ((&o, b), slot) in self.offsets.iter().zip(&self.blocks).zip(&self.extra) {
            match slot {
                None => b.feed_back(&x.fixed_rows::<3>(o).into_owned(), corr),
                Some(s) => {
                    for i in 0..b.dim() {
                        corr.extra[s + i] += x[o + i];
                    }
                }
            }
        }
    }

    /// Moves the aiding sources' estimates in `corr` over `dt` seconds (negative in a
    /// reverse pass), [`ErrorBlock::advance_estimate`].
    pub fn advance_estimates(&self, corr: &mut ImuCorrection, dt: f64) {
        for ((b, slot), &(_, d)) in self.blocks.iter().zip(&self.extra).zip(&self.kinds) {
            if let Some(s) = slot {
                b.advance_estimate(&mut corr.extra[*s..*s + d], dt);
            }
        }
    }

    /// The current estimate of the layout's block number `index` in `corr` (its first
    /// `dim` elements; zero beyond).
    #[inline]
    pub fn estimate(&self, corr: &ImuCorrection, index: usize) -> Vector3<f64> {
        let (kind, d) = self.kinds[index];
        match (kind, self.extra[index]) {
            (BlockKind::AccelBias, _) => corr.accel_bias,
            (BlockKind::GyroDrift, _) => corr.gyro_drift,
            (BlockKind::AccelScale, _) => corr.accel_scale,
            (BlockKind::GyroScale, _) => corr.gyro_scale,
            (BlockKind::LeverArm, _) => corr.lever_arm,
            (BlockKind::Aiding(_), s) => {
                let s = s.unwrap_or(0);
                Vector3::from_fn(|i, _| if i < d { corr.extra[s + i] } else { 0.0 })
            }
        }
    }

    /// Initial standard deviations of the block states, in layout order after the core.
    pub fn initial_block_sd<const N: usize>(&self, sd: &mut SVector<f64, N>) {
        for (o, b) in self.blocks() {
            let d = b.dim();
            sd.rows_mut(o, d).copy_from(&b.initial_sd().rows(0, d));
        }
    }

    /// Continuous-time `F` and `Q_c` at `nom` (the random walks turned from the body axes
    /// into the navigation frame, [`CoreNoise`]).
    pub fn dynamics<const N: usize>(
        &self,
        nom: &Nominal,
        noise: &CoreNoise,
    ) -> (SMatrix<f64, N, N>, SMatrix<f64, N, N>) {
        let mut f = SMatrix::<f64, N, N>::zeros();
        f.fixed_view_mut::<9, 9>(0, 0).copy_from(&core_dynamics(nom));
        let mut q = SMatrix::<f64, N, N>::zeros();
        let vrw2 = noise.velocity_random_walk.component_mul(&noise.velocity_random_walk);
        let arw2 = noise.angle_random_walk.component_mul(&noise.angle_random_walk);
        if noise.is_isotropic() {
            q.fixed_view_mut::<3, 3>(VEL, VEL).fill_diagonal(vrw2.x);
            q.fixed_view_mut::<3, 3>(ATT, ATT).fill_diagonal(arw2.x);
        } else {
            let c = &nom.c_nb;
            let turn = |d: Vector3<f64>| c * Matrix3::from_diagonal(&d) * c.transpose();
            q.fixed_view_mut::<3, 3>(VEL, VEL).copy_from(&turn(vrw2));
            q.fixed_view_mut::<3, 3>(ATT, ATT).copy_from(&turn(arw2));
        }
        for (o, b) in self.blocks() {
            match b.dim() {
                // The IMU blocks: fixed-size copies (the propagation is the pass's hot path).
                3 => {
                    f.fixed_view_mut::<9, 3>(0, o).copy_from(&b.coupling(nom));
                    f.fixed_view_mut::<3, 3>(o, o).copy_from(&b.dynamics());
                    q.fixed_view_mut::<3, 3>(o, o).set_diagonal(&b.noise_psd());
                }
                d => {
                    f.view_mut((0, o), (9, d)).copy_from(&b.coupling(nom).columns(0, d));
                    f.view_mut((o, o), (d, d)).copy_from(&b.dynamics().view((0, 0), (d, d)));
                    let psd = b.noise_psd();
                    for i in 0..d {
                        q[(o + i, o + i)] = psd[i];
                    }
                }
            }
        }
        (f, q)
    }
}

/// The core error state of `est` with respect to `reference` (as defined in the module
/// docs: position in NED metres, velocity, attitude `eps` with
/// `c_est = (I - [eps x]) c_ref`).
pub fn nav_error(est: &NavState, reference: &NavState) -> SVector<f64, 9> {
    nav_error_scaled(est, reference, &LocalScale::at(reference))
}

/// Metres per radian of latitude (`M + h`) and of longitude (`(N + h) cos(lat)`) at a
/// state: the scale of the position error. It changes by parts in 1e8 over a covariance
/// interval, so a caller that needs many errors near one state can compute it once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalScale {
    /// `M + h` (m/rad).
    pub north: f64,
    /// `(N + h) cos(lat)` (m/rad).
    pub east: f64,
}

impl LocalScale {
    /// The scale at `s`.
    pub fn at(s: &NavState) -> Self {
        let (m, n) = crate::earth::radii(s.lat);
        Self {
            north: m + s.height,
            east: (n + s.height) * s.lat.cos(),
        }
    }
}

/// [`nav_error`] with the position scale given.
pub fn nav_error_scaled(est: &NavState, reference: &NavState, scale: &LocalScale) -> SVector<f64, 9> {
    let mut x = SVector::<f64, 9>::zeros();
    x[POS] = (est.lat - reference.lat) * scale.north;
    x[POS + 1] = (est.lon - reference.lon) * scale.east;
    x[POS + 2] = reference.height - est.height;
    x.fixed_rows_mut::<3>(VEL).copy_from(&(est.v_n - reference.v_n));
    // c_est c_ref^T = I - [eps x] for small eps: the rotation vector of c_ref c_est^T.
    let d = reference.q_nb * est.q_nb.inverse();
    x.fixed_rows_mut::<3>(ATT)
        .copy_from(&crate::attitude::rotation_vector_from_quat(&d));
    x
}

/// Removes an estimated core error `dx` (estimate minus truth) from `state`: the inverse
/// of [`nav_error`] to first order.
pub fn correct_nav(state: &mut NavState, dx: &SVector<f64, 9>) {
    correct_nav_scaled(state, dx, &LocalScale::at(state));
}

/// [`correct_nav`] with the position scale given.
pub fn correct_nav_scaled(state: &mut NavState, dx: &SVector<f64, 9>, scale: &LocalScale) {
    state.lat -= dx[POS] / scale.north;
    state.lon -= dx[POS + 1] / scale.east;
    state.height += dx[POS + 2];
    state.v_n -= dx.fixed_rows::<3>(VEL);
    let eps = dx.fixed_rows::<3>(ATT).into_owned();
    state.q_nb = nalgebra::UnitQuaternion::new_normalize(
        (crate::attitude::quat_from_rotation_vector(&eps) * state.q_nb).into_inner(),
    );
}

/// The 9 x 9 core of `F` (Shin 2001, Ch. 3): rows and columns position, velocity,
/// attitude.
pub fn core_dynamics(nom: &Nominal) -> SMatrix<f64, 9, 9> {
    let s = &nom.state;
    let (sl, cl) = s.lat.sin_cos();
    let tl = sl / cl;
    let (m, n) = radii_from_sin(sl);
    let (rm, rn) = (m + s.height, n + s.height);
    let (vn, ve, vd) = (s.v_n.x, s.v_n.y, s.v_n.z);
    let g = normal_gravity_from_sin(sl, s.height);
    let w = OMEGA_IE;
    let sec2 = 1.0 / (cl * cl);
    let w_ie = omega_ie_n_from(sl, cl);
    let w_en = omega_en_n_from(&s.v_n, rm, rn, tl);
    let f_n = nom.c_nb * nom.f_b;

    let mut f = SMatrix::<f64, 9, 9>::zeros();
    // Position error.
    f.fixed_view_mut::<3, 3>(POS, POS).copy_from(&Matrix3::new(
        -vd / rm,
        0.0,
        vn / rm,
        ve * tl / rn,
        -(vd + vn * tl) / rn,
        ve / rn,
        0.0,
        0.0,
        0.0,
    ));
    f.fixed_view_mut::<3, 3>(POS, VEL).copy_from(&Matrix3::identity());
    // Velocity error.
    f.fixed_view_mut::<3, 3>(VEL, POS).copy_from(&Matrix3::new(
        -2.0 * ve * w * cl / rm - ve * ve * sec2 / (rm * rn),
        0.0,
        vn * vd / (rm * rm) - ve * ve * tl / (rn * rn),
        2.0 * w * (vn * cl - vd * sl) / rm + vn * ve * sec2 / (rm * rn),
        0.0,
        (ve * vd + vn * ve * tl) / (rn * rn),
        2.0 * w * ve * sl / rm,
        0.0,
        -ve * ve / (rn * rn) - vn * vn / (rm * rm) + 2.0 * g / ((rm * rn).sqrt()),
    ));
    f.fixed_view_mut::<3, 3>(VEL, VEL).copy_from(&Matrix3::new(
        vd / rm,
        -2.0 * (w * sl + ve * tl / rn),
        vn / rm,
        2.0 * w * sl + ve * tl / rn,
        (vd + vn * tl) / rn,
        2.0 * w * cl + ve / rn,
        -2.0 * vn / rm,
        -2.0 * (w * cl + ve / rn),
        0.0,
    ));
    f.fixed_view_mut::<3, 3>(VEL, ATT)
        .copy_from(&crate::attitude::skew(&f_n));
    // Attitude error.
    f.fixed_view_mut::<3, 3>(ATT, POS).copy_from(&Matrix3::new(
        -w * sl / rm,
        0.0,
        ve / (rn * rn),
        0.0,
        0.0,
        -vn / (rm * rm),
        -w * cl / rm - ve * sec2 / (rm * rn),
        0.0,
        -ve * tl / (rn * rn),
    ));
    f.fixed_view_mut::<3, 3>(ATT, VEL).copy_from(&Matrix3::new(
        0.0,
        1.0 / rn,
        0.0,
        -1.0 / rm,
        0.0,
        0.0,
        0.0,
        -tl / rn,
        0.0,
    ));
    f.fixed_view_mut::<3, 3>(ATT, ATT)
        .copy_from(&(-crate::attitude::skew(&(w_ie + w_en))));
    f
}

/// Discretizes `F` and `Q_c` over `dt`: `(Phi, Q_d)` as in the module docs.
pub fn discretize<const N: usize>(
    f: &SMatrix<f64, N, N>,
    qc: &SMatrix<f64, N, N>,
    dt: f64,
) -> (SMatrix<f64, N, N>, SMatrix<f64, N, N>) {
    let ft = f * dt;
    let phi = SMatrix::<f64, N, N>::identity() + ft + 0.5 * ft * ft;
    let fq = f * qc;
    let qd = qc * dt + (fq + fq.transpose()) * (0.5 * dt * dt) + fq * f.transpose() * (dt * dt * dt / 3.0);
    (phi, qd)
}

/// Whether `F` and `Q_c` have the structure [`StateLayout::dynamics`] gives them: below
/// the core rows only the diagonal (every block is a diagonal first-order process driven
/// by white noise, coupled into the core alone), and `Q_c` without terms between the core
/// and the blocks or between block states.
fn is_block_diagonal_below_core<const N: usize>(f: &SMatrix<f64, N, N>, qc: &SMatrix<f64, N, N>) -> bool {
    (CORE_DIM..N).all(|i| (0..N).all(|j| i == j || (f[(i, j)] == 0.0 && qc[(i, j)] == 0.0 && qc[(j, i)] == 0.0)))
}

/// The time update of `kf` over `dt` with `F` and `Q_c` held over the interval: `x = Phi x`
/// and `P = Phi P Phi^T + Q_d` with `Phi` and `Q_d` of [`discretize`]. When `F` and `Q_c`
/// have the layout's structure (`F = [A B; 0 diag(d)]`, `Q_c = [Q_1 0; 0 diag(q)]`, `A`
/// and `Q_1` the 9 x 9 core) the products are formed by blocks, the same series term by
/// term:
///
/// * `Phi_11 = I + A T + A^2 T^2/2`, `Phi_12 = B T + (A B + B D) T^2/2`,
///   `Phi_22 = diag(e)`, `e = 1 + d T + d^2 T^2/2`;
/// * `Q_d,11 = Q_1 T + (A Q_1 + Q_1 A^T) T^2/2 + (A Q_1 A^T + B Q_2 B^T) T^3/3`,
///   `Q_d,12 = B diag(q (T^2/2 + d T^3/3))`, `Q_d,22 = diag(q (T + d T^2 + d^2 T^3/3))`;
/// * `P' = Phi P Phi^T + Q_d` with `Phi_21 = 0` and the diagonal `Phi_22`.
///
/// About a third of the dense arithmetic at 15 states. Otherwise the dense
/// [`discretize`] and [`Kalman::predict`].
///
/// Block states that drive each other (a receiver clock's bias and drift) but neither the
/// core nor any other block, without decay of their own and without correlated noise, are
/// propagated by the blocks as well: `Phi` is then block-diagonal between them (`S`) and
/// the rest (`R`), `Phi_S = I + F_S T + F_S^2 T^2/2` and `Q_d,S` the same series; the rest
/// goes the way above with `S` held (`Phi_RS = 0`), and `P'_RS = (Phi_R P_RS) Phi_S^T`,
/// `P'_SS = Phi_S P_SS Phi_S^T + Q_d,S`.
pub fn propagate<const N: usize>(kf: &mut Kalman<N>, f: &SMatrix<f64, N, N>, qc: &SMatrix<f64, N, N>, dt: f64) {
    propagate_as(kf, f, qc, dt, &Structure::of(f, qc));
}

/// Which way [`propagate`] goes for `F` and `Q_c` of a zero pattern: found by
/// [`Structure::of`], the same for every `F` and `Q_c` of that pattern (a pass's, while
/// its states neither come nor go), so that a pass finds it once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Structure {
    /// Every block a diagonal first-order process: [`propagate`]'s products by blocks.
    Blocks,
    /// The same with chained block states (a receiver clock).
    Chained(Chain),
    /// Neither: the dense products.
    Dense,
}

impl Structure {
    /// The structure of `F` and `Q_c` ([`propagate`]).
    pub fn of<const N: usize>(f: &SMatrix<f64, N, N>, qc: &SMatrix<f64, N, N>) -> Self {
        if N >= CORE_DIM && is_block_diagonal_below_core(f, qc) {
            Self::Blocks
        } else if let Some(chain) = chained_states(f, qc) {
            Self::Chained(chain)
        } else {
            Self::Dense
        }
    }
}

/// [`propagate`] with the structure of `F` and `Q_c` given (it must be theirs,
/// [`Structure::of`]: checked in debug builds).
pub fn propagate_as<const N: usize>(
    kf: &mut Kalman<N>,
    f: &SMatrix<f64, N, N>,
    qc: &SMatrix<f64, N, N>,
    dt: f64,
    structure: &Structure,
) {
    debug_assert_eq!(*structure, Structure::of(f, qc), "the structure of another F");
    match structure {
        Structure::Blocks => propagate_blocks(kf, f, qc, dt),
        Structure::Chained(chain) => {
            // The rest with the chain held: `propagate_blocks` reads no coupling between
            // block states (it takes them as diagonal), so `F` goes as it is.
            let before = chain.pick(&kf.p);
            let x0 = chain.values(&kf.x);
            propagate_blocks(kf, f, qc, dt);
            correct_chain(kf, &before, &x0, f, qc, chain, dt);
        }
        Structure::Dense => {
            let (phi, qd) = discretize(f, qc, dt);
            kf.predict(&phi, &qd);
        }
    }
}

/// The chained block states of [`propagate`]: at most three (a clock's two), by index.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chain {
    index: [usize; 3],
    len: usize,
}

impl Chain {
    fn states(&self) -> &[usize] {
        &self.index[..self.len]
    }

    /// The chain's block of `a`, zero-padded to 3 x 3.
    fn pick<const N: usize>(&self, a: &SMatrix<f64, N, N>) -> Matrix3<f64> {
        let s = self.states();
        Matrix3::from_fn(|r, c| {
            if r < s.len() && c < s.len() {
                a[(s[r], s[c])]
            } else {
                0.0
            }
        })
    }

    /// The chain's values of `x`, zero-padded.
    fn values<const N: usize>(&self, x: &SVector<f64, N>) -> Vector3<f64> {
        let s = self.states();
        Vector3::from_fn(|r, _| if r < s.len() { x[s[r]] } else { 0.0 })
    }
}

/// The block states of [`propagate`]'s chained kind, if `F` and `Q_c` have that
/// structure (every other block diagonal as [`is_block_diagonal_below_core`] asks) and
/// there are one to three; None otherwise.
fn chained_states<const N: usize>(f: &SMatrix<f64, N, N>, qc: &SMatrix<f64, N, N>) -> Option<Chain> {
    const C: usize = CORE_DIM;
    if N < C {
        return None;
    }
    let mut chain = Chain { index: [0; 3], len: 0 };
    for i in C..N {
        if (C..N).any(|j| j != i && (f[(i, j)] != 0.0 || f[(j, i)] != 0.0)) {
            if chain.len == 3 {
                return None;
            }
            chain.index[chain.len] = i;
            chain.len += 1;
        }
    }
    if chain.len == 0 {
        return None;
    }
    let s = chain.states();
    for i in C..N {
        for j in 0..N {
            if i == j {
                continue;
            }
            let inside = s.contains(&i) && s.contains(&j);
            if (f[(i, j)] != 0.0 && !inside) || qc[(i, j)] != 0.0 || qc[(j, i)] != 0.0 {
                return None;
            }
        }
    }
    for &i in s {
        if f[(i, i)] != 0.0 || (0..C).any(|r| f[(r, i)] != 0.0) {
            return None;
        }
    }
    Some(chain)
}

/// [`propagate`]'s correction of the chained states after the rest's propagation with
/// them held: `p_ss`, `x_s` the chain's covariance and estimate before. (Zero-padded to
/// 3 x 3: the padding's `Phi` is the identity and nothing reads it.)
fn correct_chain<const N: usize>(
    kf: &mut Kalman<N>,
    p_ss: &Matrix3<f64>,
    x_s: &Vector3<f64>,
    f: &SMatrix<f64, N, N>,
    qc: &SMatrix<f64, N, N>,
    chain: &Chain,
    dt: f64,
) {
    let s = chain.states();
    let m = s.len();
    let (fs, qs) = (chain.pick(f), chain.pick(qc));
    let ft = fs * dt;
    let phi = Matrix3::identity() + ft + ft * ft * 0.5;
    let fq = fs * qs;
    let qd = qs * dt + (fq + fq.transpose()) * (0.5 * dt * dt) + fq * fs.transpose() * (dt * dt * dt / 3.0);
    let pss = phi * p_ss * phi.transpose() + qd;
    for r in (0..N).filter(|r| !s.contains(r)) {
        let row = Vector3::from_fn(|b, _| if b < m { kf.p[(r, s[b])] } else { 0.0 });
        let new = phi * row;
        for (a, &c) in s.iter().enumerate() {
            kf.p[(r, c)] = new[a];
            kf.p[(c, r)] = new[a];
        }
    }
    for (a, &i) in s.iter().enumerate() {
        for (b, &j) in s.iter().enumerate() {
            kf.p[(i, j)] = 0.5 * (pss[(a, b)] + pss[(b, a)]);
        }
    }
    if x_s.iter().any(|v| *v != 0.0) {
        let x = phi * x_s;
        for (a, &i) in s.iter().enumerate() {
            kf.x[i] = x[a];
        }
    }
}

/// [`propagate`] for `F` and `Q_c` of the layout's structure.
fn propagate_blocks<const N: usize>(kf: &mut Kalman<N>, f: &SMatrix<f64, N, N>, qc: &SMatrix<f64, N, N>, dt: f64) {
    const C: usize = CORE_DIM;
    let (t, t2, t3) = (dt, 0.5 * dt * dt, dt * dt * dt / 3.0);
    // Columns of F (core rows only) as arrays: fc[j][i] = F[i, j], i < 9.
    let mut fc = [[0.0; C]; N];
    for (j, col) in fc.iter_mut().enumerate() {
        for (i, v) in col.iter_mut().enumerate() {
            *v = f[(i, j)];
        }
    }
    let d: [f64; N] = std::array::from_fn(|i| if i >= C { f[(i, i)] } else { 0.0 });
    let q: [f64; N] = std::array::from_fn(|i| if i >= C { qc[(i, i)] } else { 0.0 });
    // Phi, core rows, by columns: F[:, j] T + (F F)[:, j] T^2/2 (+ I; + B D for blocks).
    let mut phic = [[0.0; C]; N];
    for j in 0..N {
        let mut ff = [0.0; C];
        for l in 0..C {
            // The core dynamics are sparse (about 40 % zeros): skipped, the same sums.
            let a = f[(l, j)];
            if a != 0.0 {
                axpy(&mut ff, a, &fc[l]);
            }
        }
        if j >= C {
            axpy(&mut ff, d[j], &fc[j]);
        }
        let col = &mut phic[j];
        for i in 0..C {
            col[i] = fc[j][i] * t + ff[i] * t2;
        }
        if j < C {
            col[j] += 1.0;
        }
    }
    let e: [f64; N] = std::array::from_fn(|i| 1.0 + d[i] * t + d[i] * d[i] * t2);
    // Q_d, core block: A Q_1 (columns), then the series.
    let mut aq = [[0.0; C]; C];
    for (j, col) in aq.iter_mut().enumerate() {
        for l in 0..C {
            let v = qc[(l, j)];
            if v != 0.0 {
                axpy(col, v, &fc[l]);
            }
        }
    }
    let mut qd11 = [[0.0; C]; C];
    for j in 0..C {
        let mut col = [0.0; C];
        // (A Q_1 A^T)[:, j] = sum_l (A Q_1)[:, l] A[j, l]; (B Q_2 B^T)[:, j] likewise.
        for l in 0..C {
            let a = f[(j, l)];
            if a != 0.0 {
                axpy(&mut col, a, &aq[l]);
            }
        }
        for m in C..N {
            axpy(&mut col, q[m] * f[(j, m)], &fc[m]);
        }
        for i in 0..C {
            qd11[j][i] = qc[(i, j)] * t + (aq[j][i] + aq[i][j]) * t2 + col[i] * t3;
        }
    }
    // G = Phi P: core rows by columns, block rows scaled.
    let p = &kf.p;
    let mut g = [[0.0; N]; N];
    for (j, gj) in g.iter_mut().enumerate() {
        let mut col = [0.0; C];
        for l in 0..N {
            axpy(&mut col, p[(l, j)], &phic[l]);
        }
        gj[..C].copy_from_slice(&col);
        for m in C..N {
            gj[m] = e[m] * p[(m, j)];
        }
    }
    // P' = G Phi^T + Q_d: the core columns sum over all of G's columns (their core rows;
    // the block rows are the block columns' core rows mirrored), the block columns are
    // G's scaled.
    let mut out = SMatrix::<f64, N, N>::zeros();
    for j in 0..C {
        let mut col = [0.0; C];
        for (l, gl) in g.iter().enumerate() {
            let core: &[f64; C] = gl[..C].try_into().expect("C <= N");
            axpy(&mut col, phic[l][j], core);
        }
        for i in 0..C {
            col[i] += qd11[j][i];
        }
        out.fixed_view_mut::<C, 1>(0, j).copy_from_slice(&col);
    }
    for j in C..N {
        let mut col = [0.0; N];
        for (o, v) in col.iter_mut().zip(&g[j]) {
            *o = v * e[j];
        }
        for i in 0..C {
            col[i] += fc[j][i] * q[j] * (t2 + d[j] * t3);
        }
        col[j] += q[j] * (t + 2.0 * d[j] * t2 + d[j] * d[j] * t3);
        out.column_mut(j).copy_from_slice(&col);
        for i in 0..C {
            out[(j, i)] = col[i];
        }
    }
    // x = Phi x (nothing to do for the closed loop's x = 0).
    let x = kf.x;
    if x.iter().any(|v| *v != 0.0) {
        kf.x = transition(&phic, &e, &x);
    }
    // Symmetrized in place, as `(out + out^T) / 2` (the same numbers).
    for j in 0..N {
        for i in 0..j {
            let v = (out[(i, j)] + out[(j, i)]) * 0.5;
            out[(i, j)] = v;
            out[(j, i)] = v;
        }
    }
    kf.p = out;
}

/// `Phi x` for `Phi`'s core rows by columns and its block diagonal.
fn transition<const N: usize>(phic: &[[f64; CORE_DIM]; N], e: &[f64; N], x: &SVector<f64, N>) -> SVector<f64, N> {
    const C: usize = CORE_DIM;
    let mut nx = SVector::<f64, N>::zeros();
    for l in 0..N {
        for i in 0..C {
            nx[i] += phic[l][i] * x[l];
        }
    }
    for m in C..N {
        nx[m] = e[m] * x[m];
    }
    nx
}

/// `y += a x`.
pub(crate) fn axpy<const L: usize>(y: &mut [f64; L], a: f64, x: &[f64; L]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += a * x;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attitude::{dcm_from_quat, quat_from_euler};
    use crate::imu::ImuSample;
    use crate::mechanization::{compensate, step_forward};
    use nalgebra::UnitQuaternion;

    fn nav(lat: f64, v: Vector3<f64>, euler: Vector3<f64>) -> NavState {
        NavState {
            time: 0.0,
            lat,
            lon: 0.3,
            height: 500.0,
            v_n: v,
            q_nb: quat_from_euler(&euler),
        }
    }

    /// Error state of `est` with respect to `truth`, as defined in the module docs.
    fn error_state(est: &NavState, truth: &NavState) -> SVector<f64, 9> {
        let (m, n) = crate::earth::radii(truth.lat);
        let mut x = SVector::<f64, 9>::zeros();
        x[0] = (est.lat - truth.lat) * (m + truth.height);
        x[1] = (est.lon - truth.lon) * (n + truth.height) * truth.lat.cos();
        x[2] = truth.height - est.height;
        x.fixed_rows_mut::<3>(3).copy_from(&(est.v_n - truth.v_n));
        // c_est c_true^T = I - [eps x]
        let d = dcm_from_quat(&est.q_nb) * dcm_from_quat(&truth.q_nb).transpose();
        x[6] = 0.5 * (d[(1, 2)] - d[(2, 1)]);
        x[7] = 0.5 * (d[(2, 0)] - d[(0, 2)]);
        x[8] = 0.5 * (d[(0, 1)] - d[(1, 0)]);
        x
    }

    fn perturb(s: &NavState, dx: &SVector<f64, 9>) -> NavState {
        let (m, n) = crate::earth::radii(s.lat);
        let eps = Vector3::new(dx[6], dx[7], dx[8]);
        NavState {
            lat: s.lat + dx[0] / (m + s.height),
            lon: s.lon + dx[1] / ((n + s.height) * s.lat.cos()),
            height: s.height - dx[2],
            v_n: s.v_n + Vector3::new(dx[3], dx[4], dx[5]),
            q_nb: UnitQuaternion::from_scaled_axis(-eps) * s.q_nb,
            ..*s
        }
    }

    #[test]
    fn nav_error_and_correction_are_inverse() {
        let truth = nav(0.8, Vector3::new(40.0, -25.0, 3.0), Vector3::new(0.3, -0.1, 2.0));
        let dx = SVector::<f64, 9>::from_column_slice(&[0.5, -0.3, 0.2, 0.01, -0.02, 0.015, 2e-5, -3e-5, 1e-4]);
        let est = perturb(&truth, &dx);
        let e = nav_error(&est, &truth);
        assert!((e - dx).norm() < 1e-7, "{e} vs {dx}");
        assert!((e - error_state(&est, &truth)).norm() < 1e-8);
        let mut back = est;
        correct_nav(&mut back, &e);
        assert!(nav_error(&back, &truth).norm() < 1e-7);
    }

    #[test]
    fn core_f_predicts_the_growth_of_small_errors() {
        // Propagate a truth and a perturbed state through the same increments for 1 s;
        // the difference must follow Phi = expm(F T) to first order.
        let truth0 = nav(0.8, Vector3::new(40.0, -25.0, 3.0), Vector3::new(0.3, -0.1, 2.0));
        let f_b = Vector3::new(1.5, 2.0, -9.5);
        let w_b = Vector3::new(0.02, -0.05, 0.1);
        let rate = 1000.0;
        let dt = 1.0 / rate;
        let imu: Vec<ImuSample> = (0..=1000)
            .map(|k| ImuSample {
                time: k as f64 * dt,
                dtheta_b: w_b * dt,
                dv_b: f_b * dt,
            })
            .collect();
        let dx0 = SVector::<f64, 9>::from_column_slice(&[0.5, -0.3, 0.2, 0.01, -0.02, 0.015, 2e-5, -3e-5, 1e-4]);
        let est0 = perturb(&truth0, &dx0);
        let (mut t, mut e) = (truth0, est0);
        let nom = Nominal {
            state: truth0,
            c_nb: dcm_from_quat(&truth0.q_nb),
            f_b,
            omega_ib_b: w_b,
        };
        let layout = StateLayout::new(vec![]).unwrap();
        let (f, _) = layout.dynamics::<9>(&nom, &CoreNoise::isotropic(0.0, 0.0));
        let mut phi = SMatrix::<f64, 9, 9>::identity();
        let (mut t_old, mut e_old): (Option<NavState>, Option<NavState>) = (None, None);
        for k in 1..imu.len() {
            let inc = compensate(&imu[k - 1], &imu[k]);
            let tn = step_forward(&t, t_old.as_ref(), &inc);
            let en = step_forward(&e, e_old.as_ref(), &inc);
            // F along the truth, 1 ms steps.
            let nom_k = Nominal {
                state: t,
                c_nb: dcm_from_quat(&t.q_nb),
                ..nom
            };
            let (fk, _) = layout.dynamics::<9>(&nom_k, &CoreNoise::isotropic(0.0, 0.0));
            phi = (SMatrix::<f64, 9, 9>::identity() + fk * dt) * phi;
            (t_old, e_old, t, e) = (Some(t), Some(e), tn, en);
        }
        let _ = f;
        let predicted = phi * dx0;
        let actual = error_state(&e, &t);
        for i in 0..9 {
            let scale = dx0.abs().max().max(predicted[i].abs());
            assert!(
                (predicted[i] - actual[i]).abs() < 2e-3 * scale.max(1e-6) + 0.02 * predicted[i].abs(),
                "state {i}: predicted {} actual {}",
                predicted[i],
                actual[i]
            );
        }
    }

    #[test]
    fn per_axis_random_walks_turn_with_the_body() {
        // Heading 90 deg: body x points east, body y south.
        let c_nb = dcm_from_quat(&quat_from_euler(&Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2)));
        let nom = Nominal {
            state: nav(0.6, Vector3::zeros(), Vector3::zeros()),
            c_nb,
            f_b: Vector3::new(0.0, 0.0, -9.8),
            omega_ib_b: Vector3::zeros(),
        };
        let layout = StateLayout::new(vec![]).unwrap();
        let noise = CoreNoise {
            velocity_random_walk: Vector3::new(1.0, 2.0, 3.0),
            angle_random_walk: Vector3::new(4.0, 5.0, 6.0),
        };
        let (_, q) = layout.dynamics::<9>(&nom, &noise);
        let want_v = Matrix3::from_diagonal(&Vector3::new(4.0, 1.0, 9.0));
        let want_a = Matrix3::from_diagonal(&Vector3::new(25.0, 16.0, 36.0));
        assert!((q.fixed_view::<3, 3>(VEL, VEL) - want_v).norm() < 1e-12);
        assert!((q.fixed_view::<3, 3>(ATT, ATT) - want_a).norm() < 1e-12);
        // Equal axes: the same in any attitude.
        let (_, qi) = layout.dynamics::<9>(&nom, &CoreNoise::isotropic(2.0, 5.0));
        assert!((qi.fixed_view::<3, 3>(VEL, VEL) - Matrix3::identity() * 4.0).norm() < 1e-12);
        assert!((qi.fixed_view::<3, 3>(ATT, ATT) - Matrix3::identity() * 25.0).norm() < 1e-12);
    }

    #[test]
    fn discretization_matches_a_fine_integration() {
        let nom = Nominal {
            state: nav(0.6, Vector3::new(50.0, 10.0, -2.0), Vector3::new(0.4, 0.05, 1.0)),
            c_nb: Matrix3::identity(),
            f_b: Vector3::new(0.5, 4.0, -9.0),
            omega_ib_b: Vector3::zeros(),
        };
        let layout = StateLayout::new(vec![]).unwrap();
        let noise = CoreNoise::isotropic(1e-3, 1e-6);
        let (f, q) = layout.dynamics::<9>(&nom, &noise);
        let t = 0.05;
        let (phi, qd) = discretize(&f, &q, t);
        // Reference: 1000 sub-steps.
        let (mut phi_r, mut qd_r) = (SMatrix::<f64, 9, 9>::identity(), SMatrix::<f64, 9, 9>::zeros());
        let h = t / 1000.0;
        for _ in 0..1000 {
            let (p, qq) = discretize(&f, &q, h);
            phi_r = p * phi_r;
            qd_r = p * qd_r * p.transpose() + qq;
        }
        assert!((phi - phi_r).norm() < 1e-7 * phi_r.norm(), "{}", (phi - phi_r).norm());
        assert!((qd - qd_r).norm() < 1e-6 * qd_r.norm());
    }

    /// A random matrix with entries spread over decades.
    fn spread<const N: usize>(seed: f64) -> SMatrix<f64, N, N> {
        SMatrix::from_fn(|r, c| ((r * 37 + c * 11) as f64 * seed).sin() * 10f64.powi(((r + 2 * c) % 5) as i32 - 2))
    }

    fn propagate_against_dense<const N: usize>(structured: bool, chained: bool) {
        // F and Q_c with the layout's structure: dense core, coupling, diagonal blocks.
        let mut f = spread::<N>(0.77);
        let mut qc = spread::<N>(0.31);
        qc = qc * qc.transpose();
        for i in CORE_DIM..N {
            for j in 0..N {
                if i != j {
                    f[(i, j)] = 0.0;
                    qc[(i, j)] = 0.0;
                    qc[(j, i)] = 0.0;
                }
            }
            f[(i, i)] = -1e-3 * i as f64;
        }
        if !structured {
            f[(N - 1, 0)] = 0.3;
        }
        if chained {
            // A clock's bias and drift in the last two states: drift into bias, no decay,
            // no core coupling.
            for k in [N - 2, N - 1] {
                f[(k, k)] = 0.0;
                for r in 0..CORE_DIM {
                    f[(r, k)] = 0.0;
                }
            }
            f[(N - 2, N - 1)] = 1.0;
        }
        let a = spread::<N>(0.53);
        let kf0 = Kalman::<N> {
            x: SVector::from_fn(|i, _| (i as f64 * 0.7).cos()),
            p: a * a.transpose() + SMatrix::identity(),
        };
        let (mut dense, mut fast) = (kf0, kf0);
        assert_eq!(chained_states(&f, &qc).is_some(), chained);
        let (phi, qd) = discretize(&f, &qc, 0.02);
        dense.predict(&phi, &qd);
        propagate(&mut fast, &f, &qc, 0.02);
        let scale = dense.p.abs().max();
        assert!(
            (dense.p - fast.p).abs().max() <= 1e-14 * scale,
            "{}",
            (dense.p - fast.p).abs().max() / scale
        );
        assert!((dense.x - fast.x).abs().max() <= 1e-14 * dense.x.abs().max());
        assert_eq!(fast.p, fast.p.transpose());
    }

    #[test]
    fn propagation_by_blocks_equals_the_dense_products() {
        propagate_against_dense::<9>(true, false);
        propagate_against_dense::<15>(true, false);
        propagate_against_dense::<24>(true, false);
        // A block row coupled to the core (not the layout's structure): the dense path.
        propagate_against_dense::<15>(false, false);
        // A clock's two states, chained: by the blocks and the chain's correction.
        propagate_against_dense::<18>(true, true);
        propagate_against_dense::<24>(true, true);
    }
}
