//! The flapping drive: motor, crank, AIFM linkage and both wings, coupled.
//!
//! One evaluation takes the crank state (q1, q̇1), the gearbox offset c and the drive (throttle,
//! or a prescribed constant crank speed), evaluates the linkage (`kinematics`), the crank inertia
//! (`mechanism`), the motor (`motor`) and both wings' DeLaurier loads (`aero`) with a
//! caller-supplied local inflow per strip, and solves the reduced crank equation
//!
//! ```text
//! (J + J_am) q̈1 = τ_crank + Q_aero(q̈1 = 0) − ½ J' q̇1² − V'
//! J_am = −Σ_w q_w' ∂M_w/∂q̈1,     Q_aero = Σ_w M_w q_w'
//! ```
//!
//! for q̈1 (docs/model.md §3). With a prescribed crank speed q̈1 = 0 and the crank torque is the
//! one required to hold that speed. The wing loads returned already include the q̈1 terms.
//!
//! Frames: wing forces and moments come out in the frame of the inflow directions the caller
//! supplies (body FLU in free flight, wind axes on the tethered bed), moments about the
//! caller's reference point, with the hinge line centre at `hinge_centre`.

use nalgebra::Vector3;

use crate::model::aero::wing::{PairFlows, PairInflow};
use crate::model::aero::{CrankMotion, Side, StripInflow, WingFrame, WingLoads, WingModel};
use crate::model::kinematics::{LinkageGeometry, PairKinematics, V2};
use crate::model::mechanism::{CrankInertia, Mechanism};
use crate::model::motor::{MotorModel, MotorOutput};
use crate::model::params::Params;

/// How the crank is driven.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Drive {
    /// Motor at throttle (ESC duty) u ∈ [0, 1], the battery at its reset state of charge.
    Throttle(f64),
    /// Motor at ESC duty `duty` ∈ [0, 1] from a battery of open-circuit voltage `v_oc` [V].
    Battery {
        /// ESC duty in [0, 1].
        duty: f64,
        /// Battery open-circuit voltage [V].
        v_oc: f64,
    },
    /// Crank held at its current speed (q̈1 = 0) by whatever torque it takes.
    PrescribedSpeed,
    /// Motor disconnected: no torque on the crank (free coasting; energy tests).
    Coast,
}

/// Everything one evaluation of the drive produces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlapOutput {
    /// Crank acceleration q̈1 [rad/s²].
    pub crank_acc: f64,
    /// Torque applied to the crank by the motor (or the prescribed drive) [N m].
    pub crank_torque: f64,
    /// Generalised aerodynamic force at the crank Q_aero [N m] (includes apparent mass).
    pub q_aero: f64,
    /// Motor operating point (zero current for a prescribed speed).
    pub motor: MotorOutput,
    /// Crank inertia terms.
    pub inertia: CrankInertia,
    /// Apparent-mass inertia reflected to the crank [kg m²].
    pub added_inertia: f64,
    /// Linkage state.
    pub kin: PairKinematics,
    /// Right wing loads (final, with q̈1).
    pub right: WingLoads,
    /// Left wing loads.
    pub left: WingLoads,
    /// Right wing frame.
    pub right_frame: WingFrame,
    /// Left wing frame.
    pub left_frame: WingFrame,
}

impl FlapOutput {
    /// Aerodynamic power absorbed by both wings, −Σ M_w q̇_w [W].
    pub fn aero_power(&self, crank_rate: f64) -> f64 {
        -(self.right.hinge * self.kin.right_wing().d[0]
            + self.left.hinge * self.kin.left_wing().d[0])
            * crank_rate
    }
}

/// The crank-equation part of [`FlapOutput`]: what an integrator of the crank state needs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CrankOutput {
    /// Crank acceleration q̈1 [rad/s²].
    pub crank_acc: f64,
    /// Torque applied to the crank by the motor (or the prescribed drive) [N m].
    pub crank_torque: f64,
    /// Motor operating point (zero current for a prescribed speed).
    pub motor: MotorOutput,
}

/// Source of the freestream of strip `i` on both wings (right, left) at once, given the strip's
/// positions and the wing frames, with 1/U.
pub(crate) trait FlapInflow {
    /// Freestream and 1/U of strip `i` on each wing.
    fn flows(&mut self, i: usize, pos: [Vector3<f64>; 2], frames: [&WingFrame; 2]) -> PairInflow;
}

/// The public per-side inflow closure as [`FlapInflow`].
struct PerSide<F>(F);

impl<F: FnMut(Side, usize, &Vector3<f64>, &WingFrame) -> StripInflow> FlapInflow for PerSide<F> {
    #[inline(always)]
    fn flows(&mut self, i: usize, p: [Vector3<f64>; 2], f: [&WingFrame; 2]) -> PairInflow {
        let r = (self.0)(Side::Right, i, &p[0], f[0]);
        let l = (self.0)(Side::Left, i, &p[1], f[1]);
        PairInflow::pack((r, 1.0 / r.u), (l, 1.0 / l.u))
    }
}

/// A [`FlapInflow`] bound to the two wing frames.
struct WithFrames<'a, 'b, P>(&'a mut P, [&'b WingFrame; 2]);

impl<P: FlapInflow> PairFlows for WithFrames<'_, '_, P> {
    #[inline(always)]
    fn flows(&mut self, i: usize, pos: [Vector3<f64>; 2]) -> PairInflow {
        self.0.flows(i, pos, self.1)
    }
}

