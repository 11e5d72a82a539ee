//! Floquet analysis of the trimmed periodic orbit: the linear modes of the flapping vehicle.
//!
//! A flapping vehicle has no equilibrium, only a periodic orbit ([`crate::analysis::trim`]). Its exact
//! linear modes are the eigenvalues μ (Floquet multipliers) of the **monodromy matrix**, the
//! Jacobian of the one-flap-cycle return map on the Poincaré section q1 = 90°
//! (docs/model.md §10 and docs/flight_modes.md). The Floquet exponents λ = ln(μ)/T (T the flap period)
//! are the counterpart of the eigenvalues of an equilibrium: Re λ is the growth rate, Im λ the
//! frequency, but **only modulo ω_flap = 2π/T** (a mode near the flap frequency is aliased),
//! and a negative real multiplier (a "period-2" mode) gives Im λ = π/T.
//!
//! The return map acts on a reduced state of the full free-flight state ([`ReducedState`]):
//! body-axis velocity (u, v, w), body rates (p, q, r), roll and pitch (ZYX Euler angles, the
//! small-angle attitude components about the trim attitude), crank rate q̇1 and tail downwash
//! ε. Heading and altitude are neutral (the dynamics do not depend on them, μ = 1) and are left
//! out by default; [`FloquetOptions`] can add them as a check (they then show up as
//! [`ModeKind::Neutral`] exponents ≈ 0). Horizontal position, the gearbox offset (held at 0
//! with a zero command) and the battery energy are not states of the map.
//!
//! Procedure ([`analyse`]):
//! 1. start from a [`Trim`] (longitudinal periodic orbit at c = 0, no wind);
//! 2. optionally refine it to a fixed point of the full reduced map by Newton iteration: the
//!    trim solves the longitudinal states only, while the rotor/crank reaction torque about x
//!    is a small lateral asymmetry, so the true orbit has a tiny bank, sideslip and turn;
//! 3. central finite differences of the map give the monodromy matrix;
//! 4. its eigenvalues (nalgebra, real Schur form) give the exponents; eigenvectors by inverse
//!    iteration give each mode's state participation, from which [`ModeKind`] is assigned
//!    crudely (lateral/longitudinal split, then by magnitude and character).
//!
//! The map uses the same integrator, step (`params.numerics.dt`) and Hermite-interpolated
//! section crossing as the trim ([`crate::analysis::trim::one_cycle`]). Units: SI, exponents in 1/s.

use nalgebra::{Complex, DMatrix, DVector, Vector3};
use serde::Serialize;
use thiserror::Error;

use crate::analysis::trim::{one_cycle, trim, Trim, TrimError};
use crate::model::body::{attitude_from_euler, BodyState};
use crate::model::params::Params;
use crate::model::vehicle::{Controls, Vehicle, IENERGY, IEPS, IQ1, IQ1D, NX};
use std::f64::consts::{FRAC_PI_2, LN_2, PI, TAU};

/// One coordinate of the reduced state on the section.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ReducedState {
    /// Body-axis forward velocity u [m/s].
    U,
    /// Body-axis lateral velocity v [m/s] (left +).
    V,
    /// Body-axis vertical velocity w [m/s] (up +).
    W,
    /// Roll rate p [rad/s].
    P,
    /// Pitch rate q [rad/s] (FLU: > 0 nose down).
    Q,
    /// Yaw rate r [rad/s] (> 0 nose left).
    R,
    /// Roll φ [rad] (> 0 right wing down).
    Roll,
    /// Pitch θ [rad] (> 0 nose up).
    Pitch,
    /// Heading ψ [rad] (neutral; optional).
    Heading,
    /// Crank rate q̇1 [rad/s].
    CrankRate,
    /// Tail downwash ε [rad].
    Downwash,
    /// Altitude [m] (neutral; optional).
    Altitude,
    /// Crank angle q1 [rad]: only for time-based maps ([`lyapunov_exponents`]); on the
    /// section it is fixed at 90°.
    CrankAngle,
}

impl ReducedState {
    /// Short name.
    pub fn name(&self) -> &'static str {
        match self {
            Self::U => "u",
            Self::V => "v",
            Self::W => "w",
            Self::P => "p",
            Self::Q => "q",
            Self::R => "r",
            Self::Roll => "roll",
            Self::Pitch => "pitch",
            Self::Heading => "heading",
            Self::CrankRate => "crank_rate",
            Self::Downwash => "downwash",
            Self::Altitude => "altitude",
            Self::CrankAngle => "crank_angle",
        }
    }

    /// True for the lateral-directional coordinates (v, p, r, roll, heading).
    pub fn is_lateral(&self) -> bool {
        matches!(self, Self::V | Self::P | Self::R | Self::Roll | Self::Heading)
    }

    /// Finite-difference step and participation scale: a "typical" perturbation size, so that
    /// one unit of each scaled coordinate is comparable (1 m/s ≈ 1 rad/s ≈ 0.1 rad ≈ 10 rad/s of
    /// crank rate ≈ 0.01 rad of downwash ≈ 1 m).
    fn scale(&self) -> f64 {
        match self {
            Self::U | Self::V | Self::W | Self::P | Self::Q | Self::R | Self::Altitude => 1.0,
            Self::Roll | Self::Pitch | Self::Heading => 0.1,
            Self::CrankRate | Self::CrankAngle => 10.0,
            Self::Downwash => 0.01,
        }
    }
}

