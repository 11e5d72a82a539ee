//! 6-DOF rigid-body dynamics of the vehicle (Newton–Euler about the centre of gravity).
//!
//! Model: one rigid body of constant mass `m` and constant inertia tensor `I` (about the CG,
//! body axes). Translation is written in the world frame, rotation in the body frame:
//! `m dv_w/dt = R f_b + m g_w`, `I dω_b/dt = M_b − ω_b × (I ω_b)`, `dp_w/dt = v_w`, and the
//! attitude quaternion follows `q̇ = ½ q ⊗ (0, ω_b)`. Units are SI (m, m/s, rad, rad/s, N, N m,
//! kg, kg m²). Frames follow docs/model.md §1: world frame x forward (north-ish), y left, z up
//! (gravity is `(0, 0, −g)`); body frame FLU (x forward, y left, z up). `att` is the unit
//! quaternion that maps body vectors to world vectors (`v_w = att * v_b`). Euler angles are ZYX
//! (`R = Rz(ψ) · Ry(−θ) · Rx(φ)`) with aircraft-style signs: roll φ > 0 puts the right wing
//! (body −y) down, pitch θ > 0 puts the nose UP, heading ψ > 0 turns the nose left. A positive
//! rotation about FLU +y takes x toward −z, i.e. nose down, so pitch is the *negative* of the
//! rotation angle about +y; this is consistent with `docs/model.md` §1, where `M_y > 0` puts the nose
//! down. Integration: the state is a flat 13-vector (position 3, velocity 3, quaternion 4,
//! body rates 3) and the derivative carries the quaternion rate as a 4-vector, so any explicit
//! Runge–Kutta scheme combines stages linearly; intermediate stage quaternions are not
//! renormalised, only the final state of a full step is ([`BodyState::normalize`]). Source:
//! standard rigid-body mechanics (e.g. Stevens & Lewis, *Aircraft Control and Simulation*,
//! ch. 1), docs/model.md §1 for the frames.

use nalgebra::{Matrix3, Matrix6, Quaternion, UnitQuaternion, Vector3, Vector6};

/// Length of the flat state vector: position (3), velocity (3), quaternion (4), rates (3).
pub const STATE_DIM: usize = 13;

/// Errors from building [`MassProps`]. Each message names the field and the valid range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MassPropsError {
    /// The mass is not finite or not positive.
    #[error("mass = {0} kg is invalid; valid range: finite and > 0")]
    Mass(f64),
    /// An inertia entry is not finite.
    #[error("inertia_b[{row}][{col}] = {value} is not finite; valid range: finite")]
    NotFinite {
        /// Row of the offending entry.
        row: usize,
        /// Column of the offending entry.
        col: usize,
        /// The offending value.
        value: f64,
    },
    /// The inertia matrix is not symmetric.
    #[error("inertia_b is not symmetric (|I - I^T| = {0}); valid: symmetric matrix")]
    NotSymmetric(f64),
    /// The inertia matrix is not positive definite.
    #[error("inertia_b is not positive definite; valid: all principal moments > 0 kg m^2")]
    NotPositiveDefinite,
    /// The principal moments break the triangle inequality, which every real body satisfies.
    #[error(
        "inertia_b principal moments {0:?} kg m^2 violate the triangle inequality; valid: each \
         principal moment <= the sum of the other two"
    )]
    NotPhysical([f64; 3]),
}

/// Mass properties: mass and inertia tensor about the CG in body axes, with its inverse.
///
/// Fields are private so that a `MassProps` is always valid; build it with [`MassProps::new`]
/// or [`MassProps::from_inertia_matrix`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassProps {
    mass: f64,
    inertia_b: Matrix3<f64>,
    inertia_inv_b: Matrix3<f64>,
}

impl MassProps {
    /// Builds mass properties from the mass (kg), the principal-axis diagonal
    /// `[I_xx, I_yy, I_zz]` (kg m²) and the products of inertia `[I_xy, I_xz, I_yz]` (kg m²).
    ///
    /// Products use the positive-integral convention `I_xy = ∫ x y dm` (Stevens & Lewis), so
    /// the tensor is `[[I_xx, −I_xy, −I_xz], [−I_xy, I_yy, −I_yz], [−I_xz, −I_yz, I_zz]]`.
    pub fn new(mass: f64, diag: [f64; 3], products: [f64; 3]) -> Result<Self, MassPropsError> {
        let [ixx, iyy, izz] = diag;
        let [ixy, ixz, iyz] = products;
        let inertia = Matrix3::new(ixx, -ixy, -ixz, -ixy, iyy, -iyz, -ixz, -iyz, izz);
        Self::from_inertia_matrix(mass, inertia)
    }

