//! Trim: the periodic orbit of steady, level, straight flapping flight.
//!
//! A flapping vehicle has no equilibrium, only a periodic orbit (docs/model.md §10 and docs/flight_modes.md
//! §1c). The trim finds it with a one-flap-cycle return map on the Poincaré section q1 = 90°
//! (mod 360°) of the full flapping 6-DOF model, at c = 0 with no wind:
//!
//! * unknowns: the longitudinal state on the section `z = (u_b, w_b, q, θ, q̇1, ε)` (body
//!   velocity, pitch rate, pitch, crank rate, tail downwash), the throttle and, for a target
//!   airspeed, the fixed tail incidence i_t (the vehicle has no elevator, so i_t sets the trim
//!   speed);
//! * equations: periodicity `P(z) = z`, zero altitude change over the cycle and a cycle-mean
//!   horizontal speed equal to the target (or, with the incidence fixed, throttle alone with
//!   the speed left free);
//! * damped Newton iteration with a forward-difference Jacobian; the section crossing is
//!   located by cubic Hermite interpolation so the map is smooth in its arguments.
//!
//! The result is the trimmed state for the model's own integrator and step, so the untouched
//! vehicle repeats it to within the residual. Units SI; frames as in [`crate::model::vehicle`].

use nalgebra::{DMatrix, DVector, Vector3};
use serde::Serialize;
use thiserror::Error;

use crate::model::body::BodyState;
use crate::model::params::Params;
use crate::model::vehicle::{Controls, Vehicle, IC, IENERGY, IEPS, IQ1, IQ1D, NX};
use std::f64::consts::{FRAC_PI_2, TAU};

/// Why the trim failed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TrimError {
    /// Newton did not converge.
    #[error("trim did not converge at {airspeed} m/s (residual {residual:.3e} after {iterations} iterations); the airspeed may be outside the vehicle's envelope")]
    NoConvergence {
        /// Target airspeed [m/s].
        airspeed: f64,
        /// Final residual norm.
        residual: f64,
        /// Iterations used.
        iterations: usize,
    },
    /// The parameters or the vehicle are invalid.
    #[error("{0}")]
    Config(#[from] crate::error::ConfigError),
}

/// A trimmed flight condition.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trim {
    /// Throttle in [0, 1].
    pub throttle: f64,
    /// Tail incidence i_t [rad] (the parameter value, or the trimmed one).
    pub tail_incidence: f64,
    /// Cycle-mean horizontal speed [m/s].
    pub airspeed: f64,
    /// Flap frequency [Hz] (1 / period).
    pub frequency: f64,
    /// Cycle-mean pitch [rad] (= angle of attack in level flight).
    pub pitch_mean: f64,
    /// Pitch on the section q1 = 90° [rad].
    pub pitch_section: f64,
    /// Mean battery power [W].
    pub power: f64,
    /// Newton residual (max-norm of the scaled equations).
    pub residual: f64,
    /// State on the section (altitude 0, heading 0, at q1 = 90°).
    #[serde(skip)]
    pub state: [f64; NX],
}

/// One crank cycle flown from the section q1 = 90° back to it ([`one_cycle`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleResult {
    /// State at the next section crossing (Hermite-interpolated inside the last step).
    pub end: [f64; NX],
    /// Time to return to the section [s].
    pub period: f64,
    /// Cycle-mean pitch [rad].
    pub pitch_mean: f64,
    /// Mean battery power over the cycle [W].
    pub power: f64,
}

/// State on the section from the reduced longitudinal vector.
fn state_from(z: &[f64; 6]) -> [f64; NX] {
    let att = crate::model::body::attitude_from_euler(0.0, z[3], 0.0);
    let b = BodyState {
        pos_w: Vector3::zeros(),
        vel_w: att * Vector3::new(z[0], 0.0, z[1]),
        att,
        omega_b: Vector3::new(0.0, z[2], 0.0),
    };
    let mut x = [0.0; NX];
    x[..13].copy_from_slice(&b.to_array());
    x[IQ1] = FRAC_PI_2;
    x[IQ1D] = z[4];
    x[IEPS] = z[5];
    x
}

fn reduced(x: &[f64; NX]) -> [f64; 6] {
    let mut a = [0.0; 13];
    a.copy_from_slice(&x[..13]);
    let b = BodyState::from_array(&a);
    let v = b.vel_b();
    [v.x, v.z, b.omega_b.y, b.euler().1, x[IQ1D], x[IEPS]]
}

fn hermite(p0: f64, m0: f64, p1: f64, m1: f64, h: f64, s: f64) -> f64 {
    let (s2, s3) = (s * s, s * s * s);
    (2.0 * s3 - 3.0 * s2 + 1.0) * p0
        + (s3 - 2.0 * s2 + s) * h * m0
        + (-2.0 * s3 + 3.0 * s2) * p1
        + (s3 - s2) * h * m1
}

