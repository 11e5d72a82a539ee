//! The free-flying vehicle: 6-DOF rigid body coupled to the flapping drive, tail and wind.
//!
//! State (flat, [`NX`] values): body position, velocity (world frame, z up), attitude quaternion
//! (body→world), body rates (FLU), then crank angle q1 and rate q̇1, gearbox offset c [m], the
//! lagged wing downwash at the tail ε [rad], the battery energy used [J] and the charge drawn
//! from the battery [C] (which sets the state of charge and so the open-circuit voltage).
//!
//! Per derivative evaluation (docs/model.md §4.6, §4–§7; docs/model.md §10 and docs/flight_modes.md):
//! * each wing strip is fed by its own local inflow `wind − (v + ω × p)` (spanwise part removed),
//!   which gives U_loc, θ_a,loc and the lift/thrust directions; the body's rotation about the
//!   section axis adds to θ̇;
//! * the crank equation is solved with the motor torque and the wings' hinge moments (apparent
//!   mass as inertia), see [`crate::model::flapping`];
//! * the wings and the spinning drive are parts moving relative to the body
//!   ([`body::MovingParts`], docs/model.md §6.1): their first moment S, inertia ΔI(t), its rate
//!   and their relative angular momentum h_rel (the drive's −h q̇1 x̂ included) enter the 6-DOF
//!   equations, their relative accelerations as the inertial reaction (−S°°, −h_rel°);
//! * the wing strips' apparent mass against the body's own acceleration is part of the body's
//!   6×6 mass matrix ([`crate::model::aero::AddedMass`], docs/model.md §6.2);
//! * Penaud tail and body drag ([`crate::model::aero::tail`]); gravity; the CG moves with the gearbox by
//!   −(m_gb/m)·c along y, and all moment arms are taken from the current CG.
//!
//! Simplifications (documented in `docs/model.md` §6, §13): the slow CG shift adds no inertial
//! terms; the body's own motion does not feed back into the crank equation (one-way coupling:
//! momentum is exact, energy is not); the mechanism's links are lumped into the rigid body;
//! wind is held constant over a physics step.

use nalgebra::{Matrix3, Matrix6, UnitQuaternion, Vector3};

use crate::error::ConfigError;
use crate::math::portable::{Lane, F2};
use crate::model::actuator::GearboxServo;
use crate::model::aero::wing::PairInflow;
use crate::model::aero::{Side, TailLoads, TailModel, WingFrame, Wrench};
use crate::model::body::{self, BodyState, MassProps, MovingParts};
use crate::model::flapping::{Drive, FlapInflow, FlapOutput, FlappingModel};
use crate::model::integrator::rk4;
use crate::model::motor::MotorOutput;
use crate::model::params::Params;
use crate::model::wind::{AirSample, Airframe};

/// Length of the flat vehicle state.
pub const NX: usize = 19;
/// Index of q1 in the flat state.
pub const IQ1: usize = 13;
/// Index of q̇1.
pub const IQ1D: usize = 14;
/// Index of the gearbox offset c [m].
pub const IC: usize = 15;
/// Index of the tail downwash ε [rad].
pub const IEPS: usize = 16;
/// Index of the battery energy used [J].
pub const IENERGY: usize = 17;
/// Index of the charge drawn from the battery since reset [C].
pub const ICHARGE: usize = 18;

/// Control inputs held over a physics step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Controls {
    /// Throttle (ESC duty) in [0, 1].
    pub throttle: f64,
    /// Commanded gearbox offset [m] (clamped to the actuator travel).
    pub offset_cmd: f64,
}

/// Quantities computed alongside the derivative (for observations, metrics and plots).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Diagnostics {
    /// Crank acceleration [rad/s²].
    pub crank_acc: f64,
    /// Motor operating point.
    pub motor: MotorOutput,
    /// Both wings' aerodynamic wrench about the CG (body axes).
    pub wings: Wrench,
    /// Inertial reaction of the mechanism on the body.
    pub reaction: Wrench,
    /// Tail and body loads.
    pub tail: TailLoads,
    /// Airspeed of the CG [m/s].
    pub airspeed: f64,
    /// Angle of attack [rad] (atan2(−w, u) of the air-relative body velocity).
    pub alpha: f64,
    /// Sideslip [rad] (> 0: air from the right).
    pub beta: f64,
    /// Mean attached-flow weight of both wings.
    pub attached: f64,
    /// Instantaneous wing lift coefficient (used for the tail downwash).
    pub wing_cl: f64,
}

