//! Tethered test bed: the vehicle held fixed in a uniform airflow (the seed paper's study).
//!
//! The body is fixed with its flapping axis pitched θ_a nose-up relative to a uniform wind of
//! speed U along −x (U = 0 is the paper's bench). The crank is driven by the motor at a fixed
//! throttle, or held at a prescribed constant frequency (docs/model.md §11's constant-speed case).
//! The gearbox offset follows its servo towards the commanded offset.
//!
//! Forces are reported in **wind axes** as the seed does (eqs. 22–23): thrust along the
//! direction of flight (x), lift normal to U in each wing's flapping plane; moments about the
//! centre of the hinge line (y = 0 at hinge height), FLU signs: `M_x > 0` right wing down,
//! `M_y > 0` nose down, `M_z > 0` nose left.
//!
//! State `[q1, q̇1, c]` integrated by RK4 with a fixed step; the cycle means integrate the
//! outputs with the same RK4 stages (exact to the integrator's order) over whole crank cycles
//! delimited at q1 = 90° + k·360°, the boundaries located by cubic Hermite interpolation.

use nalgebra::Vector3;
use serde::Serialize;

use crate::error::{check, ConfigError};
use crate::model::actuator::GearboxServo;
use crate::model::aero::wing::PairInflow;
use crate::model::aero::{StripInflow, WingFrame};
use crate::model::flapping::{Drive, FlapInflow, FlapOutput, FlappingModel};
use crate::model::integrator::rk4;
use crate::model::params::Params;
use std::f64::consts::{FRAC_PI_2, TAU};

/// How the tethered crank is driven.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TetheredDrive {
    /// Motor at a fixed throttle u ∈ [0, 1].
    Throttle(f64),
    /// Constant crank speed at this flapping frequency [Hz].
    Frequency(f64),
}

/// Test-bed settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TetheredConfig {
    /// Airflow speed U [m/s] (≥ 0).
    pub speed: f64,
    /// Pitch of the flapping axis relative to U [rad]. [SEED] 4°.
    pub theta_a: f64,
    /// Crank drive.
    pub drive: TetheredDrive,
    /// Commanded gearbox offset [m] (> 0 toward the right wing).
    pub offset: f64,
}

impl Default for TetheredConfig {
    fn default() -> Self {
        Self {
            speed: 5.0,
            theta_a: 4f64.to_radians(),
            drive: TetheredDrive::Frequency(4.0),
            offset: 0.0,
        }
    }
}

/// The seed paper's tethered study (its Figure 7): one [`TetheredBed`] per gearbox offset, the
/// same airflow, drive and averaging for all. [`TetheredStudy::default`] is the paper's
/// configuration, the one source of the defaults of `aifm-sim tethered`, `aifm sim tethered` and
/// `aifm.sim.tethered`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TetheredStudy {
    /// Gearbox offsets [mm] (> 0 toward the right wing), in the paper's column order: [SEED]
    /// Fig. 7 shows c = +5, 0, −5 mm.
    pub offsets_mm: Vec<f64>,
    /// Airflow speed U [m/s]. [SEED] 5.
    pub speed: f64,
    /// Pitch of the flapping axis relative to U [deg]. [SEED] 4.
    pub theta_a_deg: f64,
    /// Crank drive. [SEED] a constant 4 Hz.
    pub drive: TetheredDrive,
    /// Whole crank cycles averaged after the settling time (1 ..= [`Self::MAX_CYCLES`]).
    pub cycles: usize,
    /// Settling time before averaging [s] (0 ..= [`Self::MAX_SETTLE_S`]).
    pub settle: f64,
}

impl Default for TetheredStudy {
    fn default() -> Self {
        Self {
            offsets_mm: vec![5.0, 0.0, -5.0],
            speed: 5.0,
            theta_a_deg: 4.0,
            drive: TetheredDrive::Frequency(4.0),
            cycles: 4,
            settle: 1.5,
        }
    }
}