/// Multipliers below this are not resolved by the one-cycle finite-difference monodromy (its
/// entries are of order 1 and carry errors of about 1e-9 or more; non-normality amplifies
/// them): at the 4.7 Hz trim this is Re λ ≲ −33 1/s. The roll subsidence (≈ −179 1/s at dt
/// 1 ms, −171 at the free-flight default 20/3 ms; μ ≈ 3e-17) and the crank mode (≈ −88 1/s)
/// are such modes.
pub const UNRESOLVED_MULTIPLIER: f64 = 1e-3;

/// Settings of the analysis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloquetOptions {
    /// Add the heading to the reduced state (a neutral exponent ≈ 0 appears). Default false.
    pub include_heading: bool,
    /// Add the altitude to the reduced state (a neutral exponent ≈ 0 appears). Default false.
    pub include_altitude: bool,
    /// Refine the trim to a fixed point of the full reduced map (lateral states included)
    /// before linearising. Default true.
    pub refine_orbit: bool,
    /// Central-difference step relative to each coordinate's scale. Default 1e-5.
    pub relative_step: f64,
    /// Flap periods over which the Lyapunov exponents of the lateral and longitudinal blocks
    /// are averaged (after 2 periods of warm-up) to replace the real parts of the unresolved
    /// fast modes; 0 skips this. Default 10.
    pub lyapunov_periods: f64,
}

impl Default for FloquetOptions {
    fn default() -> Self {
        Self {
            include_heading: false,
            include_altitude: false,
            refine_orbit: true,
            relative_step: 1e-5,
            lyapunov_periods: 10.0,
        }
    }
}

/// Why the analysis failed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FloquetError {
    /// The trim failed.
    #[error(transparent)]
    Trim(#[from] TrimError),
    /// The parameters are invalid.
    #[error("{0}")]
    Config(#[from] crate::error::ConfigError),
    /// A return-map evaluation failed (non-finite state or stalled crank).
    #[error("the return map failed (non-finite state or stalled crank) at {0}")]
    MapFailed(&'static str),
}

/// Crude mode label.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModeKind {
    /// Fast real lateral mode dominated by p.
    RollSubsidence,
    /// Longitudinal oscillation in q, w, θ (its frequency is aliased modulo ω_flap).
    ShortPeriod,
    /// Real longitudinal mode in w, u, ε (heave / downwash lag).
    Heave,
    /// The motor-driven crank speed mode (q̇1), usually period-2 (μ < 0).
    Crank,
    /// Slow longitudinal oscillation in u, θ.
    Phugoid,
    /// Lateral oscillation in v, r, p.
    DutchRoll,
    /// Slow real lateral mode in φ, r (> 0: spiral divergence).
    Spiral,
    /// Exponent ≈ 0 of an included neutral coordinate (heading, altitude).
    Neutral,
    /// Anything the crude rules could not place.
    Other,
}

impl ModeKind {
    /// Human-readable name.
    pub fn name(&self) -> &'static str {
        match self {
            Self::RollSubsidence => "roll subsidence",
            Self::ShortPeriod => "short period",
            Self::Heave => "heave / downwash lag",
            Self::Crank => "crank",
            Self::Phugoid => "phugoid",
            Self::DutchRoll => "Dutch roll",
            Self::Spiral => "spiral",
            Self::Neutral => "neutral",
            Self::Other => "other",
        }
    }
}

/// One Floquet mode. Complex pairs are listed once, with Im λ ≥ 0.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Mode {
    /// Label.
    pub kind: ModeKind,
    /// Floquet exponent λ = ln(μ)/T [1/s] (principal logarithm: Im λ ∈ (−π/T, π/T]).
    #[serde(skip)]
    pub exponent: Complex<f64>,
    /// Floquet multiplier μ (per flap cycle).
    #[serde(skip)]
    pub multiplier: Complex<f64>,
    /// Re λ [1/s], for serialisation.
    pub re: f64,
    /// Im λ [1/s], for serialisation.
    pub im: f64,
    /// True if this row stands for a complex-conjugate pair λ, λ̄.
    pub pair: bool,
    /// False if |μ| is below [`UNRESOLVED_MULTIPLIER`]: the finite-difference monodromy cannot
    /// resolve the mode; `re` is then the Lyapunov exponent of its block (if computed) and
    /// `im`, `multiplier` and `participation` are unreliable.
    pub resolved: bool,
    /// Share of the scaled eigenvector in the lateral coordinates (0..1).
    pub lateral_fraction: f64,
    /// Scaled participation of each reduced coordinate (sums to 1), in the analysis' order.
    pub participation: Vec<f64>,
}

impl Mode {
    /// Time to half the amplitude [s] (stable modes), else `None`.
    pub fn time_to_half(&self) -> Option<f64> {
        (self.re < 0.0).then(|| LN_2 / -self.re)
    }

    /// Time to double the amplitude [s] (unstable modes), else `None`.
    pub fn time_to_double(&self) -> Option<f64> {
        (self.re > 0.0).then(|| LN_2 / self.re)
    }

    /// Period 2π/Im λ [s] of an oscillatory mode (aliased modulo the flap period), else `None`.
    pub fn period(&self) -> Option<f64> {
        (self.im > 1e-9).then(|| TAU / self.im)
    }