/// Fly one crank cycle from the section back to it (no wind, controls held, RK4 steps of
/// `dt`); the crossing of q1 = 90° + 360° is located by cubic Hermite interpolation, so the
/// result is smooth in `x0`. `x0[IQ1]` must be 90° (the section). `None` if the state turns
/// non-finite or the crank takes longer than 2 s.
pub fn one_cycle(v: &Vehicle, x0: &[f64; NX], u: &Controls, dt: f64) -> Option<CycleResult> {
    let zero = Vector3::zeros();
    let mut x = *x0;
    let (mut d0, _) = v.derivative(&x, u, &zero);
    let target = FRAC_PI_2 + TAU;
    let (mut t, mut pitch_int) = (0.0, 0.0);
    for _ in 0..((2.0 / dt) as usize) {
        let xa = x;
        v.step(&mut x, u, &zero, dt);
        let (d1, _) = v.derivative(&x, u, &zero);
        if !x.iter().all(|e| e.is_finite()) {
            return None;
        }
        let pa = reduced(&xa)[3];
        let pb = reduced(&x)[3];
        if x[IQ1] >= target {
            // the section is crossed inside this step (q1 wraps only beyond 4π)
            let (q0, q1) = (xa[IQ1], x[IQ1]);
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..50 {
                let mid = 0.5 * (lo + hi);
                if hermite(q0, d0[IQ1], q1, d1[IQ1], dt, mid) < target {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let s = 0.5 * (lo + hi);
            let mut end = [0.0; NX];
            for i in 0..NX {
                end[i] = hermite(xa[i], d0[i], x[i], d1[i], dt, s);
            }
            let period = t + s * dt;
            pitch_int += 0.5 * (pa + reduced(&end)[3]) * s * dt;
            return Some(CycleResult {
                end,
                period,
                pitch_mean: pitch_int / period,
                power: end[IENERGY] / period,
            });
        }
        pitch_int += 0.5 * (pa + pb) * dt;
        t += dt;
        d0 = d1;
    }
    None
}

/// Find the level-flight periodic orbit. With `airspeed = Some(V)` the tail incidence is a trim
/// unknown and the cycle-mean speed is V; with `None` the parameters' incidence is kept and
/// the speed is whatever it gives.
pub fn trim(p: &Params, airspeed: Option<f64>) -> Result<Trim, TrimError> {
    p.validate()?;
    let dt = p.numerics.dt;
    let adjust = airspeed.is_some();
    let v_target = airspeed.unwrap_or(5.0);
    if let Some(v) = airspeed {
        crate::error::check("airspeed", v, 2.0, 12.0)?;
    }
    // unknowns: z (6), throttle, [tail incidence]
    let n = if adjust { 8 } else { 7 };
    let a0 = 5.5f64.to_radians();
    let mut xk = vec![
        v_target * crate::math::portable::cos(a0),
        -v_target * crate::math::portable::sin(a0),
        0.0,
        a0,
        TAU * 4.8,
        0.025,
        0.634,
        p.tail.horizontal.incidence,
    ];
    xk.truncate(n);
    let scale = [1.0, 1.0, 1.0, 0.1, 10.0, 0.1, 0.1, 0.1];
    let residual = |xv: &[f64]| -> Option<(Vec<f64>, CycleResult)> {
        let mut q = p.clone();
        if adjust {
            q.tail.horizontal.incidence = xv[7];
        }
        let veh = Vehicle::new(&q).ok()?;
        let z = [xv[0], xv[1], xv[2], xv[3], xv[4], xv[5]];
        let x0 = state_from(&z);
        let u = Controls { throttle: xv[6].clamp(0.0, 1.0), offset_cmd: 0.0 };
        let r = one_cycle(&veh, &x0, &u, dt)?;
        let z1 = reduced(&r.end);
        let mut f: Vec<f64> = (0..6).map(|i| (z1[i] - z[i]) / scale[i]).collect();
        f.push(r.end[2] / 0.01); // altitude change, scaled by 1 cm
        if adjust {
            f.push((r.end[0] / r.period - v_target) / 0.1);
        }
        Some((f, r))
    };
    let norm = |f: &[f64]| f.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let (mut f, mut cyc) = residual(&xk).ok_or(TrimError::NoConvergence {
        airspeed: v_target,
        residual: f64::INFINITY,
        iterations: 0,
    })?;
    let mut it = 0;
    while norm(&f) > 1e-7 && it < 40 {
        it += 1;
        let mut jac = DMatrix::<f64>::zeros(n, n);
        for j in 0..n {
            let h = 1e-6 * scale[j].max(1e-3);
            let mut xp = xk.clone();
            xp[j] += h;
            let (fp, _) = residual(&xp).ok_or(TrimError::NoConvergence {
                airspeed: v_target,
                residual: norm(&f),
                iterations: it,
            })?;
            for i in 0..n {
                jac[(i, j)] = (fp[i] - f[i]) / h;
            }
        }
        let rhs = DVector::from_iterator(n, f.iter().map(|v| -v));
        let Some(step) = jac.lu().solve(&rhs) else { break };
        // damped update: halve until the residual decreases
        let mut lambda = 1.0;
        let mut accepted = false;
        for _ in 0..12 {
            let trial: Vec<f64> = (0..n).map(|i| xk[i] + lambda * step[i]).collect();
            if let Some((ft, ct)) = residual(&trial) {
                if norm(&ft) < norm(&f) {
                    xk = trial;
                    f = ft;
                    cyc = ct;
                    accepted = true;
                    break;
                }
            }
            lambda *= 0.5;
        }
        if !accepted {
            break;
        }
    }
    let res = norm(&f);
    if res > 1e-5 {
        return Err(TrimError::NoConvergence { airspeed: v_target, residual: res, iterations: it });
    }
    let z = [xk[0], xk[1], xk[2], xk[3], xk[4], xk[5]];
    let mut state = state_from(&z);
    state[IC] = 0.0;
    Ok(Trim {
        throttle: xk[6],
        tail_incidence: if adjust { xk[7] } else { p.tail.horizontal.incidence },
        airspeed: cyc.end[0] / cyc.period,
        frequency: 1.0 / cyc.period,
        pitch_mean: cyc.pitch_mean,
        pitch_section: z[3],
        power: cyc.power,
        residual: res,
        state,
    })
}