impl Diagnostics {
    /// Total force on the body except gravity [N], body axes.
    pub fn force(&self) -> Vector3<f64> {
        self.wings.force
            + self.reaction.force
            + self.tail.horizontal.force
            + self.tail.vertical.force
            + self.tail.body.force
    }
}

/// The local inflow of the wing strips in free flight: `wind − (v + ω × p)` with the spanwise
/// part removed (body axes).
struct BodyInflow {
    /// wind − v [m/s].
    rel_air: Vector3<f64>,
    /// Body rates ω [rad/s].
    w_b: Vector3<f64>,
}

impl FlapInflow for BodyInflow {
    #[inline(always)]
    fn flows(&mut self, _: usize, p: [Vector3<f64>; 2], frames: [&WingFrame; 2]) -> PairInflow {
        let (rel_air, w_b) = (self.rel_air, self.w_b);
        // both wings' strip at once (lane 0 right, lane 1 left); each lane does the operations
        // of the nalgebra expressions in the comments, in their order
        let k = F2::splat;
        let lanes =
            |f: &dyn Fn(&Vector3<f64>) -> f64, v: [&Vector3<f64>; 2]| F2([f(v[0]), f(v[1])]);
        let xyz =
            |v: [&Vector3<f64>; 2]| [lanes(&|a| a.x, v), lanes(&|a| a.y, v), lanes(&|a| a.z, v)];
        let [px, py, pz] = xyz([&p[0], &p[1]]);
        let (wx, wy, wz) = (k(w_b.x), k(w_b.y), k(w_b.z));
        // air = rel_air − ω × p
        let ax = k(rel_air.x) - (wy * pz - wz * py);
        let ay = k(rel_air.y) - (wz * px - wx * pz);
        let az = k(rel_air.z) - (wx * py - wy * px);
        let [nx, ny, nz] = xyz([&frames[0].normal, &frames[1].normal]);
        let u_fwd = -ax;
        // air · n
        let w_down = ax * nx + ay * ny + az * nz;
        let speed = (u_fwd * u_fwd + w_down * w_down).sqrt();
        let inv = k(1.0) / speed;
        let theta_a = w_down.atan2(u_fwd);
        let moving = speed.gt(k(1e-9));
        let ct = F2::select(moving, u_fwd * inv, k(1.0));
        let st = F2::select(moving, w_down * inv, k(0.0));
        let [qx, qy, qz] = xyz([&frames[0].pitch_axis, &frames[1].pitch_axis]);
        PairInflow {
            u: speed,
            inv_u: inv,
            theta_a,
            cos_theta_a: ct,
            sin_theta_a: st,
            // x̂ ct − n st and x̂ st + n ct (x̂ · ct = (ct, 0 ct, 0 ct))
            thrust_dir: [ct - nx * st, k(0.0) * ct - ny * st, k(0.0) * ct - nz * st],
            lift_dir: [st + nx * ct, k(0.0) * st + ny * ct, k(0.0) * st + nz * ct],
            // ω · pitch axis
            pitch_rate: wx * qx + wy * qy + wz * qz,
        }
    }
}

/// Angular momentum of the spinning drive along −x per unit crank rate [kg m²]: the gear train
/// is a two-stage spur reduction (docs/model.md §5, N = 50); each external mesh reverses the
/// sense of rotation, so the motor rotor turns with the crank at N q̇1 and the intermediate
/// shaft against both at √N q̇1 (two equal stages). With `masses.gear_inertia` J_g given
/// reflected to the crank (J_g = J_own N₂², N₂ = √N), the intermediate shaft's own momentum is
/// −J_own √N q̇1 = −(J_g/√N) q̇1. So `h = J_rot N − J_g/√N + m1 l1²/3` (rotor + intermediate
/// shaft + crank arm as a rod about its end): 4.73e−7 kg m² with the defaults (the v0 model took
/// J_rot N + J_g + m1 l1²/3 = 7.01e−7, the intermediate shaft with the crank's sense and its
/// reflected inertia).
pub fn spin_momentum_per_crank_rate(p: &Params) -> f64 {
    let m = &p.masses;
    let n = p.motor.gear_ratio;
    m.rotor_inertia * n - m.gear_inertia / n.sqrt()
        + m.m1 * p.linkage.l1_mm * p.linkage.l1_mm * 1e-6 / 3.0
}