    /// Damping ratio −Re λ / |λ| (1 for a stable real mode, −1 for an unstable one).
    pub fn damping_ratio(&self) -> f64 {
        let m = crate::math::portable::hypot(self.re, self.im);
        if m > 0.0 {
            -self.re / m
        } else {
            0.0
        }
    }

    /// Indices of the `n` coordinates with the largest participation, largest first.
    pub fn dominant(&self, n: usize) -> Vec<usize> {
        let mut idx: Vec<usize> = (0..self.participation.len()).collect();
        idx.sort_by(|&a, &b| self.participation[b].total_cmp(&self.participation[a]));
        idx.truncate(n);
        idx
    }
}

/// The periodic orbit the modes belong to.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Orbit {
    /// Full state on the section (position x, y = 0, heading 0).
    #[serde(skip)]
    pub state: [f64; NX],
    /// Throttle.
    pub throttle: f64,
    /// Flap period T [s].
    pub period: f64,
    /// Cycle-mean climb rate [m/s].
    pub climb_rate: f64,
    /// Cycle-mean heading rate [rad/s] (> 0 turning left).
    pub turn_rate: f64,
    /// Bank on the section [rad].
    pub roll: f64,
    /// Sideslip-type lateral velocity on the section [m/s].
    pub v: f64,
    /// Max-norm of (map(z) − z) in scaled coordinates.
    pub residual: f64,
}

/// Result of [`floquet`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FloquetAnalysis {
    /// The reduced coordinates, in order.
    pub states: Vec<ReducedState>,
    /// The orbit.
    pub orbit: Orbit,
    /// Monodromy matrix in the (unscaled) reduced coordinates.
    #[serde(skip)]
    pub monodromy: DMatrix<f64>,
    /// Modes from the lateral and longitudinal blocks of the monodromy, sorted by label order
    /// (roll, short period, heave, crank, phugoid, Dutch roll, spiral, neutral, other) and
    /// then by Re λ.
    pub modes: Vec<Mode>,
    /// Eigenvalues of the whole monodromy as exponents (Im ≥ 0 of each pair only), sorted by
    /// Re λ: they agree with the block modes to within the (small) lateral–longitudinal
    /// coupling of the slightly asymmetric orbit, except for unresolved fast modes.
    #[serde(skip)]
    pub full_exponents: Vec<Complex<f64>>,
    /// Largest cross-coupling entry between the lateral and longitudinal blocks of the
    /// monodromy, in scaled coordinates (0 for an exactly symmetric orbit).
    pub coupling: f64,
    /// Lyapunov exponents of the lateral block (v, p, r, roll), largest first (empty if
    /// skipped).
    pub lyapunov_lateral: Vec<f64>,
    /// Lyapunov exponents of the longitudinal block (u, w, q, pitch, crank angle, crank rate,
    /// downwash), largest first; one ≈ 0 belongs to the crank angle along the flow.
    pub lyapunov_longitudinal: Vec<f64>,
}

impl FloquetAnalysis {
    /// The first mode with label `kind`.
    pub fn mode(&self, kind: ModeKind) -> Option<&Mode> {
        self.modes.iter().find(|m| m.kind == kind)
    }

    /// Largest Re λ over all modes except the neutral ones [1/s].
    pub fn max_growth_rate(&self) -> f64 {
        self.modes
            .iter()
            .filter(|m| m.kind != ModeKind::Neutral)
            .map(|m| m.re)
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// All exponents, each complex pair listed with both signs.
    pub fn exponents(&self) -> Vec<Complex<f64>> {
        let mut v = Vec::new();
        for m in &self.modes {
            v.push(m.exponent);
            if m.pair {
                v.push(m.exponent.conj());
            }
        }
        v
    }

    /// A Markdown table of the modes (label, λ, t½ or t2, period, ζ, dominant states).
    pub fn markdown_table(&self) -> String {
        let mut s = String::from(
            "| mode | λ [1/s] | μ per cycle | t½ / t×2 | period [s] | ζ | dominant states |\n|---|---|---|---|---|---|---|\n",
        );
        for m in &self.modes {
            let lam = if !m.resolved {
                format!("{:.1} (Lyapunov; unresolved by the monodromy)", m.re)
            } else if m.pair {
                format!("{:.3} ± {:.3}i", m.re, m.im)
            } else if m.im.abs() > 1e-9 {
                format!("{:.3} + {:.3}i (period-2)", m.re, m.im)
            } else {
                format!("{:.3}", m.re)
            };
            let t = match (m.time_to_half(), m.time_to_double()) {
                _ if m.kind == ModeKind::Neutral => "–".into(),
                (Some(h), _) => format!("t½ {}", fmt_time(h)),
                (_, Some(d)) => format!("**t×2 {}**", fmt_time(d)),
                _ => "–".into(),
            };
            let per =
                if m.pair { format!("{:.3}", m.period().unwrap_or(0.0)) } else { "–".into() };
            let dom: Vec<String> = m
                .dominant(3)
                .iter()
                .map(|&i| format!("{} {:.0}%", self.states[i].name(), 100.0 * m.participation[i]))
                .collect();
            let dom = if m.resolved { dom } else { vec!["(unreliable)".into()] };
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {:.2} | {} |\n",
                m.kind.name(),
                lam,
                if m.resolved {
                    format!("{:.4}", c_abs(m.multiplier))
                } else {
                    format!("< {UNRESOLVED_MULTIPLIER:.0e}")
                },
                t,
                per,
                m.damping_ratio(),
                dom.join(", ")
            ));
        }
        s
    }
}

