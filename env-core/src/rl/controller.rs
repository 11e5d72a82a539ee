//! Classical baseline controllers: the proof that each task is feasible with the vehicle's
//! control authority, and the baseline that learnt policies are compared with.
//!
//! Each controller maps an **observation** (the task's layout) to an **action**, so it can be
//! used wherever a policy is. Measurements are averaged over the last crank revolution (a comb
//! filter over the last `round(rate / f)` control steps, which removes the flap-rate ripple;
//! `docs/flight_modes.md`), as in the free-flight prototype's controllers, whose gains were
//! tuned there (`docs/model.md` §10):
//!
//! * lateral (free flight), bank loop: `φ_cmd = sat(−K_ψ·Δψ, φ_max)` with Δψ = ψ* − ψ (Cruise:
//!   φ_cmd = 0), `c = sat(K_φ·(φ_cmd − φ̄) − K_p·p̄, 5 mm)`, K_ψ = 1, φ_max = 30°,
//!   K_φ = −0.3 mm/°, K_p = 0.05 mm/(°/s);
//! * longitudinal: `u = u_trim + sat(K_z·Δz − K_vz·ż̄ + K_i·∫Δz + K_b·(1/cos φ̄ − 1), ±0.35)`
//!   with K_z = 0.20 /m (the prototype's 0.10 holds altitude in calm air but only 71 % of
//!   cruise episodes in light turbulence; 0.20 gives 94 %, ≥ 0.25 excites the phugoid), K_vz = −0.05 s/m (a slightly *negative* climb-rate damping: the usual
//!   sign destabilises the phugoid), K_i = 0.01 /(m s), K_b = 0.3;
//! * tethered: feed-forward plus PI from the frequency error to the throttle and from the
//!   yaw-moment error to the offset;
//! * altitude: the free-flight loops holding the start heading, with the schedule's climb
//!   rate fed forward to the throttle (`u += K_ff · ḣ*`);
//! * gust: the free-flight loops holding the start heading and altitude;
//! * waypoints: pure-pursuit guidance — the heading loop's target is the bearing to the next
//!   gate (its error `obs[20]` from the GNSS-like fix and the magnetometer heading), the
//!   altitude loop's the gate's altitude;
//! * recovery, a two-phase sequence: (1) roll wings level on the raw (unfiltered) estimate —
//!   the upset's rates are far above the flap ripple — `c = sat(K_φr·φ − K_pr·p, 5 mm)` (the signs of the bank loop: c > 0 rolls left),
//!   throttle `u_trim + sat(K_θ·(θ − θ_trim), ±0.35)`, until |φ| < 15° and |p| < 1 rad/s
//!   for 0.2 s; (2) the cruise loops holding the altitude reached then.
//!
//! The gains of the new tasks come from the grid search in `env-core/tests/tasks.rs`
//! (`baseline_gain_search`, run with `--ignored`; `docs/tasks.md` gives the table).

use crate::rl::task::TaskKind;

const RING: usize = 64;

/// Moving average over the last `n` samples of a few signals.
#[derive(Debug, Clone, PartialEq)]
struct Comb<const K: usize> {
    buf: [[f64; K]; RING],
    head: usize,
    len: usize,
}

impl<const K: usize> Comb<K> {
    fn new() -> Self {
        Self { buf: [[0.0; K]; RING], head: 0, len: 0 }
    }
    fn push(&mut self, v: [f64; K]) {
        self.buf[self.head] = v;
        self.head = (self.head + 1) % RING;
        self.len = (self.len + 1).min(RING);
    }
    fn mean(&self, n: usize) -> [f64; K] {
        let n = n.clamp(1, self.len.max(1));
        let mut m = [0.0; K];
        for k in 0..n {
            let v = &self.buf[(self.head + RING - 1 - k) % RING];
            for i in 0..K {
                m[i] += v[i];
            }
        }
        for x in &mut m {
            *x /= n as f64;
        }
        m
    }
}