    /// Builds mass properties from the mass (kg) and the full inertia tensor (kg m², about the
    /// CG, body axes). Checks finiteness, symmetry (relative 1e-12), positive definiteness
    /// and the triangle inequality of the principal moments (relative 1e-9).
    pub fn from_inertia_matrix(mass: f64, inertia_b: Matrix3<f64>) -> Result<Self, MassPropsError> {
        if !(mass.is_finite() && mass > 0.0) {
            return Err(MassPropsError::Mass(mass));
        }
        for row in 0..3 {
            for col in 0..3 {
                let value = inertia_b[(row, col)];
                if !value.is_finite() {
                    return Err(MassPropsError::NotFinite { row, col, value });
                }
            }
        }
        let asym = (inertia_b - inertia_b.transpose()).amax();
        if asym > 1e-12 * inertia_b.amax() {
            return Err(MassPropsError::NotSymmetric(asym));
        }
        let chol = inertia_b.cholesky().ok_or(MassPropsError::NotPositiveDefinite)?;
        let eig = inertia_b.symmetric_eigenvalues();
        let (a, b, c) = (eig[0], eig[1], eig[2]);
        if eig.min() <= 0.0 {
            return Err(MassPropsError::NotPositiveDefinite);
        }
        let tol = 1e-9 * (a + b + c);
        if a > b + c + tol || b > a + c + tol || c > a + b + tol {
            return Err(MassPropsError::NotPhysical([a, b, c]));
        }
        Ok(Self { mass, inertia_b, inertia_inv_b: chol.inverse() })
    }

    /// Mass in kg.
    pub fn mass(&self) -> f64 {
        self.mass
    }

    /// Inertia tensor about the CG in body axes, kg m².
    pub fn inertia_b(&self) -> &Matrix3<f64> {
        &self.inertia_b
    }

    /// Inverse of the inertia tensor, 1/(kg m²).
    pub fn inertia_inv_b(&self) -> &Matrix3<f64> {
        &self.inertia_inv_b
    }
}

/// Rigid-body state. Between RK stages `att` may be slightly non-unit (see the module docs);
/// every accessor that rotates vectors normalises a copy first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyState {
    /// CG position in the world frame, m.
    pub pos_w: Vector3<f64>,
    /// CG velocity in the world frame, m/s.
    pub vel_w: Vector3<f64>,
    /// Attitude, body→world (`v_w = att * v_b`).
    pub att: UnitQuaternion<f64>,
    /// Body angular rates (p, q, r) in FLU axes, rad/s.
    pub omega_b: Vector3<f64>,
}

impl Default for BodyState {
    /// At the world origin, level (body axes aligned with world axes), at rest.
    fn default() -> Self {
        Self {
            pos_w: Vector3::zeros(),
            vel_w: Vector3::zeros(),
            att: UnitQuaternion::identity(),
            omega_b: Vector3::zeros(),
        }
    }
}

/// Attitude quaternion (body→world) from ZYX Euler angles in rad with the module's signs:
/// roll > 0 right wing down, pitch > 0 nose up, yaw > 0 nose left (`Rz(ψ) · Ry(−θ) · Rx(φ)`).
pub fn attitude_from_euler(roll: f64, pitch: f64, yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -pitch)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll)
}

impl BodyState {
    /// The attitude renormalised (a copy; `self` is unchanged).
    fn unit_att(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::new_normalize(*self.att.quaternion())
    }

    /// ZYX Euler angles `(roll, pitch, yaw)` in rad: roll ∈ (−π, π] > 0 right wing down,
    /// pitch ∈ [−π/2, π/2] > 0 nose up, yaw ∈ (−π, π] > 0 nose left. At pitch = ±π/2
    /// (gimbal lock) roll is reported as 0 and the whole rotation about z goes into yaw.
    pub fn euler(&self) -> (f64, f64, f64) {
        let r = self.unit_att().to_rotation_matrix();
        let m = r.matrix();
        let cos_pitch = crate::math::portable::hypot(m[(2, 1)], m[(2, 2)]);
        let pitch = crate::math::portable::atan2(m[(2, 0)], cos_pitch);
        if cos_pitch < 1e-12 {
            return (0.0, pitch, crate::math::portable::atan2(-m[(0, 1)], m[(1, 1)]));
        }
        (
            crate::math::portable::atan2(m[(2, 1)], m[(2, 2)]),
            pitch,
            crate::math::portable::atan2(m[(1, 0)], m[(0, 0)]),
        )
    }