/// One offset's result of a [`TetheredStudy`].
#[derive(Debug, Clone, PartialEq)]
pub struct StudyResult {
    /// The commanded offset [mm].
    pub offset_mm: f64,
    /// Means over the averaged cycles.
    pub means: CycleMeans,
    /// The last cycle sampled every 1° of crank angle from 90° to 450°.
    pub samples: Vec<TetheredSample>,
}

impl TetheredStudy {
    /// Most cycles a study averages.
    pub const MAX_CYCLES: usize = 1000;
    /// Longest settling time [s].
    pub const MAX_SETTLE_S: f64 = 60.0;

    /// Check the settings against the parameters (offsets within the actuator travel, cycles,
    /// settling time, and everything [`TetheredBed::new`] checks) without running anything.
    pub fn validate(&self, p: &Params) -> Result<(), ConfigError> {
        if self.offsets_mm.is_empty() {
            return Err(ConfigError::Invalid {
                field: "offsets_mm".into(),
                message: "give at least one gearbox offset (e.g. 5,0,-5)".into(),
            });
        }
        if self.cycles == 0 || self.cycles > Self::MAX_CYCLES {
            return Err(ConfigError::Invalid {
                field: "cycles".into(),
                message: format!(
                    "{} is out of range: expected 1..={}",
                    self.cycles,
                    Self::MAX_CYCLES
                ),
            });
        }
        check("settle", self.settle, 0.0, Self::MAX_SETTLE_S)?;
        let travel = p.actuator.travel_mm;
        for &c in &self.offsets_mm {
            if !(c.is_finite() && c.abs() <= travel) {
                return Err(ConfigError::Invalid {
                    field: "offsets_mm".into(),
                    message: format!(
                        "offset {c} mm is out of range: the gearbox travels ±{travel} mm \
                         (actuator.travel_mm)"
                    ),
                });
            }
            TetheredBed::new(p, self.bed_config(c))?;
        }
        Ok(())
    }

    /// The bed settings of one offset [mm].
    pub fn bed_config(&self, offset_mm: f64) -> TetheredConfig {
        TetheredConfig {
            speed: self.speed,
            theta_a: self.theta_a_deg.to_radians(),
            drive: self.drive,
            offset: offset_mm * 1e-3,
        }
    }

    /// Run the study: per offset, `settle` seconds then `cycles` whole crank cycles. A crank
    /// that does not complete them within 60 s (throttle too low) is an error naming the offset.
    pub fn run(&self, p: &Params) -> Result<Vec<StudyResult>, ConfigError> {
        self.validate(p)?;
        let mut out = Vec::with_capacity(self.offsets_mm.len());
        for &c in &self.offsets_mm {
            let mut bed = TetheredBed::new(p, self.bed_config(c))?;
            let (means, samples) = bed.run_cycles(self.settle, self.cycles);
            if samples.is_empty() {
                return Err(ConfigError::Invalid {
                    field: "drive".into(),
                    message: format!(
                        "offset {c} mm: the crank did not complete {} cycles in 60 s (throttle too low?)",
                        self.cycles
                    ),
                });
            }
            out.push(StudyResult { offset_mm: c, means, samples });
        }
        Ok(out)
    }
}

/// Instantaneous outputs of the bed.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct TetheredSample {
    /// Time [s].
    pub t: f64,
    /// Crank angle q1 [rad] (unwrapped).
    pub q1: f64,
    /// Crank rate [rad/s].
    pub q1_rate: f64,
    /// Gearbox offset [m].
    pub offset: f64,
    /// Right wing angle q4 [rad].
    pub q4: f64,
    /// Left wing angle q7 [rad].
    pub q7: f64,
    /// q̇4 [rad/s].
    pub q4_rate: f64,
    /// q̇7 [rad/s].
    pub q7_rate: f64,
    /// Lift of the right / left wing [N].
    pub lift: [f64; 2],
    /// Thrust of the right / left wing [N].
    pub thrust: [f64; 2],
    /// Moment (roll, pitch, yaw) about the hinge-line centre [N m].
    pub moment: [f64; 3],
    /// Crank torque from the motor or prescribed drive [N m].
    pub crank_torque: f64,
    /// Motor current [A].
    pub current: f64,
    /// Battery power [W].
    pub battery_power: f64,
    /// Aerodynamic power absorbed by the wings [W].
    pub aero_power: f64,
    /// Fraction of strips in separated flow (1 − mean attached weight).
    pub separated_fraction: f64,
}