/// The wings' mean pose: each spar direction and both wings' inertia about the CG, averaged
/// over [`MEAN_POSE_SAMPLES`] equally spaced crank angles with the gearbox centred.
fn mean_wing_pose(
    flap: &FlappingModel,
    wing: &WingMass,
    hinge: Vector3<f64>,
) -> ([Vector3<f64>; 2], Matrix3<f64>) {
    let (mut spar, mut inertia) = ([Vector3::zeros(); 2], Matrix3::zeros());
    for k in 0..MEAN_POSE_SAMPLES {
        let q1 = 2.0 * std::f64::consts::PI * k as f64 / MEAN_POSE_SAMPLES as f64;
        let (sin_q1, cos_q1) = crate::math::portable::sin_cos(q1);
        let kin = flap.geometry.pair(cos_q1, sin_q1, 0.0);
        for (i, (side, motion)) in
            [(Side::Right, kin.right_wing()), (Side::Left, kin.left_wing())].into_iter().enumerate()
        {
            let f = flap.wing.frame(side, &motion, hinge);
            spar[i] += f.spar;
            inertia += wing.inertia(&f.hinge, &f.spar);
        }
    }
    let n = 1.0 / MEAN_POSE_SAMPLES as f64;
    ([spar[0] * n, spar[1] * n], inertia * n)
}

/// The free-flight vehicle model.
#[derive(Debug, Clone)]
pub struct Vehicle {
    flap: FlappingModel,
    tail: TailModel,
    servo: GearboxServo,
    mass: MassProps,
    gravity: f64,
    rho: f64,
    wing_area: f64,
    aspect_ratio: f64,
    hinge: Vector3<f64>,
    cg_per_offset: f64,
    reaction: bool,
    apparent_mass: bool,
    wing: WingMass,
    spin_inertia: f64,
    /// Crank-angle mean of each wing's spar direction at c = 0 (right, left).
    mean_spar: [Vector3<f64>; 2],
    /// Crank-angle mean of both wings' inertia about the CG at c = 0 [kg m²].
    mean_wing_inertia: Matrix3<f64>,
    downwash_lag: f64,
    airframe: Airframe,
}

/// Number of crank angles the wings' mean pose is averaged over (a 5° grid).
const MEAN_POSE_SAMPLES: usize = 72;

/// One wing as the body sees it: a thin spanwise rod of mass `m` with its CG `r` out along the
/// spar, inertia `i_cg` about its CG for any axis across the spar (none along it).
#[derive(Debug, Clone, Copy)]
struct WingMass {
    m: f64,
    r: f64,
    i_cg: f64,
}

impl WingMass {
    /// Inertia about the reference point of a wing with its hinge at `hinge` and spar `spar`:
    /// `(|ρ|² 1 − ρ ρᵀ) m + (1 − s sᵀ) i_cg` with ρ = hinge + r s.
    #[inline(always)]
    fn inertia(&self, hinge: &Vector3<f64>, spar: &Vector3<f64>) -> Matrix3<f64> {
        let rho = hinge + spar * self.r;
        let n2 = rho.norm_squared();
        // entry (i, j) of the matrix form, each product once (ρ_i ρ_j = ρ_j ρ_i exactly): the
        // identity's 1 and 0 kept as operands so the bits match `(1 |ρ|² − ρ ρᵀ) m + ...`
        symmetric(|i, j| {
            let one = if i == j { 1.0 } else { 0.0 };
            (one * n2 - rho[i] * rho[j]) * self.m + (one - spar[i] * spar[j]) * self.i_cg
        })
    }
}