    /// Heading (yaw) in rad, > 0 nose left of world +x; same as the third Euler angle.
    pub fn heading(&self) -> f64 {
        self.euler().2
    }

    /// CG velocity in body axes (FLU), m/s.
    pub fn vel_b(&self) -> Vector3<f64> {
        self.unit_att().inverse_transform_vector(&self.vel_w)
    }

    /// True when every component (including the quaternion) is finite.
    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|x| x.is_finite())
    }

    /// Renormalises the attitude quaternion in place. Call once after each full step.
    pub fn normalize(&mut self) {
        self.att = self.unit_att();
    }

    /// Returns `self + k · d` (axpy on the flat state). The quaternion is NOT renormalised.
    pub fn add_scaled(&self, d: &BodyDerivative, k: f64) -> BodyState {
        BodyState {
            pos_w: self.pos_w + d.d_pos_w * k,
            vel_w: self.vel_w + d.d_vel_w * k,
            att: UnitQuaternion::new_unchecked(self.att.quaternion() + d.d_att * k),
            omega_b: self.omega_b + d.d_omega_b * k,
        }
    }

    /// Angular momentum about the CG in the world frame, kg m²/s.
    pub fn angular_momentum_w(&self, mp: &MassProps) -> Vector3<f64> {
        self.unit_att() * (mp.inertia_b * self.omega_b)
    }

    /// Kinetic energy (translational + rotational), J.
    pub fn kinetic_energy(&self, mp: &MassProps) -> f64 {
        0.5 * mp.mass * self.vel_w.norm_squared()
            + 0.5 * self.omega_b.dot(&(mp.inertia_b * self.omega_b))
    }

    /// Flat state: `[pos_w(3), vel_w(3), q_w, q_x, q_y, q_z, omega_b(3)]` (scalar first).
    pub fn to_array(&self) -> [f64; STATE_DIM] {
        let (p, v, q, w) = (&self.pos_w, &self.vel_w, self.att.quaternion(), &self.omega_b);
        [p.x, p.y, p.z, v.x, v.y, v.z, q.w, q.i, q.j, q.k, w.x, w.y, w.z]
    }

    /// Inverse of [`BodyState::to_array`]. The quaternion is taken as given (not normalised).
    pub fn from_array(a: &[f64; STATE_DIM]) -> BodyState {
        BodyState {
            pos_w: Vector3::new(a[0], a[1], a[2]),
            vel_w: Vector3::new(a[3], a[4], a[5]),
            att: UnitQuaternion::new_unchecked(Quaternion::new(a[6], a[7], a[8], a[9])),
            omega_b: Vector3::new(a[10], a[11], a[12]),
        }
    }
}

/// Time derivative of a [`BodyState`], laid out like the state (see [`STATE_DIM`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyDerivative {
    /// d pos_w / dt = CG velocity in the world frame, m/s.
    pub d_pos_w: Vector3<f64>,
    /// d vel_w / dt = CG acceleration in the world frame, m/s².
    pub d_vel_w: Vector3<f64>,
    /// dq/dt = ½ q ⊗ (0, ω_b) as a raw (non-unit) quaternion, 1/s.
    pub d_att: Quaternion<f64>,
    /// d omega_b / dt = body angular acceleration, rad/s².
    pub d_omega_b: Vector3<f64>,
}

impl BodyDerivative {
    /// All-zero derivative.
    pub fn zero() -> Self {
        Self {
            d_pos_w: Vector3::zeros(),
            d_vel_w: Vector3::zeros(),
            d_att: Quaternion::new(0.0, 0.0, 0.0, 0.0),
            d_omega_b: Vector3::zeros(),
        }
    }

    /// Returns `self + k · other` (for combining RK stages).
    pub fn add_scaled(&self, other: &BodyDerivative, k: f64) -> BodyDerivative {
        BodyDerivative {
            d_pos_w: self.d_pos_w + other.d_pos_w * k,
            d_vel_w: self.d_vel_w + other.d_vel_w * k,
            d_att: self.d_att + other.d_att * k,
            d_omega_b: self.d_omega_b + other.d_omega_b * k,
        }
    }