/// Cycle means of one run (the JSON object of `aifm-sim tethered --json`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct CycleMeans {
    /// Gearbox offset [mm].
    pub offset_mm: f64,
    /// Peak-to-peak right amplitude [deg].
    pub amplitude_right_deg: f64,
    /// Peak-to-peak left amplitude [deg].
    pub amplitude_left_deg: f64,
    /// Crank angles of the right wing's top and bottom reversals [deg].
    pub reversal_right_deg: [f64; 2],
    /// Crank angles of the left wing's top and bottom reversals [deg].
    pub reversal_left_deg: [f64; 2],
    /// Mean lift of the right wing [N].
    pub lift_right_n: f64,
    /// Mean lift of the left wing [N].
    pub lift_left_n: f64,
    /// Mean thrust of the right wing [N].
    pub thrust_right_n: f64,
    /// Mean thrust of the left wing [N].
    pub thrust_left_n: f64,
    /// Mean roll moment [N m] (+ right wing down).
    pub roll_moment_nm: f64,
    /// Mean yaw moment [N m] (+ nose left).
    pub yaw_moment_nm: f64,
    /// Mean pitch moment [N m] (+ nose down).
    pub pitch_moment_nm: f64,
    /// Peak crank torque over the last cycle [N m].
    pub crank_torque_peak_nm: f64,
    /// Mean crank torque [N m].
    pub crank_torque_mean_nm: f64,
    /// Mean flapping frequency [Hz].
    pub frequency_hz: f64,
    /// Mean motor current [A] (0 for a prescribed frequency).
    pub current_mean_a: f64,
    /// Mean battery power [W] (for a prescribed frequency: mean crank power).
    pub power_w: f64,
    /// Mean aerodynamic power absorbed by the wings [W].
    pub aero_power_w: f64,
    /// Mean fraction of separated strips.
    pub separated_fraction: f64,
    /// Crank-speed ripple (max − min)/mean over the last cycle.
    pub speed_ripple: f64,
}

impl CycleMeans {
    /// Mean lift of both wings [N].
    pub fn lift_n(&self) -> f64 {
        self.lift_right_n + self.lift_left_n
    }

    /// Mean thrust of both wings [N].
    pub fn thrust_n(&self) -> f64 {
        self.thrust_right_n + self.thrust_left_n
    }
}

/// Number of integrated outputs appended to the state.
const NOUT: usize = 14;
/// Index in the bed state of the charge drawn from the battery [C] (the last output integral,
/// carried from step to step: the battery discharges during cycle studies too).
const ICHARGE: usize = 3 + NOUT - 1;
/// State length: q1, q̇1, c, then the output integrals.
const NS: usize = 3 + NOUT;

/// The bed's airflow: uniform speed U along −x, the flapping axis pitched θ_a; forces in wind
/// axes (thrust along x, lift along each wing's normal).
struct UniformInflow {
    u: f64,
    inv_u: f64,
    theta_a: f64,
    cos_theta_a: f64,
    sin_theta_a: f64,
}