fn fmt_time(t: f64) -> String {
    if t < 0.1 {
        format!("{:.0} ms", t * 1e3)
    } else {
        format!("{t:.2} s")
    }
}

/// The reduced coordinates for `opts`.
pub fn reduced_states(opts: &FloquetOptions) -> Vec<ReducedState> {
    use ReducedState::*;
    let mut s = vec![U, V, W, P, Q, R, Roll, Pitch];
    if opts.include_heading {
        s.push(Heading);
    }
    s.push(CrankRate);
    s.push(Downwash);
    if opts.include_altitude {
        s.push(Altitude);
    }
    s
}

/// Reduced coordinates of a full state.
pub fn reduce(x: &[f64; NX], states: &[ReducedState]) -> DVector<f64> {
    let mut a = [0.0; 13];
    a.copy_from_slice(&x[..13]);
    let b = BodyState::from_array(&a);
    let v = b.vel_b();
    let (roll, pitch, heading) = b.euler();
    DVector::from_iterator(
        states.len(),
        states.iter().map(|s| match s {
            ReducedState::U => v.x,
            ReducedState::V => v.y,
            ReducedState::W => v.z,
            ReducedState::P => b.omega_b.x,
            ReducedState::Q => b.omega_b.y,
            ReducedState::R => b.omega_b.z,
            ReducedState::Roll => roll,
            ReducedState::Pitch => pitch,
            ReducedState::Heading => heading,
            ReducedState::CrankRate => x[IQ1D],
            ReducedState::Downwash => x[IEPS],
            ReducedState::Altitude => x[2],
            ReducedState::CrankAngle => x[IQ1],
        }),
    )
}

/// Full state from reduced coordinates `z`; coordinates not in `states` are taken from `base`
/// (heading 0, altitude, crank angle and c of `base`, position x, y = 0, energy 0).
pub fn expand(base: &[f64; NX], z: &DVector<f64>, states: &[ReducedState]) -> [f64; NX] {
    let mut x = *base;
    let mut a = [0.0; 13];
    a.copy_from_slice(&base[..13]);
    let b0 = BodyState::from_array(&a);
    let v0 = b0.vel_b();
    let (r0, p0, _) = b0.euler();
    let mut v = v0;
    let mut w = b0.omega_b;
    let (mut roll, mut pitch, mut heading) = (r0, p0, 0.0);
    let mut alt = base[2];
    for (s, &val) in states.iter().zip(z.iter()) {
        match s {
            ReducedState::U => v.x = val,
            ReducedState::V => v.y = val,
            ReducedState::W => v.z = val,
            ReducedState::P => w.x = val,
            ReducedState::Q => w.y = val,
            ReducedState::R => w.z = val,
            ReducedState::Roll => roll = val,
            ReducedState::Pitch => pitch = val,
            ReducedState::Heading => heading = val,
            ReducedState::CrankRate => x[IQ1D] = val,
            ReducedState::Downwash => x[IEPS] = val,
            ReducedState::Altitude => alt = val,
            ReducedState::CrankAngle => x[IQ1] = val,
        }
    }
    let att = attitude_from_euler(roll, pitch, heading);
    let b = BodyState { pos_w: Vector3::new(0.0, 0.0, alt), vel_w: att * v, att, omega_b: w };
    x[..13].copy_from_slice(&b.to_array());
    x[IENERGY] = 0.0;
    x
}

struct MapEval {
    z1: DVector<f64>,
    end: [f64; NX],
    period: f64,
}

fn map(
    v: &Vehicle,
    base: &[f64; NX],
    z: &DVector<f64>,
    states: &[ReducedState],
    u: &Controls,
    dt: f64,
) -> Option<MapEval> {
    let mut x0 = expand(base, z, states);
    x0[IQ1] = FRAC_PI_2;
    let r = one_cycle(v, &x0, u, dt)?;
    Some(MapEval { z1: reduce(&r.end, states), end: r.end, period: r.period })
}

/// Monodromy of the return map at `z` by central differences (columns in unscaled units).
fn monodromy(
    v: &Vehicle,
    base: &[f64; NX],
    z: &DVector<f64>,
    states: &[ReducedState],
    u: &Controls,
    dt: f64,
    rel: f64,
) -> Option<DMatrix<f64>> {
    let n = states.len();
    let mut m = DMatrix::zeros(n, n);
    for j in 0..n {
        let h = rel * states[j].scale();
        let mut zp = z.clone();
        zp[j] += h;
        let mut zm = z.clone();
        zm[j] -= h;
        let fp = map(v, base, &zp, states, u, dt)?.z1;
        let fm = map(v, base, &zm, states, u, dt)?.z1;
        m.set_column(j, &((fp - fm) / (2.0 * h)));
    }
    Some(m)
}