    /// Flat derivative in the same order as [`BodyState::to_array`].
    pub fn to_array(&self) -> [f64; STATE_DIM] {
        let (p, v, q, w) = (&self.d_pos_w, &self.d_vel_w, &self.d_att, &self.d_omega_b);
        [p.x, p.y, p.z, v.x, v.y, v.z, q.w, q.i, q.j, q.k, w.x, w.y, w.z]
    }
}

/// Newton–Euler derivative of the rigid body.
///
/// `force_b` is the total non-gravitational force on the body in body axes (N), `moment_b` the
/// total moment about the CG in body axes (N m), `gravity_w` the gravitational acceleration in
/// the world frame (m/s², normally `(0, 0, −9.80665)`). The force is rotated with `state.att`
/// renormalised; the quaternion rate `½ q ⊗ (0, ω)` uses `state.att` exactly as given. From
/// [`rk4_step`] that is the raw stage quaternion, which keeps the stage arithmetic linear;
/// the vehicle passes it already normalised ([`crate::model::vehicle::Vehicle::evaluate`]), so there
/// the rate is of the normalised quaternion and the renormalisation here is a second one that
/// only moves last bits (kept: dropping it, or passing the raw quaternion, changes the
/// trajectories bit for bit).
#[inline(always)]
pub fn derivative(
    state: &BodyState,
    force_b: Vector3<f64>,
    moment_b: Vector3<f64>,
    mp: &MassProps,
    gravity_w: Vector3<f64>,
) -> BodyDerivative {
    let w = state.omega_b;
    let h = mp.inertia_b * w;
    BodyDerivative {
        d_pos_w: state.vel_w,
        d_vel_w: state.unit_att() * force_b / mp.mass + gravity_w,
        d_att: state.att.quaternion() * Quaternion::from_imag(w) * 0.5,
        d_omega_b: mp.inertia_inv_b * (moment_b - w.cross(&h)),
    }
}

/// Parts that move relative to the body frame (the flapping wings, the spinning drive), as seen
/// from the body's reference point O (the stroke-averaged CG of the whole vehicle), body axes.
///
/// The vehicle is one rigid airframe plus parts moving relative to it. [`MassProps`] holds the
/// whole vehicle with the moving parts at their mean pose (mass `M`, inertia `I₀` about O); these
/// fields say how the current pose differs from that mean and how the parts move:
/// `S = Σ m_k ρ_k` the first moment about O [kg m] (zero at the mean pose), `S°` its rate
/// relative to the body [kg m/s], `ΔI` the current minus the mean inertia about O [kg m²], `İ`
/// its rate [kg m²/s] and `h_rel = Σ m_k ρ_k × ρ̇_k + Σ J_k Ω_k` the angular momentum of the
/// relative motion about O [kg m²/s] (docs/model.md §6.1). The relative accelerations (`S°°`,
/// `h_rel°`) are not here: they enter the force and moment as the parts' inertial reaction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MovingParts {
    /// First moment S about O [kg m].
    pub first_moment: Vector3<f64>,
    /// dS/dt relative to the body [kg m/s].
    pub first_moment_rate: Vector3<f64>,
    /// Current minus mean inertia of the moving parts about O [kg m²].
    pub inertia: Matrix3<f64>,
    /// dI/dt relative to the body [kg m²/s].
    pub inertia_rate: Matrix3<f64>,
    /// Angular momentum of the relative motion about O [kg m²/s].
    pub momentum: Vector3<f64>,
}

impl Default for MovingParts {
    fn default() -> Self {
        Self {
            first_moment: Vector3::zeros(),
            first_moment_rate: Vector3::zeros(),
            inertia: Matrix3::zeros(),
            inertia_rate: Matrix3::zeros(),
            momentum: Vector3::zeros(),
        }
    }
}