impl FlapInflow for UniformInflow {
    #[inline(always)]
    fn flows(&mut self, _: usize, _: [Vector3<f64>; 2], frames: [&WingFrame; 2]) -> PairInflow {
        let flow = |frame: &WingFrame| StripInflow {
            u: self.u,
            theta_a: self.theta_a,
            cos_theta_a: self.cos_theta_a,
            sin_theta_a: self.sin_theta_a,
            thrust_dir: Vector3::x(),
            lift_dir: frame.normal,
            pitch_rate: 0.0,
        };
        PairInflow::pack((flow(frames[0]), self.inv_u), (flow(frames[1]), self.inv_u))
    }
}

/// The tethered test bed.
#[derive(Debug, Clone)]
pub struct TetheredBed {
    model: FlappingModel,
    servo: GearboxServo,
    cfg: TetheredConfig,
    /// (sin θ_a, cos θ_a) of `cfg.theta_a`.
    theta_a_trig: (f64, f64),
    gravity: f64,
    dt: f64,
    t: f64,
    y: [f64; NS],
    energy: f64,
    /// Charge drawn from the battery by [`Self::step`] [C].
    charge: f64,
}

impl TetheredBed {
    /// Build a bed; validates the parameters and the settings.
    pub fn new(p: &Params, cfg: TetheredConfig) -> Result<Self, ConfigError> {
        p.validate()?;
        check("speed", cfg.speed, 0.0, 30.0)?;
        check("theta_a", cfg.theta_a, -0.8, 0.8)?;
        let travel = p.actuator.travel_mm * 1e-3;
        check("offset", cfg.offset, -travel, travel)?;
        let q1_rate = match cfg.drive {
            TetheredDrive::Throttle(u) => {
                check("throttle", u, 0.0, 1.0)?;
                // start near the quasi-static speed to shorten the transient
                TAU * 4.0 * u / 0.55
            }
            TetheredDrive::Frequency(f) => {
                check("frequency", f, 0.05, 30.0)?;
                TAU * f
            }
        };
        let mut y = [0.0; NS];
        y[0] = FRAC_PI_2;
        y[1] = q1_rate;
        y[2] = cfg.offset;
        Ok(Self {
            model: FlappingModel::new(p),
            servo: GearboxServo::new(&p.actuator),
            theta_a_trig: crate::math::portable::sin_cos(cfg.theta_a),
            cfg,
            gravity: p.gravity,
            dt: p.numerics.dt,
            t: 0.0,
            y,
            energy: 0.0,
            charge: 0.0,
        })
    }

    /// The drive model (kinematics, mechanism, wings, motor).
    pub fn model(&self) -> &FlappingModel {
        &self.model
    }

    /// Time [s].
    pub fn time(&self) -> f64 {
        self.t
    }

    /// Set the commanded gearbox offset [m] (clamped to the travel).
    pub fn set_offset_command(&mut self, c: f64) {
        self.cfg.offset = c.clamp(-self.servo.travel(), self.servo.travel());
    }

    /// The crank drive; a throttle runs from the battery at its present state of charge (held
    /// over a physics step; the cycle studies do not discharge it).
    fn drive(&self) -> Drive {
        match self.cfg.drive {
            TetheredDrive::Throttle(u) => Drive::Battery { duty: u, v_oc: self.battery_ocv() },
            TetheredDrive::Frequency(_) => Drive::PrescribedSpeed,
        }
    }

    /// Evaluate the drive at a crank state with the bed's uniform inflow.
    pub fn evaluate(&self, q1: f64, q1_rate: f64, c: f64) -> FlapOutput {
        self.evaluate_with(q1, q1_rate, c, self.drive())
    }

    #[inline]
    fn evaluate_with(&self, q1: f64, q1_rate: f64, c: f64, drive: Drive) -> FlapOutput {
        self.model.evaluate_with::<true, _>(
            q1,
            q1_rate,
            c,
            drive,
            [0.0, -self.gravity],
            Vector3::zeros(),
            &mut self.inflow(),
            true,
        )
    }