/// The symmetric 3×3 matrix with entry `f(i, j)` at (i, j) and (j, i), i ≥ j (6 evaluations).
#[inline(always)]
fn symmetric(f: impl Fn(usize, usize) -> f64) -> Matrix3<f64> {
    let (xx, yy, zz) = (f(0, 0), f(1, 1), f(2, 2));
    let (yx, zx, zy) = (f(1, 0), f(2, 0), f(2, 1));
    Matrix3::new(xx, yx, zx, yx, yy, zy, zx, zy, zz)
}

impl Vehicle {
    /// Build from parameters (validated here).
    pub fn new(p: &Params) -> Result<Self, ConfigError> {
        p.validate()?;
        let b = &p.body;
        let mass = MassProps::new(p.mass, b.inertia, [0.0, b.inertia_xz, 0.0]).map_err(|e| {
            ConfigError::Invalid { field: "body.inertia".into(), message: e.to_string() }
        })?;
        let m = &p.masses;
        let flap = FlappingModel::new(p);
        let hinge = Vector3::new(b.hinge_x, 0.0, b.hinge_z);
        let wing = WingMass {
            m: m.wing,
            r: m.wing_cg_r,
            i_cg: (m.wing_inertia - m.wing * m.wing_cg_r * m.wing_cg_r).max(0.0),
        };
        let (mean_spar, mean_wing_inertia) = mean_wing_pose(&flap, &wing, hinge);
        // the airframe without the wings (about the CG, at the wings' mean pose) must be a body
        if (mass.inertia_b() - mean_wing_inertia).cholesky().is_none() {
            return Err(ConfigError::Invalid {
                field: "body.inertia".into(),
                message: format!(
                    "{:?} kg m^2 is less than the wings' own inertia about the CG (diagonal {:?}); \
                     body.inertia is the whole vehicle's, wings included",
                    b.inertia,
                    [
                        mean_wing_inertia[(0, 0)],
                        mean_wing_inertia[(1, 1)],
                        mean_wing_inertia[(2, 2)]
                    ]
                ),
            });
        }
        Ok(Self {
            flap,
            tail: TailModel::new(&p.tail, &p.body, p.aero.rho, p.aero.cd_cf),
            servo: GearboxServo::new(&p.actuator),
            mass,
            gravity: p.gravity,
            rho: p.aero.rho,
            wing_area: 2.0 * p.wing.area(),
            aspect_ratio: p.wing.aspect_ratio(),
            hinge,
            cg_per_offset: -b.gearbox_mass / p.mass,
            reaction: b.inertial_reaction,
            apparent_mass: b.apparent_mass,
            wing,
            spin_inertia: spin_momentum_per_crank_rate(p),
            mean_spar,
            mean_wing_inertia,
            downwash_lag: p.tail.downwash_lag,
            airframe: Airframe {
                span_m: 2.0 * p.wing.semi_span,
                tail_arm_m: (b.hinge_x - p.tail.horizontal.position[0]).max(0.0),
            },
        })
    }

    /// The flapping drive.
    pub fn flapping(&self) -> &FlappingModel {
        &self.flap
    }

    /// Battery state of charge in [0, 1] at state `x`.
    pub fn state_of_charge(&self, x: &[f64; NX]) -> f64 {
        self.flap.motor.state_of_charge(x[ICHARGE])
    }

    /// Battery open-circuit voltage [V] at state `x`.
    #[inline]
    pub fn battery_ocv(&self, x: &[f64; NX]) -> f64 {
        let m = &self.flap.motor;
        m.open_circuit_voltage(m.state_of_charge(x[ICHARGE]))
    }

    /// The span and tail arm the wind model needs (rotary turbulence, the gust's tail delay).
    pub fn airframe(&self) -> Airframe {
        self.airframe
    }

    /// The gearbox servo.
    pub fn servo(&self) -> &GearboxServo {
        &self.servo
    }

    /// Mass properties.
    pub fn mass_props(&self) -> &MassProps {
        &self.mass
    }