/// Newton–Euler derivative of a body carrying [`MovingParts`] and an apparent mass of the
/// surrounding air, about its reference point O.
///
/// `force_b` and `moment_b` (about O) are the external non-gravitational loads plus the moving
/// parts' inertial reaction `−S°°` and `−h_rel°`, without the apparent-mass part that depends on
/// the body's own acceleration: that is `added` (6×6, symmetric, [kg, kg m, kg m²]), the air's
/// reaction `−added · [a_O; ω̇]` to O's inertial acceleration a_O and the angular acceleration
/// ω̇. With `a' = a_O − g` (O's inertial acceleration less gravity, body axes) the momentum
/// balance of body + parts is (docs/model.md §6.1)
///
/// ```text
/// M a'  − S × ω̇        = F − ω × (ω × S) − 2 ω × S°                      (force)
/// S × a' + (I₀ + ΔI) ω̇ = M − İ ω − ω × ((I₀ + ΔI) ω + h_rel)              (moment about O)
/// ```
///
/// plus `added · [a' + g_b; ω̇]` on the left (gravity's moment S × g about O is in `S × a'`),
/// solved as one symmetric positive definite 6×6 system (Cholesky). With `parts` and `added`
/// zero this is [`derivative`] up to the last bits.
#[inline(always)]
pub fn derivative_moving(
    state: &BodyState,
    force_b: Vector3<f64>,
    moment_b: Vector3<f64>,
    mp: &MassProps,
    gravity_w: Vector3<f64>,
    parts: &MovingParts,
    added: &Matrix6<f64>,
) -> BodyDerivative {
    let w = state.omega_b;
    let s = parts.first_moment;
    let inertia = mp.inertia_b + parts.inertia;
    let f = force_b - w.cross(&w.cross(&s)) - w.cross(&parts.first_moment_rate) * 2.0;
    let mo = moment_b - parts.inertia_rate * w - w.cross(&(inertia * w + parts.momentum));
    let sx = s.cross_matrix();
    let mut a = *added;
    let mut block = |r: usize, c: usize, m: &Matrix3<f64>| {
        let mut v = a.fixed_view_mut::<3, 3>(r, c);
        v += m;
    };
    block(0, 0, &(Matrix3::identity() * mp.mass));
    block(0, 3, &(-sx));
    block(3, 0, &sx);
    block(3, 3, &inertia);
    let g_b = state.unit_att().inverse_transform_vector(&gravity_w);
    let mut rhs = Vector6::new(f.x, f.y, f.z, mo.x, mo.y, mo.z);
    rhs -= added.fixed_view::<6, 3>(0, 0) * g_b;
    // positive definite for a physical body (the air's part is positive semi-definite); LU
    // only if rounding breaks that
    let y = match cholesky_solve6(&a, &rhs) {
        Some(y) => y,
        None => a.lu().solve(&rhs).unwrap_or_else(Vector6::zeros),
    };
    let a_b = Vector3::new(y[0], y[1], y[2]);
    BodyDerivative {
        d_pos_w: state.vel_w,
        d_vel_w: state.unit_att() * a_b + gravity_w,
        d_att: state.att.quaternion() * Quaternion::from_imag(w) * 0.5,
        d_omega_b: Vector3::new(y[3], y[4], y[5]),
    }
}

/// `a⁻¹ b` for a symmetric positive definite 6×6 `a` (its lower triangle is read), or `None`
/// where a pivot is not > 0: nalgebra's `a.cholesky()` then `solve(b)`, specialised to 6×6 with
/// the same operations in the same order (the factor column by column, `L_ij ← −L_jk L_ik +
/// L_ij` for k < j, the pivot's square root, the column divided by it; forward substitution
/// `b_r ← −y_i L_ri + b_r`; back substitution with the dot product summed from 0 in increasing
/// row order), so the bits are those of nalgebra's, without its dynamic-size views.
#[inline(never)]
fn cholesky_solve6(a: &Matrix6<f64>, b: &Vector6<f64>) -> Option<Vector6<f64>> {
    const N: usize = 6;
    // l[c][r]: column c, row r ≥ c
    let mut l = [[0.0f64; N]; N];
    for c in 0..N {
        for r in c..N {
            l[c][r] = a[(r, c)];
        }
    }
    for j in 0..N {
        for k in 0..j {
            let factor = -l[k][j];
            for i in j..N {
                l[j][i] += factor * l[k][i];
            }
        }
        let diag = l[j][j];
        // nalgebra: `is_zero` then `try_sqrt` (None below 0 and for NaN)
        if diag <= 0.0 || diag.is_nan() {
            return None;
        }
        let denom = diag.sqrt();
        l[j][j] = denom;
        for i in j + 1..N {
            l[j][i] /= denom;
        }
    }
    let mut y = [b[0], b[1], b[2], b[3], b[4], b[5]];
    for i in 0..N {
        let coeff = y[i] / l[i][i];
        y[i] = coeff;
        for r in i + 1..N {
            y[r] += -coeff * l[i][r];
        }
    }
    for i in (0..N).rev() {
        let mut dot = 0.0;
        for r in i + 1..N {
            dot += l[i][r] * y[r];
        }
        y[i] = (y[i] - dot) / l[i][i];
    }
    Some(Vector6::from(y))
}