    /// The bed's uniform inflow.
    #[inline(always)]
    fn inflow(&self) -> UniformInflow {
        let (sin_th, cos_th) = self.theta_a_trig;
        UniformInflow {
            u: self.cfg.speed,
            inv_u: 1.0 / self.cfg.speed,
            theta_a: self.cfg.theta_a,
            cos_theta_a: cos_th,
            sin_theta_a: sin_th,
        }
    }

    fn sample_of(&self, t: f64, q1: f64, q1_rate: f64, c: f64, o: &FlapOutput) -> TetheredSample {
        let (r, l) = (o.kin.right_wing(), o.kin.left_wing());
        let m = o.right.moment + o.left.moment;
        let (crank_power, battery) = (o.crank_torque * q1_rate, o.motor.battery_power);
        TetheredSample {
            t,
            q1,
            q1_rate,
            offset: c,
            q4: r.angle(),
            q7: l.angle(),
            q4_rate: r.d[0] * q1_rate,
            q7_rate: l.d[0] * q1_rate,
            lift: [o.right.lift, o.left.lift],
            thrust: [o.right.thrust, o.left.thrust],
            // FLU: the seed's pitch is nose-down positive, which is +M_y already
            moment: [m.x, m.y, m.z],
            crank_torque: o.crank_torque,
            current: o.motor.current,
            battery_power: if matches!(self.cfg.drive, TetheredDrive::Throttle(_)) {
                battery
            } else {
                crank_power
            },
            aero_power: o.aero_power(q1_rate),
            separated_fraction: 1.0 - 0.5 * (o.right.attached + o.left.attached),
        }
    }

    /// Outputs at the current state.
    pub fn sample(&self) -> TetheredSample {
        let (q1, qd, c) = (self.y[0], self.y[1], self.y[2]);
        self.sample_of(self.t, q1, qd, c, &self.evaluate(q1, qd, c))
    }

    fn derivative(&self, y: &[f64; NS]) -> [f64; NS] {
        let o = self.evaluate(y[0], y[1], y[2]);
        let s = self.sample_of(0.0, y[0], y[1], y[2], &o);
        let mut d = [0.0; NS];
        d[0] = y[1];
        d[1] = o.crank_acc;
        d[2] = self.servo.rate(y[2], self.cfg.offset);
        let outs = [
            s.lift[0],
            s.lift[1],
            s.thrust[0],
            s.thrust[1],
            s.moment[0],
            s.moment[1],
            s.moment[2],
            s.crank_torque,
            s.current,
            s.battery_power,
            s.aero_power,
            s.separated_fraction,
            1.0,
            o.motor.battery_current,
        ];
        d[3..].copy_from_slice(&outs);
        d
    }

    /// Advance by one physics step: crank, gearbox, the battery energy and charge (the output
    /// integrals used by [`Self::run_cycles`] advance with `step_with_means`).
    pub fn step(&mut self) {
        let y = [self.y[0], self.y[1], self.y[2], self.energy, self.charge];
        let drive = self.drive();
        let y = rk4(&y, self.dt, |s| {
            // only the crank equation: bit-identical to `evaluate_with(..).crank_acc`
            let o = self.model.evaluate_with::<false, _>(
                s[0],
                s[1],
                s[2],
                drive,
                [0.0, -self.gravity],
                Vector3::zeros(),
                &mut self.inflow(),
                false,
            );
            let m = o.motor;
            let dc = self.servo.rate(s[2], self.cfg.offset);
            [s[1], o.crank_acc, dc, m.battery_power, m.battery_current]
        });
        self.y[..3].copy_from_slice(&y[..3]);
        self.energy = y[3];
        self.charge = y[4];
        self.y[ICHARGE] = self.charge;
        self.t += self.dt;
    }

    /// Change the drive (e.g. a new throttle) from the next step on.
    pub fn set_drive(&mut self, drive: TetheredDrive) {
        if let TetheredDrive::Frequency(f) = drive {
            self.y[1] = TAU * f;
        }
        self.cfg.drive = drive;
    }