    /// A state flying level at `airspeed` [m/s] heading along world +x, crank at q1 = 90° and
    /// `crank_rate` [rad/s], pitched up by `pitch` [rad] with the velocity horizontal.
    pub fn level_state(
        &self,
        airspeed: f64,
        pitch: f64,
        crank_rate: f64,
        altitude: f64,
    ) -> [f64; NX] {
        let b = BodyState {
            pos_w: Vector3::new(0.0, 0.0, altitude),
            vel_w: Vector3::new(airspeed, 0.0, 0.0),
            att: crate::model::body::attitude_from_euler(0.0, pitch, 0.0),
            omega_b: Vector3::zeros(),
        };
        let mut x = [0.0; NX];
        x[..13].copy_from_slice(&b.to_array());
        x[IQ1] = std::f64::consts::FRAC_PI_2;
        x[IQ1D] = crank_rate;
        x
    }

    /// Evaluate the drive and all loads at state `x` with wind `wind_w` [m/s] (world frame).
    ///
    /// The stage quaternion `x[6..10]` is normalised once here: the loads use that attitude, and
    /// the returned [`BodyState`] carries it, so [`Self::derivative`] hands
    /// [`body::derivative`] the normalised quaternion (not the raw stage one): the quaternion
    /// rate is `½ q̂ ⊗ (0, ω)` with `q̂ = q · (1/|q|)`. The step renormalises after each RK4 step.
    /// The wings' apparent mass against the body's acceleration is not summed here (the
    /// `FlapOutput`'s `added_mass` is zero; [`Self::moving_parts`] gives it): loads and
    /// diagnostics do not depend on it, and this runs once per control step for the observation.
    pub fn evaluate(
        &self,
        x: &[f64; NX],
        u: &Controls,
        wind_w: &Vector3<f64>,
    ) -> (FlapOutput, Diagnostics, Vector3<f64>, BodyState) {
        let (f, d, g, b, _) = self.evaluate_with::<true>(x, u, &AirSample::uniform(*wind_w), false);
        (f, d, g, b)
    }

    /// [`Self::evaluate`] in the air `air` (wings, tail and rotary turbulence, world frame).
    pub fn evaluate_in(
        &self,
        x: &[f64; NX],
        u: &Controls,
        air: &AirSample,
    ) -> (FlapOutput, Diagnostics, Vector3<f64>, BodyState) {
        let (f, d, g, b, _) = self.evaluate_with::<true>(x, u, air, false);
        (f, d, g, b)
    }

    /// Linear momentum [kg m/s] and angular momentum about the world origin [kg m²/s] (world
    /// frame) of body, wings and drive at state `x`: what the body equations conserve when no
    /// external load acts (docs/model.md §6.1).
    pub fn momentum(&self, x: &[f64; NX]) -> (Vector3<f64>, Vector3<f64>) {
        let (parts, _) = self.moving_parts(x);
        let mut a = [0.0; 13];
        a.copy_from_slice(&x[..13]);
        body::momentum_moving(&BodyState::from_array(&a), &self.mass, &parts)
    }

    /// The wings and the drive as moving parts of the body, and the wings' apparent mass
    /// against the body's acceleration (6×6 about the CG), at state `x` in still air
    /// (docs/model.md §6.1, §6.2).
    pub fn moving_parts(&self, x: &[f64; NX]) -> (MovingParts, Matrix6<f64>) {
        let u = Controls::default();
        let air = AirSample::uniform(Vector3::zeros());
        let (flap, _, _, _, parts) = self.evaluate_with::<false>(x, &u, &air, self.apparent_mass);
        (parts, self.added_mass(&flap))
    }