/// Linear momentum [kg m/s] and angular momentum about the world origin [kg m²/s], world frame,
/// of a body carrying [`MovingParts`] (the quantities [`derivative_moving`] conserves when no
/// external load acts): `P = M v_O + R (ω × S + S°)`, `L = r_O × P + R (S × v_b + (I₀ + ΔI) ω + h_rel)`.
pub fn momentum_moving(
    state: &BodyState,
    mp: &MassProps,
    parts: &MovingParts,
) -> (Vector3<f64>, Vector3<f64>) {
    let att = state.unit_att();
    let w = state.omega_b;
    let s = parts.first_moment;
    let p = state.vel_w * mp.mass + att * (w.cross(&s) + parts.first_moment_rate);
    let v_b = att.inverse_transform_vector(&state.vel_w);
    let h_o = s.cross(&v_b) + (mp.inertia_b + parts.inertia) * w + parts.momentum;
    (p, state.pos_w.cross(&p) + att * h_o)
}

/// One classic fourth-order Runge–Kutta step of length `dt` (s) from time `t` (s).
///
/// `f(t_stage, &stage_state)` returns the derivative at a stage. The result is renormalised.
/// A convenience and test harness; the vehicle integrator may combine stages itself with
/// [`BodyState::add_scaled`] and [`BodyDerivative::add_scaled`].
pub fn rk4_step<F>(state: &BodyState, t: f64, dt: f64, mut f: F) -> BodyState
where
    F: FnMut(f64, &BodyState) -> BodyDerivative,
{
    let h = 0.5 * dt;
    let k1 = f(t, state);
    let k2 = f(t + h, &state.add_scaled(&k1, h));
    let k3 = f(t + h, &state.add_scaled(&k2, h));
    let k4 = f(t + dt, &state.add_scaled(&k3, dt));
    let sum = k1.add_scaled(&k2, 2.0).add_scaled(&k3, 2.0).add_scaled(&k4, 1.0);
    let mut next = state.add_scaled(&sum, dt / 6.0);
    next.normalize();
    next
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: f64 = 9.80665;
    const ZERO: Vector3<f64> = Vector3::new(0.0, 0.0, 0.0);

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs().max(1e-300)
    }

    fn mp(diag: [f64; 3]) -> MassProps {
        MassProps::new(0.015, diag, [0.0; 3]).unwrap()
    }

    /// Constant force/moment for `secs` seconds at dt = 1 ms; calls `visit` after each step.
    fn run(
        mp: &MassProps,
        s0: BodyState,
        secs: f64,
        (f, m, g): (Vector3<f64>, Vector3<f64>, Vector3<f64>),
        mut visit: impl FnMut(&BodyState),
    ) -> BodyState {
        let dt = 1e-3;
        let mut s = s0;
        for i in 0..(secs / dt).round() as usize {
            s = rk4_step(&s, i as f64 * dt, dt, |_, x| derivative(x, f, m, mp, g));
            visit(&s);
        }
        s
    }

    #[test]
    fn symmetric_top_conserves_momentum_and_energy() {
        let mp = mp([2e-6, 2e-6, 3.5e-6]);
        let att = attitude_from_euler(0.3, -0.2, 1.0);
        let s0 = BodyState { att, omega_b: Vector3::new(1.0, -0.5, 5.0), ..BodyState::default() };
        let (l0, e0) = (s0.angular_momentum_w(&mp), s0.kinetic_energy(&mp));
        let last = run(&mp, s0, 10.0, (ZERO, ZERO, ZERO), |_| {});
        assert!((last.angular_momentum_w(&mp) - l0).norm() / l0.norm() < 1e-9);
        assert!(rel(last.kinetic_energy(&mp), e0) < 1e-9);
        // Symmetric top: the spin component is constant and the transverse rate magnitude too,
        assert!((last.omega_b.z - 5.0).abs() < 1e-9);
        assert!(rel(last.omega_b.xy().norm(), 1.25f64.sqrt()) < 1e-9);
        // and the transverse rate did precess (it is not trivially frozen).
        assert!((last.omega_b.x - 1.0).abs() > 1e-3);
    }

    #[test]
    fn free_fall_matches_half_g_t_squared() {
        let s = run(
            &mp([2e-6, 3e-6, 4e-6]),
            BodyState::default(),
            2.0,
            (ZERO, ZERO, -G * Vector3::z()),
            |_| {},
        );
        assert!((s.pos_w.z + 0.5 * G * 2.0 * 2.0).abs() < 1e-9);
        assert!((s.vel_w.z + G * 2.0).abs() < 1e-9);
        assert!(s.pos_w.xy().norm() < 1e-15 && s.vel_w.xy().norm() < 1e-15);
    }

    #[test]
    fn constant_yaw_rate_rotates_heading_exactly() {
        let s0 = BodyState { omega_b: Vector3::new(0.0, 0.0, 0.7), ..BodyState::default() };
        let last = run(&mp([2e-6, 3e-6, 4e-6]), s0, 1.0, (ZERO, ZERO, ZERO), |_| {});
        assert!((last.heading() - 0.7).abs() < 1e-9);
        let (roll, pitch, _) = last.euler();
        assert!(roll.abs() < 1e-12 && pitch.abs() < 1e-12);
        // heading > 0 means nose left: body x points toward world +y
        assert!((last.att * Vector3::x()).y > 0.6);
    }

    #[test]
    fn euler_round_trip_zyx() {
        let vals = [-3.0, -1.5, -0.4, 0.0, 0.25, 1.2, 2.9];
        let pitches = [-1.5, -0.7, -0.1, 0.0, 0.3, 0.9, 1.55];
        for &roll in &vals {
            for &pitch in &pitches {
                for &yaw in &vals {
                    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
                        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -pitch)
                        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll);
                    assert!(q.angle_to(&attitude_from_euler(roll, pitch, yaw)) < 1e-12);
                    let (r, p, y) = BodyState { att: q, ..BodyState::default() }.euler();
                    assert!((r - roll).abs() < 1e-9, "roll {roll} -> {r}");
                    assert!((p - pitch).abs() < 1e-9, "pitch {pitch} -> {p}");
                    assert!((y - yaw).abs() < 1e-9, "yaw {yaw} -> {y}");
                }
            }
        }
        // Gimbal lock: the angles reported still rebuild the same rotation.
        for &pitch in &[std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2] {
            let q = attitude_from_euler(0.4, pitch, -0.3);
            let (r, p, y) = BodyState { att: q, ..BodyState::default() }.euler();
            assert!(r == 0.0 && (p - pitch).abs() < 1e-6);
            assert!(q.angle_to(&attitude_from_euler(r, p, y)) < 1e-6);
        }
    }

    #[test]
    fn roll_and_pitch_signs() {
        let att = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.1);
        let s = BodyState { att, ..BodyState::default() };
        let right_wing_w = s.att * Vector3::new(0.0, -1.0, 0.0);
        assert!(
            right_wing_w.z < 0.0
                && (right_wing_w.z + crate::math::portable::sin(0.1)).abs() < 1e-15
        );
        let (roll, pitch, yaw) = s.euler();
        assert!((roll - 0.1).abs() < 1e-12 && pitch.abs() < 1e-12 && yaw.abs() < 1e-12);
        // Pitch > 0 is nose up: a rotation of -0.2 about +y (FLU) raises the nose.
        let att = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -0.2);
        let s = BodyState { att, ..BodyState::default() };
        assert!((s.att * Vector3::x()).z > 0.0);
        assert!((s.euler().1 - 0.2).abs() < 1e-12);
    }

    #[test]
    fn positive_pitch_moment_puts_nose_down() {
        let m = Vector3::new(0.0, 1e-6, 0.0);
        let s = run(&mp([2e-6, 3e-6, 4e-6]), BodyState::default(), 0.1, (ZERO, m, ZERO), |_| {});
        assert!(s.euler().1 < -1e-3);
    }

    #[test]
    fn intermediate_axis_flip_stays_finite_and_conserves_energy() {
        let mp = mp([1e-6, 2e-6, 3e-6]);
        let s0 = BodyState { omega_b: Vector3::new(1e-3, 3.0, 1e-3), ..BodyState::default() };
        let (l0, e0) = (s0.angular_momentum_w(&mp), s0.kinetic_energy(&mp));
        let mut min_wy = f64::INFINITY;
        let last = run(&mp, s0, 10.0, (ZERO, ZERO, ZERO), |s| {
            assert!(s.is_finite());
            min_wy = min_wy.min(s.omega_b.y);
        });
        assert!(min_wy < -2.0, "the intermediate axis should flip, min w_y = {min_wy}");
        assert!(rel(last.kinetic_energy(&mp), e0) < 1e-9);
        assert!((last.angular_momentum_w(&mp) - l0).norm() / l0.norm() < 1e-9);
    }

    #[test]
    fn body_force_is_rotated_to_world_and_arrays_round_trip() {
        let mp = MassProps::new(0.02, [2e-6, 3e-6, 4e-6], [0.0; 3]).unwrap();
        let s = BodyState {
            pos_w: Vector3::new(1.0, 2.0, 3.0),
            att: attitude_from_euler(0.0, 0.0, std::f64::consts::FRAC_PI_2),
            vel_w: Vector3::new(5.0, 0.0, 0.0),
            omega_b: Vector3::new(7.0, 8.0, 9.0),
        };
        assert!((s.vel_b() - Vector3::new(0.0, -5.0, 0.0)).norm() < 1e-12);
        let d = derivative(&s, Vector3::new(0.1, 0.0, 0.0), ZERO, &mp, -G * Vector3::z());
        assert!((d.d_vel_w - Vector3::new(0.0, 5.0, -G)).norm() < 1e-12);
        assert_eq!(d.d_pos_w, s.vel_w);
        let a = s.to_array();
        assert_eq!((a[0], a[6], a[12]), (1.0, s.att.w, 9.0));
        assert_eq!(BodyState::from_array(&a), s);
        let d2 = BodyDerivative::zero().add_scaled(&d, 2.0);
        assert_eq!(d2.to_array()[0..3], [10.0, 0.0, 0.0]);
        assert!(!BodyState { omega_b: Vector3::new(f64::NAN, 0.0, 0.0), ..s }.is_finite());
    }

    #[test]
    fn cholesky_solve6_is_nalgebras_bit_for_bit() {
        // pseudo-random SPD matrices of the mass matrix's scales: B Bᵀ + a diagonal
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for case in 0..200 {
            let scale = [1.0, 1e-2, 1e-5][case % 3];
            let bm = Matrix6::from_fn(|_, _| next() * scale);
            let mut a = bm * bm.transpose() + Matrix6::identity() * (1e-3 * scale * scale);
            // an asymmetric upper triangle: only the lower one is read
            a[(0, 5)] += next();
            let b = Vector6::from_fn(|_, _| next());
            let ours = cholesky_solve6(&a, &b).unwrap();
            let theirs = a.cholesky().unwrap().solve(&b);
            for i in 0..6 {
                assert_eq!(ours[i].to_bits(), theirs[i].to_bits(), "case {case} entry {i}");
            }
        }
        assert!(cholesky_solve6(&(-Matrix6::identity()), &Vector6::zeros()).is_none());
        assert!(cholesky_solve6(&Matrix6::zeros(), &Vector6::zeros()).is_none());
    }

    #[test]
    fn mass_props_validation() {
        let ok = MassProps::new(0.015, [2e-6, 3e-6, 4e-6], [1e-7, -2e-7, 3e-8]).unwrap();
        let prod = ok.inertia_b() * ok.inertia_inv_b();
        assert!((prod - Matrix3::identity()).amax() < 1e-12);
        assert_eq!((ok.inertia_b()[(0, 2)], ok.mass()), (2e-7, 0.015));
        let err = |m: f64, d: [f64; 3], p: [f64; 3]| MassProps::new(m, d, p).unwrap_err();
        assert_eq!(err(0.0, [1.0; 3], [0.0; 3]), MassPropsError::Mass(0.0));
        assert!(matches!(err(f64::NAN, [1.0; 3], [0.0; 3]), MassPropsError::Mass(_)));
        let not_pd = MassPropsError::NotPositiveDefinite;
        assert_eq!(err(1.0, [1.0, -1.0, 1.0], [0.0; 3]), not_pd);
        // Products large enough to make the tensor indefinite.
        assert_eq!(err(1.0, [1.0; 3], [2.0, 0.0, 0.0]), not_pd);
        let inf = err(1.0, [1.0, f64::INFINITY, 1.0], [0.0; 3]);
        assert!(matches!(inf, MassPropsError::NotFinite { row: 1, col: 1, .. }));
        assert!(matches!(err(1.0, [1.0, 1.0, 3.0], [0.0; 3]), MassPropsError::NotPhysical(_)));
        let asym = Matrix3::new(1.0, 0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        let e = MassProps::from_inertia_matrix(1.0, asym).unwrap_err();
        assert!(matches!(e, MassPropsError::NotSymmetric(_)));
        let msg = MassPropsError::Mass(-1.0).to_string();
        assert!(msg.contains("mass") && msg.contains("> 0"));
    }
}