    /// Battery energy used by [`Self::step`] since construction [J].
    pub fn energy(&self) -> f64 {
        self.energy
    }

    /// Battery state of charge in [0, 1].
    pub fn state_of_charge(&self) -> f64 {
        self.model.motor.state_of_charge(self.charge)
    }

    /// Battery open-circuit voltage [V].
    pub fn battery_ocv(&self) -> f64 {
        self.model.motor.open_circuit_voltage(self.state_of_charge())
    }

    /// Physics step [s].
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Crank angle [rad], crank rate [rad/s] and gearbox offset [m].
    pub fn crank_state(&self) -> (f64, f64, f64) {
        (self.y[0], self.y[1], self.y[2])
    }

    /// Commanded offset [m] and the actuator travel [m].
    pub fn offset_command(&self) -> (f64, f64) {
        (self.cfg.offset, self.servo.travel())
    }

    /// Advance by one physics step, integrating the outputs too.
    fn step_with_means(&mut self) {
        let y = self.y;
        self.y = rk4(&y, self.dt, |s| self.derivative(s));
        self.charge = self.y[ICHARGE];
        self.t += self.dt;
    }

    /// Run `settle` seconds, then `cycles` whole crank cycles; returns the cycle means and the
    /// last cycle sampled every 1° of crank angle from 90° to 450°.
    pub fn run_cycles(&mut self, settle: f64, cycles: usize) -> (CycleMeans, Vec<TetheredSample>) {
        let cycles = cycles.max(1);
        while self.t < settle {
            self.step_with_means();
        }
        // next crank angle 90° + k·360° ahead of the current state
        let k0 = ((self.y[0] - FRAC_PI_2) / TAU).floor() + 1.0;
        let targets: Vec<f64> = (0..=cycles).map(|k| FRAC_PI_2 + TAU * (k0 + k as f64)).collect();
        let mut hits: Vec<(f64, [f64; NS])> = Vec::with_capacity(targets.len());
        let mut traj: Vec<(f64, [f64; NS], [f64; NS])> = Vec::new();
        let mut d0 = self.derivative(&self.y);
        let max_steps = (60.0 / self.dt) as usize;
        for _ in 0..max_steps {
            let (t0, y0) = (self.t, self.y);
            self.step_with_means();
            let d1 = self.derivative(&self.y);
            let next = targets[hits.len()];
            if self.y[0] >= next {
                let s = hermite_root(y0[0], y0[1], self.y[0], self.y[1], self.dt, next);
                hits.push((t0 + s * self.dt, hermite_all(&y0, &d0, &self.y, &d1, self.dt, s)));
            }
            if hits.len() >= cycles {
                traj.push((t0, y0, d0));
            }
            d0 = d1;
            if hits.len() > cycles {
                traj.push((self.t, self.y, d0));
                break;
            }
        }
        if hits.len() <= cycles {
            // the crank stalled: report zeros rather than loop forever
            return (CycleMeans { offset_mm: self.y[2] * 1e3, ..Default::default() }, Vec::new());
        }
        let (ta, ya) = hits[0];
        let (tb, yb) = hits[cycles];
        let span = tb - ta;
        let mean = |i: usize| (yb[3 + i] - ya[3 + i]) / span;
        // last cycle resampled at whole degrees of crank angle
        let start = targets[cycles - 1];
        let mut samples = Vec::with_capacity(361);
        let mut seg = 0;
        for deg in 0..=360 {
            let q = start + (deg as f64).to_radians();
            while seg + 2 < traj.len() && traj[seg + 1].1[0] < q {
                seg += 1;
            }
            let (t0, y0, d0) = traj[seg];
            let (t1, y1, d1) = traj[seg + 1];
            let h = t1 - t0;
            let s = hermite_root(y0[0], y0[1], y1[0], y1[1], h, q);
            let y = hermite_all(&y0, &d0, &y1, &d1, h, s);
            let o = self.evaluate(q, y[1], y[2]);
            samples.push(self.sample_of(t0 + s * h, q, y[1], y[2], &o));
        }
        let c = self.y[2];
        let geom = &self.model.geometry;
        let (rt, rb) = geom.reversal_angles(c, false);
        let (lt, lb) = geom.reversal_angles(c, true);
        let rates = samples.iter().map(|s| s.q1_rate);
        let (lo, hi) = rates.fold((f64::MAX, f64::MIN), |(a, b), r| (a.min(r), b.max(r)));
        let means = CycleMeans {
            offset_mm: c * 1e3,
            amplitude_right_deg: geom.amplitude_right(c).to_degrees(),
            amplitude_left_deg: geom.amplitude_right(-c).to_degrees(),
            reversal_right_deg: [rt.to_degrees(), rb.to_degrees()],
            reversal_left_deg: [lt.to_degrees(), lb.to_degrees()],
            lift_right_n: mean(0),
            lift_left_n: mean(1),
            thrust_right_n: mean(2),
            thrust_left_n: mean(3),
            roll_moment_nm: mean(4),
            pitch_moment_nm: mean(5),
            yaw_moment_nm: mean(6),
            crank_torque_peak_nm: samples.iter().map(|s| s.crank_torque).fold(f64::MIN, f64::max),
            crank_torque_mean_nm: mean(7),
            frequency_hz: cycles as f64 / span,
            current_mean_a: mean(8),
            power_w: mean(9),
            aero_power_w: mean(10),
            separated_fraction: mean(11),
            speed_ripple: (hi - lo) / (TAU * cycles as f64 / span),
        };
        (means, samples)
    }
}