/// Floquet analysis of the orbit through `trim` for the vehicle `p` (its tail incidence must be
/// the one the trim used: set `p.tail.horizontal.incidence = trim.tail_incidence`).
pub fn floquet(
    p: &Params,
    trim: &Trim,
    opts: &FloquetOptions,
) -> Result<FloquetAnalysis, FloquetError> {
    let v = Vehicle::new(p)?;
    let dt = p.numerics.dt;
    let states = reduced_states(opts);
    let n = states.len();
    let u = Controls { throttle: trim.throttle, offset_cmd: 0.0 };
    let base = trim.state;
    let mut z = reduce(&base, &states);
    let scaled_res = |f: &DVector<f64>, z: &DVector<f64>| {
        (0..n)
            .filter(|&i| !matches!(states[i], ReducedState::Heading | ReducedState::Altitude))
            .map(|i| ((f[i] - z[i]) / states[i].scale()).abs())
            .fold(0.0f64, f64::max)
    };
    let mut ev = map(&v, &base, &z, &states, &u, dt).ok_or(FloquetError::MapFailed("trim"))?;
    if opts.refine_orbit {
        // Newton on the non-neutral coordinates; neutral ones are held at their values
        let active: Vec<usize> = (0..n)
            .filter(|&i| !matches!(states[i], ReducedState::Heading | ReducedState::Altitude))
            .collect();
        for _ in 0..8 {
            if scaled_res(&ev.z1, &z) < 1e-12 {
                break;
            }
            let m = monodromy(&v, &base, &z, &states, &u, dt, opts.relative_step)
                .ok_or(FloquetError::MapFailed("orbit refinement"))?;
            let k = active.len();
            let mut a = DMatrix::zeros(k, k);
            let mut rhs = DVector::zeros(k);
            for (ii, &i) in active.iter().enumerate() {
                for (jj, &j) in active.iter().enumerate() {
                    a[(ii, jj)] = m[(i, j)] - if i == j { 1.0 } else { 0.0 };
                }
                rhs[ii] = -(ev.z1[i] - z[i]);
            }
            let Some(step) = a.lu().solve(&rhs) else { break };
            let mut zt = z.clone();
            for (ii, &i) in active.iter().enumerate() {
                zt[i] += step[ii];
            }
            let et = map(&v, &base, &zt, &states, &u, dt)
                .ok_or(FloquetError::MapFailed("orbit refinement"))?;
            if scaled_res(&et.z1, &zt) >= scaled_res(&ev.z1, &z) {
                break;
            }
            z = zt;
            ev = et;
        }
    }
    let orbit_state = expand(&base, &z, &states);
    let x0 = reduce(&orbit_state, &reduced_states(&FloquetOptions::default()));
    let mut a = [0.0; 13];
    a.copy_from_slice(&ev.end[..13]);
    let heading_end = BodyState::from_array(&a).euler().2;
    let orbit = Orbit {
        state: orbit_state,
        throttle: trim.throttle,
        period: ev.period,
        climb_rate: (ev.end[2] - orbit_state[2]) / ev.period,
        turn_rate: heading_end / ev.period,
        roll: x0[6],
        v: x0[1],
        residual: scaled_res(&ev.z1, &z),
    };
    let m = monodromy(&v, &base, &z, &states, &u, dt, opts.relative_step)
        .ok_or(FloquetError::MapFailed("monodromy"))?;
    let lat_idx: Vec<usize> = (0..n).filter(|&i| states[i].is_lateral()).collect();
    let lon_idx: Vec<usize> = (0..n).filter(|&i| !states[i].is_lateral()).collect();
    let mut coupling = 0.0f64;
    for &i in &lat_idx {
        for &j in &lon_idx {
            coupling = coupling
                .max((m[(i, j)] * states[j].scale() / states[i].scale()).abs())
                .max((m[(j, i)] * states[i].scale() / states[j].scale()).abs());
        }
    }
    let mut lat = block_modes(&m, &states, &lat_idx, true, ev.period);
    let mut lon = block_modes(&m, &states, &lon_idx, false, ev.period);
    let (mut ly_lat, mut ly_lon) = (Vec::new(), Vec::new());
    if opts.lyapunov_periods > 0.0 {
        use ReducedState::*;
        let (w, np) = (2.0, opts.lyapunov_periods);
        ly_lat =
            lyapunov_exponents(p, &orbit_state, trim.throttle, &[V, P, R, Roll], ev.period, w, np)?;
        ly_lon = lyapunov_exponents(
            p,
            &orbit_state,
            trim.throttle,
            &[U, W, Q, Pitch, CrankAngle, CrankRate, Downwash],
            ev.period,
            w,
            np,
        )?;
        for (modes, ly) in [(&mut lat, &ly_lat), (&mut lon, &ly_lon)] {
            // the k unresolved modes take the k most negative exponents, in order
            let mut un: Vec<usize> = (0..modes.len()).filter(|&k| !modes[k].resolved).collect();
            un.sort_by(|&a, &b| modes[a].re.total_cmp(&modes[b].re));
            for (r, &k) in un.iter().enumerate() {
                if let Some(&l) = ly.iter().rev().nth(r) {
                    modes[k].re = l;
                    modes[k].exponent = Complex::new(l, modes[k].im);
                }
            }
        }
    }
    let mut modes: Vec<Mode> = lat.into_iter().chain(lon).collect();
    modes.sort_by(|a, b| label_order(a.kind).cmp(&label_order(b.kind)).then(a.re.total_cmp(&b.re)));
    let mut full: Vec<Complex<f64>> = m
        .complex_eigenvalues()
        .iter()
        .filter(|mu| mu.im >= 0.0)
        .map(|mu| c_ln(*mu) / ev.period)
        .collect();
    full.sort_by(|a, b| a.re.total_cmp(&b.re));
    Ok(FloquetAnalysis {
        states,
        orbit,
        monodromy: m,
        modes,
        full_exponents: full,
        coupling,
        lyapunov_lateral: ly_lat,
        lyapunov_longitudinal: ly_lon,
    })
}