/// Precomputed flapping drive.
#[derive(Debug, Clone, PartialEq)]
pub struct FlappingModel {
    /// Linkage geometry.
    pub geometry: LinkageGeometry,
    /// Crank inertia model.
    pub mechanism: Mechanism,
    /// Wing aerodynamics.
    pub wing: WingModel,
    /// Motor.
    pub motor: MotorModel,
}

impl FlappingModel {
    /// Build from validated parameters.
    pub fn new(p: &Params) -> Self {
        Self {
            geometry: LinkageGeometry::from(&p.linkage),
            mechanism: Mechanism::new(p),
            wing: WingModel::new(p),
            motor: MotorModel::new(&p.motor),
        }
    }

    /// Evaluate at crank angle `q1` [rad], rate `q1_rate` [rad/s], gearbox offset `c` [m].
    /// `gravity_yz` is gravity in the mechanism plane [m/s²]; `inflow(side, i, position,
    /// frame)` returns strip `i`'s local freestream.
    #[inline]
    pub fn evaluate<F>(
        &self,
        q1: f64,
        q1_rate: f64,
        c: f64,
        drive: Drive,
        gravity_yz: V2,
        hinge_centre: Vector3<f64>,
        inflow: F,
    ) -> FlapOutput
    where
        F: FnMut(Side, usize, &Vector3<f64>, &WingFrame) -> StripInflow,
    {
        self.evaluate_with::<true, _>(
            q1,
            q1_rate,
            c,
            drive,
            gravity_yz,
            hinge_centre,
            &mut PerSide(inflow),
            true,
        )
    }

    /// Only the crank equation of [`Self::evaluate`]: q̈1, the crank torque and the motor
    /// operating point, bit-identical to those of `evaluate` with the same arguments, without
    /// the wing forces and moments.
    #[inline]
    pub fn crank(
        &self,
        q1: f64,
        q1_rate: f64,
        c: f64,
        drive: Drive,
        gravity_yz: V2,
        hinge_centre: Vector3<f64>,
        inflow: impl FnMut(Side, usize, &Vector3<f64>, &WingFrame) -> StripInflow,
    ) -> CrankOutput {
        let o = self.evaluate_with::<false, _>(
            q1,
            q1_rate,
            c,
            drive,
            gravity_yz,
            hinge_centre,
            &mut PerSide(inflow),
            false,
        );
        CrankOutput { crank_acc: o.crank_acc, crank_torque: o.crank_torque, motor: o.motor }
    }

    /// [`Self::evaluate`] with an inflow that gives strip `i` of both wings at once (positions and
    /// frames right, left) and also returns 1/U; `FULL = false` fills only the crank equation
    /// (wing loads hold their hinge terms alone); `added_mass = false` leaves the wings'
    /// [`WingLoads::added_mass`] zero (a caller that does not move the body by it).
    #[inline(always)]
    pub(crate) fn evaluate_with<const FULL: bool, F: FlapInflow>(
        &self,
        q1: f64,
        q1_rate: f64,
        c: f64,
        drive: Drive,
        gravity_yz: V2,
        hinge_centre: Vector3<f64>,
        inflow: &mut F,
        added_mass: bool,
    ) -> FlapOutput {
        let (sin_q1, cos_q1) = crate::math::portable::sin_cos(q1);
        let kin = self.geometry.pair(cos_q1, sin_q1, c);
        let inertia = self.mechanism.inertia(&kin, gravity_yz);
        let crank = CrankMotion { cos_q1, sin_q1, rate: q1_rate };
        let (rm, lm) = (kin.right_wing(), kin.left_wing());
        let right_frame = self.wing.frame(Side::Right, &rm, hinge_centre);
        let left_frame = self.wing.frame(Side::Left, &lm, hinge_centre);
        let frames = [&right_frame, &left_frame];
        let [r0, l0] = self.wing.integrate_pair::<FULL, _>(
            frames,
            [&rm, &lm],
            &crank,
            &mut WithFrames(inflow, frames),
            added_mass,
        );
        let q0 = r0.hinge * rm.d[0] + l0.hinge * lm.d[0];
        let added_inertia = -(r0.hinge_qdd * rm.d[0] + l0.hinge_qdd * lm.d[0]);
        let rest = 0.5 * inertia.dj * q1_rate * q1_rate + inertia.dv;
        let motor = match drive {
            Drive::Throttle(u) => Some(self.motor.output(u, q1_rate)),
            Drive::Battery { duty, v_oc } => Some(self.motor.output_at(duty, q1_rate, v_oc)),
            Drive::PrescribedSpeed | Drive::Coast => None,
        };
        let (crank_acc, crank_torque, motor) = match (motor, drive) {
            (Some(m), _) => {
                let acc = (m.crank_torque + q0 - rest) / (inertia.j + added_inertia);
                (acc, m.crank_torque, m)
            }
            (None, Drive::PrescribedSpeed) => (0.0, rest - q0, MotorOutput::default()),
            (None, _) => ((q0 - rest) / (inertia.j + added_inertia), 0.0, MotorOutput::default()),
        };
        let right = r0.at(crank_acc);
        let left = l0.at(crank_acc);
        FlapOutput {
            crank_acc,
            crank_torque,
            q_aero: right.hinge * rm.d[0] + left.hinge * lm.d[0],
            motor,
            inertia,
            added_inertia,
            kin,
            right,
            left,
            right_frame,
            left_frame,
        }
    }
}