    /// [`Self::evaluate`]; with `DIAG = false` the diagnostics that the state derivative does not
    /// use (airspeed, α, β) are left at zero; with `added_mass = false` the wings' apparent mass
    /// against the body's acceleration is not summed (zero in the `FlapOutput`).
    #[inline(always)]
    fn evaluate_with<const DIAG: bool>(
        &self,
        x: &[f64; NX],
        u: &Controls,
        air: &AirSample,
        added_mass: bool,
    ) -> (FlapOutput, Diagnostics, Vector3<f64>, BodyState, MovingParts) {
        let mut a = [0.0; 13];
        a.copy_from_slice(&x[..13]);
        let mut bs = BodyState::from_array(&a);
        let q = *bs.att.quaternion();
        let att = UnitQuaternion::new_unchecked(q * (1.0 / q.norm()));
        bs.att = att;
        let v_b = att.inverse_transform_vector(&bs.vel_w);
        // the loads see the body's rate relative to the (rotating) air, ω − ω_g
        let w_b = bs.omega_b - att.inverse_transform_vector(&air.rotation_w);
        let wind_b = att.inverse_transform_vector(&air.wings_w);
        let tail_wind_b = att.inverse_transform_vector(&air.tail_w);
        let g_b = att.inverse_transform_vector(&Vector3::new(0.0, 0.0, -self.gravity));
        let c = x[IC];
        let cg = Vector3::new(0.0, self.cg_per_offset * c, 0.0);
        let (q1, q1d) = (x[IQ1], x[IQ1D]);
        let rel_air = wind_b - v_b;
        let flap = self.flap.evaluate_with::<true, _>(
            q1,
            q1d,
            c,
            Drive::Battery { duty: u.throttle, v_oc: self.battery_ocv(x) },
            [-g_b.y, g_b.z],
            self.hinge - cg,
            &mut BodyInflow { rel_air, w_b },
            added_mass,
        );
        let wings = Wrench {
            force: flap.right.force + flap.left.force,
            moment: flap.right.moment + flap.left.moment,
        };
        let (reaction, parts) = if self.reaction {
            self.reaction(&flap, q1d)
        } else {
            (Wrench::default(), MovingParts::default())
        };
        let tail = self.tail.loads(&v_b, &w_b, &wind_b, &tail_wind_b, x[IEPS], &cg);
        let rel = v_b - wind_b;
        let vxz2 = rel.x * rel.x + rel.z * rel.z;
        let wing_cl = if vxz2 > 0.25 {
            // lift ⊥ the x–z velocity: direction (sin γ, cos γ) with γ = atan2(−w, u)
            let inv = 1.0 / vxz2.sqrt();
            let lift = (-wings.force.x * rel.z + wings.force.z * rel.x) * inv;
            lift / (0.5 * self.rho * vxz2 * self.wing_area)
        } else {
            0.0
        };
        let (airspeed, alpha, beta) = if DIAG {
            (
                rel.norm(),
                crate::math::portable::atan2(-rel.z, rel.x),
                crate::math::portable::atan2(-rel.y, vxz2.sqrt()),
            )
        } else {
            (0.0, 0.0, 0.0)
        };
        let diag = Diagnostics {
            crank_acc: flap.crank_acc,
            motor: flap.motor,
            wings,
            reaction,
            tail,
            airspeed,
            alpha,
            beta,
            attached: 0.5 * (flap.right.attached + flap.left.attached),
            wing_cl,
        };
        (flap, diag, g_b, bs, parts)
    }