/// Gains of the free-flight baseline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightGains {
    /// Heading → bank command [rad/rad].
    pub k_psi: f64,
    /// Bank limit [rad].
    pub phi_max: f64,
    /// Bank error → offset [mm/rad].
    pub k_phi: f64,
    /// Roll rate → offset [mm/(rad/s)].
    pub k_p: f64,
    /// Altitude error → throttle [1/m].
    pub k_z: f64,
    /// Climb rate → throttle [s/m] (enters with a minus sign).
    pub k_vz: f64,
    /// Integral of altitude error → throttle [1/(m s)].
    pub k_i: f64,
    /// Bank compensation (1/cos φ − 1) → throttle.
    pub k_bank: f64,
    /// Target climb rate → throttle, feed-forward [s/m] (altitude task).
    pub k_ff: f64,
    /// Recovery phase 1: bank → offset [mm/rad].
    pub k_phi_r: f64,
    /// Recovery phase 1: roll rate → offset [mm/(rad/s)] (enters with a minus sign).
    pub k_p_r: f64,
    /// Recovery phase 1: pitch error → throttle [1/rad].
    pub k_theta: f64,
}

impl Default for FlightGains {
    fn default() -> Self {
        let d = 180.0 / std::f64::consts::PI;
        Self {
            k_psi: 1.0,
            phi_max: 30f64.to_radians(),
            k_phi: -0.3 * d,
            k_p: 0.05 * d,
            k_z: 0.20,
            k_vz: -0.05,
            k_i: 0.01,
            k_bank: 0.3,
            k_ff: 0.3,
            k_phi_r: 0.3 * d,
            k_p_r: 0.1 * d,
            k_theta: 0.0,
        }
    }
}

impl FlightGains {
    /// The gains of `task`'s baseline (from `baseline_gain_search`, 20 seeds): the defaults,
    /// except Altitude (K_z = 0.10 /m with K_ff = 0.3 s/m: 4 of 20 seeds, 0.20 with 0.3: 1)
    /// Gust (K_z = 0.10 /m: the Cruise-tuned 0.20 loses more altitude through the gusts, 0
    /// of 20 seeds against 1), Recovery (K_θ = 0.5 /rad: 13 of 20 seeds against 8 at 0) and
    /// Waypoints (K_ψ = 2, φ_max = 20°, K_z = 0.10 /m: 17 of 20 seeds and no crash; the
    /// defaults 12 of 20 with 3 crashes).
    pub fn for_task(task: TaskKind) -> Self {
        let d = Self::default();
        match task {
            TaskKind::Altitude | TaskKind::Gust => Self { k_z: 0.10, ..d },
            TaskKind::Waypoints => Self { k_psi: 2.0, phi_max: 20f64.to_radians(), k_z: 0.10, ..d },
            TaskKind::Recovery => Self { k_theta: 0.5, ..d },
            _ => d,
        }
    }
}

/// The baseline controller of one task.
#[derive(Debug, Clone, PartialEq)]
pub struct Baseline {
    task: TaskKind,
    trim_throttle: f64,
    control_dt: f64,
    gains: FlightGains,
    comb: Comb<4>,
    z_int: f64,
    c_int: f64,
    u_int: f64,
    /// Recovery: control steps spent inside the phase-1 exit condition.
    level_steps: usize,
    /// Recovery: in phase 2, holding this altitude error.
    hold_dz: Option<f64>,
}

impl Baseline {
    /// A baseline for `task`, with the trim throttle (free flight) and the control step [s].
    pub fn new(task: TaskKind, trim_throttle: f64, control_dt: f64) -> Self {
        Self {
            task,
            trim_throttle,
            control_dt,
            gains: FlightGains::for_task(task),
            comb: Comb::new(),
            z_int: 0.0,
            c_int: 0.0,
            u_int: 0.0,
            level_steps: 0,
            hold_dz: None,
        }
    }

    /// Gains (free flight).
    pub fn gains_mut(&mut self) -> &mut FlightGains {
        &mut self.gains
    }

    /// Forget the filter and integrator state (call at every episode start).
    pub fn reset(&mut self) {
        *self =
            Self { gains: self.gains, ..Self::new(self.task, self.trim_throttle, self.control_dt) };
    }