/// Trim `p` at `airspeed` (tail incidence trimmed), then run [`floquet`]. Returns the trimmed
/// parameters (incidence set), the trim and the analysis.
pub fn analyse(
    p: &Params,
    airspeed: f64,
    opts: &FloquetOptions,
) -> Result<(Params, Trim, FloquetAnalysis), FloquetError> {
    let tr = trim(p, Some(airspeed))?;
    let mut q = p.clone();
    q.tail.horizontal.incidence = tr.tail_incidence;
    let fa = floquet(&q, &tr, opts)?;
    Ok((q, tr, fa))
}

/// The exponents of `p` at its `airspeed` trim with crude labels (default options).
pub fn exponents(p: &Params, airspeed: f64) -> Result<Vec<Mode>, FloquetError> {
    Ok(analyse(p, airspeed, &FloquetOptions::default())?.2.modes)
}

/// Lyapunov exponents [1/s] of the simulator's own time-step map (RK4 step of
/// `params.numerics.dt`, controls held) along the trajectory from `x0`, restricted to the
/// coordinates `states` (those left out are carried along but not perturbed), by the discrete
/// QR method: the step Jacobian (central differences) is applied to an orthonormal frame that
/// is re-orthonormalised every step; after `warmup_periods` flap periods the logarithms of the
/// diagonal of R are averaged over the whole number of steps closest to `periods` periods.
///
/// On a periodic orbit these are the real parts of the Floquet exponents (a complex pair twice;
/// a coordinate along the flow such as [`ReducedState::CrankAngle`] adds a zero). Unlike the
/// eigenvalues of the one-cycle monodromy, whose resolution ends near |μ| ≈ 1e-9
/// (Re λ ≈ −100 1/s at 4.7 Hz) because the FD matrix has entries of order 1, they resolve the
/// fast modes (roll subsidence, crank) too. Sorted from the largest down.
///
/// Only the most negative exponents converge quickly (the frame aligns at the rate of their gap
/// to the rest); the slow ones carry an offset of about ln(projection)/t from the start-up and
/// split complex pairs unevenly, so use the monodromy eigenvalues for those.
pub fn lyapunov_exponents(
    p: &Params,
    x0: &[f64; NX],
    throttle: f64,
    states: &[ReducedState],
    period: f64,
    warmup_periods: f64,
    periods: f64,
) -> Result<Vec<f64>, FloquetError> {
    let v = Vehicle::new(p)?;
    let dt = p.numerics.dt;
    let u = Controls { throttle, offset_cmd: 0.0 };
    let wind = Vector3::zeros();
    let n = states.len();
    let mut x = *x0;
    let mut q = DMatrix::<f64>::identity(n, n);
    let mut sums = vec![0.0; n];
    let warm = (warmup_periods * period / dt).round() as usize;
    let meas = ((periods * period / dt).round() as usize).max(1);
    let rel = 1e-6;
    for k in 0..warm + meas {
        let z = reduce(&x, states);
        let mut jac = DMatrix::zeros(n, n);
        for j in 0..n {
            let h = rel * states[j].scale();
            let mut col = DVector::zeros(n);
            for (sgn, w) in [(1.0, 1.0), (-1.0, -1.0)] {
                let mut zz = z.clone();
                zz[j] += sgn * h;
                let mut xs = expand(&x, &zz, states);
                v.step(&mut xs, &u, &wind, dt);
                if !xs.iter().all(|e| e.is_finite()) {
                    return Err(FloquetError::MapFailed("lyapunov step"));
                }
                let mut zs = reduce(&xs, states);
                for i in 0..n {
                    if states[i] == ReducedState::CrankAngle {
                        // the step wraps q1 beyond 4π: unwrap against the start
                        zs[i] += TAU * ((z[i] - zs[i]) / TAU).round();
                    }
                }
                col += zs * w;
            }
            jac.set_column(j, &(col / (2.0 * h)));
        }
        let qr = (jac * &q).qr();
        let r = qr.r();
        q = qr.q();
        if k >= warm {
            for i in 0..n {
                sums[i] += crate::math::portable::ln(r[(i, i)].abs());
            }
        }
        v.step(&mut x, &u, &wind, dt);
        if !x.iter().all(|e| e.is_finite()) {
            return Err(FloquetError::MapFailed("lyapunov trajectory"));
        }
    }
    let t = meas as f64 * dt;
    let mut out: Vec<f64> = sums.iter().map(|s| s / t).collect();
    out.sort_by(|a, b| b.total_cmp(a));
    Ok(out)
}

/// |z| (portable: num-complex's `norm` calls the platform's `hypot`).
fn c_abs(z: Complex<f64>) -> f64 {
    crate::math::portable::hypot(z.re, z.im)
}

/// Principal logarithm ln|z| + i arg z (portable: num-complex's `ln` calls the platform libm).
fn c_ln(z: Complex<f64>) -> Complex<f64> {
    Complex::new(crate::math::portable::ln(c_abs(z)), crate::math::portable::atan2(z.im, z.re))
}