    /// The flapping wings and the spinning drive as [`MovingParts`] of the body, and their
    /// inertial reaction `(−S°°, −h_rel°)` on it (docs/model.md §6.1). Each wing is a spanwise
    /// rod ([`WingMass`]) turning about its hinge (right wing about −x, left about +x, tip up)
    /// at q̇_w = q_w' q̇1; the drive carries `−h q̇1 x̂`. Inlined: as a call it made the caller
    /// store the whole `FlapOutput` (a 488-byte copy of the linkage state per evaluation) to
    /// pass it by reference.
    #[inline(always)]
    fn reaction(&self, f: &FlapOutput, q1d: f64) -> (Wrench, MovingParts) {
        let qdd = f.crank_acc;
        let WingMass { m, r, i_cg } = self.wing;
        // both wings at once, lane 0 right, lane 1 left: each lane does the operations of the
        // nalgebra expressions in the comments, in their order; the sums over the wings (right
        // first) are made per component at the end
        let k = F2::splat;
        let (rm, lm) = (f.kin.right_wing(), f.kin.left_wing());
        // the frames by value: references into `f` made the caller store the whole
        // `FlapOutput` (and spill around the strip kernel)
        let (fr, fl) = (f.right_frame, f.left_frame);
        let v =
            |a: &Vector3<f64>, b: &Vector3<f64>| [F2([a.x, b.x]), F2([a.y, b.y]), F2([a.z, b.z])];
        let (s, n, hinge) =
            (v(&fr.spar, &fl.spar), v(&fr.normal, &fl.normal), v(&fr.hinge, &fl.hinge));
        let mean_spar = v(&self.mean_spar[0], &self.mean_spar[1]);
        // −x̂ (right: −1, −0, −0) and x̂ (left)
        let axis = [F2([-1.0, 1.0]), F2([-0.0, 0.0]), F2([-0.0, 0.0])];
        let (d0, d1) = (F2([rm.d[0], lm.d[0]]), F2([rm.d[1], lm.d[1]]));
        let wd = d0 * k(q1d);
        let wdd = d1 * k(q1d) * k(q1d) + d0 * k(qdd);
        let each = |f: &dyn Fn(usize) -> F2| [f(0), f(1), f(2)];
        let cross = |a: &[F2; 3], b: &[F2; 3]| {
            [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
        };
        // ρ = E + r s; ṡ = n q̇_w, ρ̇ = r ṡ, ρ̈ = r (n q̈_w − s q̇_w²)
        let rho = each(&|i| hinge[i] + s[i] * k(r));
        let s_dot = each(&|i| n[i] * wd);
        let rho_dot = each(&|i| s_dot[i] * k(r));
        let a_rel = each(&|i| (n[i] * wdd - s[i] * (wd * wd)) * k(r));
        // force = −a_rel m; moment = ρ × force − axis (i_cg q̈_w)
        let force = each(&|i| -a_rel[i] * k(m));
        let rxf = cross(&rho, &force);
        let iw = k(i_cg) * wdd;
        let moment = each(&|i| rxf[i] - axis[i] * iw);
        // S += (s − s̄) (m r), S° += ρ̇ m, h_rel += (ρ × ρ̇) m + axis (i_cg q̇_w)
        let first = each(&|i| (s[i] - mean_spar[i]) * k(m * r));
        let first_rate = each(&|i| rho_dot[i] * k(m));
        let rxr = cross(&rho, &rho_dot);
        let iwd = k(i_cg) * wd;
        let momentum = each(&|i| rxr[i] * k(m) + axis[i] * iwd);
        // `WingMass::inertia(E, s)` and `WingMass::inertia_rate(ρ, ρ̇, s, ṡ)`: ρ·ρ (nalgebra's
        // `norm_squared`, summed from 0), 2 ρ·ρ̇
        let n2 = k(0.0) + (rho[0] * rho[0] + rho[1] * rho[1] + rho[2] * rho[2]);
        let d = k(2.0) * (rho[0] * rho_dot[0] + rho[1] * rho_dot[1] + rho[2] * rho_dot[2]);
        let one = |i: usize, j: usize| k(if i == j { 1.0 } else { 0.0 });
        let inertia = |i: usize, j: usize| {
            (one(i, j) * n2 - rho[i] * rho[j]) * k(m) + (one(i, j) - s[i] * s[j]) * k(i_cg)
        };
        let inertia_rate = |i: usize, j: usize| {
            (one(i, j) * d - rho_dot[i] * rho[j] - rho[i] * rho_dot[j]) * k(m)
                - (s_dot[i] * s[j] + s[i] * s_dot[j]) * k(i_cg)
        };
        let lower =
            |f: &dyn Fn(usize, usize) -> F2| [f(0, 0), f(1, 0), f(1, 1), f(2, 0), f(2, 1), f(2, 2)];
        let (di, dr) = (lower(&inertia), lower(&inertia_rate));
        // the sums over the wings: init, + right, + left
        let sum = |init: f64, x: F2| (init + x.0[0]) + x.0[1];
        let vsum = |x: &[F2; 3]| Vector3::new(sum(0.0, x[0]), sum(0.0, x[1]), sum(0.0, x[2]));
        let mat = |init: &Matrix3<f64>, l: &[F2; 6]| {
            let e = |i: usize, j: usize| {
                l[if i >= j { i * (i + 1) / 2 + j } else { j * (j + 1) / 2 + i }]
            };
            Matrix3::from_fn(|i, j| sum(init[(i, j)], e(i, j)))
        };
        let mut out = Wrench { force: vsum(&force), moment: vsum(&moment) };
        let mut parts = MovingParts {
            first_moment: vsum(&first),
            first_moment_rate: vsum(&first_rate),
            inertia: mat(&-self.mean_wing_inertia, &di),
            inertia_rate: mat(&Matrix3::zeros(), &dr),
            momentum: vsum(&momentum),
        };
        // the drive's angular momentum −h q̇1 x̂ (rotor and crank about −x as q1 grows, CCW
        // seen from behind; the intermediate shaft against them): reaction +h q̈1 x̂
        out.moment += Vector3::x() * (self.spin_inertia * qdd);
        parts.momentum -= Vector3::x() * (self.spin_inertia * q1d);
        (out, parts)
    }

    /// The wings' apparent mass against the body's acceleration (docs/model.md §6.2), about the
    /// CG; zero with `body.apparent_mass = false`.
    #[inline(always)]
    fn added_mass(&self, f: &FlapOutput) -> Matrix6<f64> {
        if self.apparent_mass {
            f.right.added_mass.matrix_with(&f.left.added_mass)
        } else {
            Matrix6::zeros()
        }
    }

    /// Time derivative of the state.
    pub fn derivative(
        &self,
        x: &[f64; NX],
        u: &Controls,
        wind_w: &Vector3<f64>,
    ) -> ([f64; NX], Diagnostics) {
        self.derivative_with::<true>(x, u, &AirSample::uniform(*wind_w))
    }

    /// [`Self::derivative`] in the air `air`.
    pub fn derivative_in(
        &self,
        x: &[f64; NX],
        u: &Controls,
        air: &AirSample,
    ) -> ([f64; NX], Diagnostics) {
        self.derivative_with::<true>(x, u, air)
    }

    /// [`Self::derivative`]; `DIAG = false` skips the diagnostics it does not need (the
    /// derivative itself is bit-identical).
    #[inline(always)]
    fn derivative_with<const DIAG: bool>(
        &self,
        x: &[f64; NX],
        u: &Controls,
        air: &AirSample,
    ) -> ([f64; NX], Diagnostics) {
        let (flap, diag, _g_b, bs, parts) =
            self.evaluate_with::<DIAG>(x, u, air, self.apparent_mass);
        let force = diag.force();
        let moment = diag.wings.moment
            + diag.reaction.moment
            + diag.tail.horizontal.moment
            + diag.tail.vertical.moment
            + diag.tail.body.moment;
        // `bs.att` is the normalised stage quaternion (see `evaluate`)
        let g_w = Vector3::new(0.0, 0.0, -self.gravity);
        let added = self.added_mass(&flap);
        let d = body::derivative_moving(&bs, force, moment, &self.mass, g_w, &parts, &added);
        let mut dx = [0.0; NX];
        dx[..13].copy_from_slice(&d.to_array());
        dx[IQ1] = x[IQ1D];
        dx[IQ1D] = diag.crank_acc;
        dx[IC] = self.servo.rate(x[IC], u.offset_cmd);
        dx[IEPS] = (2.0 * diag.wing_cl / (std::f64::consts::PI * self.aspect_ratio) - x[IEPS])
            / self.downwash_lag;
        dx[IENERGY] = diag.motor.battery_power;
        dx[ICHARGE] = diag.motor.battery_current;
        (dx, diag)
    }

    /// Advance the state by `dt` [s] with RK4 (controls and wind held), then renormalise the
    /// attitude quaternion.
    pub fn step(&self, x: &mut [f64; NX], u: &Controls, wind_w: &Vector3<f64>, dt: f64) {
        self.step_in(x, u, &AirSample::uniform(*wind_w), dt);
    }

    /// [`Self::step`] in the air `air` (held over the step).
    pub fn step_in(&self, x: &mut [f64; NX], u: &Controls, air: &AirSample, dt: f64) {
        let next = rk4(x, dt, |s| self.derivative_with::<false>(s, u, air).0);
        *x = next;
        let n = (x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9]).sqrt();
        if n > 0.0 && n.is_finite() {
            for v in &mut x[6..10] {
                *v /= n;
            }
        }
        if x[IQ1] > 4.0 * std::f64::consts::PI {
            x[IQ1] -= 2.0 * std::f64::consts::PI;
        }
    }
}