    /// Action in [−1, 1]² for observation `obs` (the task's layout).
    pub fn act(&mut self, obs: &[f64]) -> [f64; 2] {
        match self.task {
            TaskKind::Tethered => self.tethered(obs),
            TaskKind::Cruise => self.flight(obs, None, 0.0),
            TaskKind::Heading | TaskKind::Gust => self.flight(obs, Some(obs[20]), 0.0),
            // obs[20]: the bearing error to the next gate (pure pursuit), obs[0] the altitude
            // error to the gate's altitude
            TaskKind::Waypoints => self.flight(obs, Some(obs[20]), 0.0),
            // obs[23]: the schedule's climb rate
            TaskKind::Altitude => self.flight(obs, Some(obs[20]), obs[23]),
            TaskKind::Recovery => self.recovery(obs),
        }
    }

    fn recovery(&mut self, o: &[f64]) -> [f64; 2] {
        if let Some(dz) = self.hold_dz {
            let mut h = [0.0; crate::rl::task::MAX_OBS];
            let n = o.len().min(h.len());
            h[..n].copy_from_slice(&o[..n]);
            h[0] -= dz;
            return self.flight(&h[..n], None, 0.0);
        }
        let g = self.gains;
        // obs: 0 altitude error, 3 roll, 5 roll rate, 20 pitch − trim pitch
        let (phi, p, dtheta) = (o[3], o[5], o[20]);
        let c_mm = (g.k_phi_r * phi - g.k_p_r * p).clamp(-5.0, 5.0);
        let thr = (self.trim_throttle + (g.k_theta * dtheta).clamp(-0.35, 0.35)).clamp(0.0, 1.0);
        if phi.abs() < 15f64.to_radians() && p.abs() < 1.0 {
            self.level_steps += 1;
        } else {
            self.level_steps = 0;
        }
        if self.level_steps as f64 * self.control_dt >= 0.2 - 1e-9 {
            self.hold_dz = Some(o[0]);
        }
        [c_mm / 5.0, 2.0 * thr - 1.0]
    }

    fn flight(&mut self, o: &[f64], heading_error: Option<f64>, climb: f64) -> [f64; 2] {
        let g = self.gains;
        // obs: 0 altitude error, 1 climb rate, 3 roll, 5 roll rate, 12 frequency
        self.comb.push([o[0], o[1], o[3], o[5]]);
        let n = ((1.0 / (self.control_dt * o[12].max(1.0))).round() as usize).max(1);
        let [dz, vz, phi, p] = self.comb.mean(n);
        let phi_cmd = match heading_error {
            Some(e) => -(g.k_psi * e).clamp(-g.phi_max, g.phi_max),
            None => 0.0,
        };
        let c_mm = (g.k_phi * (phi_cmd - phi) - g.k_p * p).clamp(-5.0, 5.0);
        let ez = -dz;
        self.z_int = (self.z_int + ez * self.control_dt).clamp(-2.0, 2.0);
        let du = g.k_z * ez - g.k_vz * vz
            + g.k_ff * climb
            + g.k_i * self.z_int
            + g.k_bank * (1.0 / crate::math::portable::cos(phi).max(0.2) - 1.0);
        let thr = (self.trim_throttle + du.clamp(-0.35, 0.35)).clamp(0.0, 1.0);
        [c_mm / 5.0, 2.0 * thr - 1.0]
    }

    fn tethered(&mut self, o: &[f64]) -> [f64; 2] {
        // obs: 0 f error [Hz], 1 yaw moment error [mN m], 4 target f, 5 target M [mN m]
        let (ef, em) = (-o[0], -o[1]);
        let dt = self.control_dt;
        // yaw moment ≈ 0.38 mN m per mm of offset; frequency ≈ 8 Hz per unit throttle
        self.c_int = (self.c_int + em / 0.38 * dt / 0.4).clamp(-5.0, 5.0);
        let c_mm = (o[5] / 0.38 * 0.5 + self.c_int).clamp(-5.0, 5.0);
        self.u_int = (self.u_int + ef / 8.0 * dt / 0.3).clamp(-0.5, 0.5);
        let thr = (0.54 + (o[4] - 4.0) / 8.0 + 0.3 * ef / 8.0 + self.u_int).clamp(0.0, 1.0);
        [c_mm / 5.0, 2.0 * thr - 1.0]
    }
}