fn hermite(p0: f64, m0: f64, p1: f64, m1: f64, h: f64, s: f64) -> f64 {
    let s2 = s * s;
    let s3 = s2 * s;
    (2.0 * s3 - 3.0 * s2 + 1.0) * p0
        + (s3 - 2.0 * s2 + s) * h * m0
        + (-2.0 * s3 + 3.0 * s2) * p1
        + (s3 - s2) * h * m1
}

/// Fraction s ∈ [0, 1] of a step where the Hermite cubic of q1 reaches `target`.
fn hermite_root(q0: f64, w0: f64, q1: f64, w1: f64, h: f64, target: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if hermite(q0, w0, q1, w1, h, mid) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

fn hermite_all(
    y0: &[f64; NS],
    d0: &[f64; NS],
    y1: &[f64; NS],
    d1: &[f64; NS],
    h: f64,
    s: f64,
) -> [f64; NS] {
    let mut y = [0.0; NS];
    for i in 0..NS {
        y[i] = hermite(y0[i], d0[i], y1[i], d1[i], h, s);
    }
    y
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_study_is_the_seed_papers_figure7() {
        let s = TetheredStudy::default();
        assert_eq!(s.offsets_mm, [5.0, 0.0, -5.0]); // columns c+5, c0, c-5 of Fig. 7
        assert_eq!((s.speed, s.theta_a_deg, s.drive), (5.0, 4.0, TetheredDrive::Frequency(4.0)));
    }

    #[test]
    fn a_study_is_checked_before_anything_runs() {
        let p = Params::paper();
        let bad = |f: fn(&mut TetheredStudy)| {
            let mut s = TetheredStudy::default();
            f(&mut s);
            s.validate(&p).unwrap_err().to_string()
        };
        assert!(bad(|s| s.offsets_mm = vec![0.0, 50.0]).contains("offset 50 mm is out of range"));
        assert!(bad(|s| s.offsets_mm.clear()).contains("at least one"));
        assert!(bad(|s| s.cycles = 0).contains("cycles"));
        assert!(bad(|s| s.settle = f64::NAN).contains("settle"));
        assert!(bad(|s| s.drive = TetheredDrive::Throttle(1.5)).contains("throttle"));
        assert!(TetheredStudy::default().validate(&p).is_ok());
    }
}