/// Eigenvector of `m` for the eigenvalue `mu` by inverse iteration (complex arithmetic).
fn eigenvector(m: &DMatrix<f64>, mu: Complex<f64>) -> DVector<Complex<f64>> {
    let n = m.nrows();
    let shift = mu + Complex::new(1e-9, 1e-9) * c_abs(mu).max(1e-3);
    let a = DMatrix::from_fn(n, n, |i, j| {
        Complex::new(m[(i, j)], 0.0) - if i == j { shift } else { Complex::new(0.0, 0.0) }
    });
    let lu = a.lu();
    let mut x = DVector::from_fn(n, |i, _| Complex::new(1.0 + 0.1 * i as f64, 0.05 * i as f64));
    for _ in 0..3 {
        match lu.solve(&x) {
            Some(y) => {
                let nrm = y.iter().map(|c| c.norm_sqr()).sum::<f64>().sqrt();
                if !(nrm.is_finite() && nrm > 0.0) {
                    break;
                }
                x = y / Complex::new(nrm, 0.0);
            }
            None => break,
        }
    }
    x
}

/// Eigen-decomposition of one block of the monodromy (rows and columns `idx`), as modes whose
/// participation vectors span all `states` (zero outside the block).
fn block_modes(
    m: &DMatrix<f64>,
    states: &[ReducedState],
    idx: &[usize],
    lateral: bool,
    period: f64,
) -> Vec<Mode> {
    let k = idx.len();
    if k == 0 {
        return Vec::new();
    }
    let sub = DMatrix::from_fn(k, k, |i, j| m[(idx[i], idx[j])]);
    let mus = sub.complex_eigenvalues();
    let mut out: Vec<Mode> = Vec::new();
    let mut used = vec![false; k];
    for i in 0..k {
        if used[i] {
            continue;
        }
        used[i] = true;
        let mu = mus[i];
        let is_pair = mu.im.abs() > 1e-12 * c_abs(mu).max(1e-12);
        if is_pair {
            let target = mu.conj();
            if let Some(j) = (0..k)
                .filter(|&j| !used[j])
                .min_by(|&a, &b| c_abs(mus[a] - target).total_cmp(&c_abs(mus[b] - target)))
            {
                used[j] = true;
            }
        }
        let mu = if is_pair && mu.im < 0.0 { mu.conj() } else { mu };
        let lam = c_ln(mu) / period;
        let e = eigenvector(&sub, mu);
        let mut part = vec![0.0; states.len()];
        for (ii, &gi) in idx.iter().enumerate() {
            let a = c_abs(e[ii]) / states[gi].scale();
            part[gi] = a * a;
        }
        let total: f64 = part.iter().sum::<f64>().max(1e-300);
        for x in &mut part {
            *x /= total;
        }
        out.push(Mode {
            kind: ModeKind::Other,
            exponent: lam,
            multiplier: mu,
            re: lam.re,
            im: lam.im,
            pair: is_pair,
            resolved: c_abs(mu) >= UNRESOLVED_MULTIPLIER,
            lateral_fraction: if lateral { 1.0 } else { 0.0 },
            participation: part,
        });
    }
    let p_index = states.iter().position(|s| *s == ReducedState::P).unwrap_or(0);
    label(&mut out, lateral, p_index);
    out
}

/// Sort key of the labels.
fn label_order(k: ModeKind) -> u8 {
    match k {
        ModeKind::RollSubsidence => 0,
        ModeKind::ShortPeriod => 1,
        ModeKind::Heave => 2,
        ModeKind::Crank => 3,
        ModeKind::Phugoid => 4,
        ModeKind::DutchRoll => 5,
        ModeKind::Spiral => 6,
        ModeKind::Neutral => 7,
        ModeKind::Other => 8,
    }
}

/// Crude labels inside one block. Neutral: |λ| < 1e-3. Lateral: complex pair → Dutch roll,
/// real with the largest roll-rate share → roll subsidence, slowest other real → spiral. Longitudinal: fastest real → crank,
/// slowest complex pair → phugoid, slowest remaining real → heave, everything else → short
/// period (which may appear as two real exponents when its frequency is locked to a multiple
/// of the flap frequency). "Real" includes period-2 modes (μ < 0, Im λ = π/T).
fn label(modes: &mut [Mode], lateral: bool, p_index: usize) {
    for m in modes.iter_mut() {
        if crate::math::portable::hypot(m.re, m.im) < 1e-3 {
            m.kind = ModeKind::Neutral;
        }
    }
    let free: Vec<usize> = (0..modes.len()).filter(|&k| modes[k].kind == ModeKind::Other).collect();
    let reals: Vec<usize> = free.iter().copied().filter(|&k| !modes[k].pair).collect();
    let pairs: Vec<usize> = free.iter().copied().filter(|&k| modes[k].pair).collect();
    let re: Vec<f64> = modes.iter().map(|m| m.re).collect();
    let mag: Vec<f64> = modes.iter().map(|m| crate::math::portable::hypot(m.re, m.im)).collect();
    let by_re = |a: &usize, b: &usize| re[*a].total_cmp(&re[*b]);
    let fastest_real = reals.iter().copied().min_by(by_re);
    if lateral {
        if let Some(k) = pairs.iter().copied().max_by(by_re) {
            modes[k].kind = ModeKind::DutchRoll;
        }
        // roll subsidence: the real mode with the largest roll-rate share
        let p_share: Vec<f64> = modes.iter().map(|m| m.participation[p_index]).collect();
        if let Some(k) = reals.iter().copied().max_by(|&a, &b| p_share[a].total_cmp(&p_share[b])) {
            modes[k].kind = ModeKind::RollSubsidence;
        }
        if let Some(k) =
            reals.iter().copied().filter(|&k| modes[k].kind == ModeKind::Other).max_by(by_re)
        {
            modes[k].kind = ModeKind::Spiral;
        }
    } else {
        if let Some(k) = fastest_real {
            modes[k].kind = ModeKind::Crank;
        }
        if let Some(k) = pairs.iter().copied().min_by(|&a, &b| mag[a].total_cmp(&mag[b])) {
            modes[k].kind = ModeKind::Phugoid;
        }
        if let Some(k) =
            reals.iter().copied().filter(|&k| modes[k].kind == ModeKind::Other).max_by(by_re)
        {
            modes[k].kind = ModeKind::Heave;
        }
        for &k in &free {
            if modes[k].kind == ModeKind::Other {
                modes[k].kind = ModeKind::ShortPeriod;
            }
        }
    }
}

/// ln 2 / |Re λ|: the time to half (Re < 0) or double (Re > 0) [s].
pub fn half_or_double_time(re: f64) -> f64 {
    LN_2 / re.abs()
}

/// The flap angular frequency ω_flap = 2π/T [rad/s]: Im λ is only defined modulo this.
pub fn flap_frequency(period: f64) -> f64 {
    TAU / period
}

/// Im λ of a period-2 mode (μ < 0): π/T [1/s].
pub fn period_two_frequency(period: f64) -> f64 {
    PI / period
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::vehicle::IC;

    #[test]
    fn reduce_and_expand_round_trip() {
        let mut p = Params::free_flight();
        p.numerics.dt = 0.005;
        let v = Vehicle::new(&p).unwrap();
        let base = v.level_state(5.0, 0.1, 30.0, 2.0);
        let opts =
            FloquetOptions { include_heading: true, include_altitude: true, ..Default::default() };
        let st = reduced_states(&opts);
        let mut z = reduce(&base, &st);
        for (i, s) in st.iter().enumerate() {
            z[i] += 0.01 * s.scale() * (i as f64 + 1.0) / 10.0;
        }
        let x = expand(&base, &z, &st);
        let z2 = reduce(&x, &st);
        let d = (&z - &z2).amax();
        assert!(d < 1e-12, "{d}");
        assert_eq!(x[IC], base[IC]);
    }

    #[test]
    fn block_modes_recover_known_exponents_and_labels() {
        use ReducedState::*;
        let states = reduced_states(&FloquetOptions::default());
        let n = states.len();
        let t = 0.2;
        let at = |s: ReducedState| states.iter().position(|x| *x == s).unwrap();
        let mut m = DMatrix::<f64>::zeros(n, n);
        let mut real = |s: ReducedState, lam: f64| {
            let i = at(s);
            m[(i, i)] = crate::math::portable::exp(lam * t);
        };
        real(P, -280.0);
        real(Roll, -0.4);
        real(CrankRate, -20.0);
        real(Downwash, -8.8);
        let mut pair = |a: ReducedState, b: ReducedState, re: f64, im: f64| {
            let (i, j) = (at(a), at(b));
            let (r, w) = (crate::math::portable::exp(re * t), im * t);
            m[(i, i)] = r * crate::math::portable::cos(w);
            m[(i, j)] = -r * crate::math::portable::sin(w);
            m[(j, i)] = r * crate::math::portable::sin(w);
            m[(j, j)] = r * crate::math::portable::cos(w);
        };
        pair(V, R, -5.0, 11.0);
        pair(U, Pitch, -0.26, 2.9);
        pair(W, Q, -23.0, 3.0);
        let lat: Vec<usize> = (0..n).filter(|&i| states[i].is_lateral()).collect();
        let lon: Vec<usize> = (0..n).filter(|&i| !states[i].is_lateral()).collect();
        let mut modes = block_modes(&m, &states, &lat, true, t);
        modes.extend(block_modes(&m, &states, &lon, false, t));
        let find = |k: ModeKind| modes.iter().find(|x| x.kind == k).unwrap();
        assert!((find(ModeKind::Spiral).re + 0.4).abs() < 1e-9);
        let dr = find(ModeKind::DutchRoll);
        assert!((dr.re + 5.0).abs() < 1e-9 && (dr.im - 11.0).abs() < 1e-9 && dr.pair);
        let ph = find(ModeKind::Phugoid);
        assert!((ph.re + 0.26).abs() < 1e-9 && (ph.im - 2.9).abs() < 1e-9);
        let sp = find(ModeKind::ShortPeriod);
        assert!((sp.re + 23.0).abs() < 1e-6 && (sp.im - 3.0).abs() < 1e-6);
        assert!((find(ModeKind::Heave).re + 8.8).abs() < 1e-9);
        assert!((find(ModeKind::Crank).re + 20.0).abs() < 1e-9);
        let roll = find(ModeKind::RollSubsidence);
        assert!(!roll.resolved, "μ = e^(−56) is below the resolution");
        assert!(find(ModeKind::Crank).resolved);
        assert!(sp.participation[at(W)] + sp.participation[at(Q)] > 0.999);
    }
}
