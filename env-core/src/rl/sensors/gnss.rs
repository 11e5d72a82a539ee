//! GNSS-like horizontal position fix (the waypoint task's position source).
//!
//! Model: fixes at `rate_hz` (a new fix every `round(control_rate / rate_hz)` control steps,
//! at least one), each the true horizontal CG position `latency_s` earlier plus an error
//! `e + σ_w·n` per axis (world x, y [m]), where `e` is a first-order Gauss-Markov wander
//! (`e ← a·e + σ_e·√(1 − a²)·n'`, `a = e^{−T/τ}` per fix, stationary σ_e, drawn from its
//! stationary distribution at reset) and `n, n'` are unit normals. Between fixes the last fix
//! is held (zero-order hold). The vertical channel is the barometric estimate
//! ([`super::baro`]), as in every GNSS-aided MAV autopilot: a single-frequency receiver's
//! vertical error is 1.5–2 × its horizontal one.
//!
//! Defaults and sources:
//! * rate 10 Hz: u-blox MAX-M10S datasheet (UBX-20035208), maximum navigation update rate
//!   10 Hz with four concurrent constellations (18 Hz with one); the NEO-M8N's is 10 Hz
//!   (UBX-15031086) — both within a 15 g MAV's mass budget (the MAX-M10S is 0.3 g);
//! * latency 0.12 s: the lag ArduPilot's EKF budgets for u-blox 7/M8 and later receivers
//!   (`AP_GPS_UBLOX::get_lag`: "based on flight logs the 7 and 8 series seem to produce about
//!   120ms lag"; 0.22 s for the u-blox 5/6 generation); u-blox's datasheets give no figure;
//! * error: the datasheets' absolute accuracy (MAX-M10S 1.5 m CEP, NEO-M8N 2.5 m CEP, 24 h
//!   static, open sky) is dominated by slowly varying common-mode errors (ionosphere,
//!   ephemeris) that cancel when the gates are surveyed with the same kind of receiver on the
//!   day; what remains over a 60 s flight is a slow wander and per-fix noise. Defaults σ_e =
//!   0.5 m, τ = 20 s, σ_w = 0.2 m per axis (assumptions within the CEP: a wander of a third
//!   of the 1.5 m CEP over a minute, the per-fix scatter of a receiver in a moving platform);
//!   the robust setting doubles both σ and takes ArduPilot's 0.22 s (the older generation's
//!   lag, and NEO-M8N-class error).
//!
//! Determinism: draws from the caller's stream, one normal pair per fix (wander and noise of
//! x) and one more (y), a fixed count per control step whether a fix is due or not — so
//! changing `rate_hz` does not shift the other draws. No allocation: the latency line is a
//! fixed ring of control steps.

use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::error::{check, ConfigError};
use crate::math::rng::standard_normal_pair;

/// Longest latency in control steps the ring holds.
pub const MAX_GNSS_LATENCY_STEPS: usize = 32;

/// GNSS-like sensor parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GnssParams {
    /// Fix rate [Hz].
    pub rate_hz: f64,
    /// Latency of a fix [s] (rounded to whole control steps).
    pub latency_s: f64,
    /// Stationary σ of the Gauss-Markov wander per horizontal axis [m].
    pub wander_m: f64,
    /// Correlation time of the wander [s].
    pub wander_tau_s: f64,
    /// Per-fix white noise σ per horizontal axis [m].
    pub noise_m: f64,
}

impl Default for GnssParams {
    fn default() -> Self {
        Self { rate_hz: 10.0, latency_s: 0.12, wander_m: 0.5, wander_tau_s: 20.0, noise_m: 0.2 }
    }
}

impl GnssParams {
    /// Check the values.
    pub fn validate(&self, control_rate_hz: f64) -> Result<(), ConfigError> {
        check("waypoints.gnss.rate_hz", self.rate_hz, 0.1, control_rate_hz)?;
        let max_latency = (MAX_GNSS_LATENCY_STEPS - 1) as f64 / control_rate_hz;
        check("waypoints.gnss.latency_s", self.latency_s, 0.0, max_latency)?;
        check("waypoints.gnss.wander_m", self.wander_m, 0.0, 100.0)?;
        check("waypoints.gnss.wander_tau_s", self.wander_tau_s, 0.01, 1e6)?;
        check("waypoints.gnss.noise_m", self.noise_m, 0.0, 100.0)?;
        Ok(())
    }
}

/// GNSS sensor state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gnss {
    /// True horizontal positions of the last control steps (ring).
    line: [[f64; 2]; MAX_GNSS_LATENCY_STEPS],
    head: usize,
    latency_steps: usize,
    fix_every: usize,
    steps: usize,
    wander: [f64; 2],
    a: f64,
    fix: [f64; 2],
}

impl Gnss {
    /// A sensor sampled every control step of `control_dt` [s].
    pub fn new(p: &GnssParams, control_dt: f64) -> Self {
        let latency_steps =
            ((p.latency_s / control_dt).round() as usize).min(MAX_GNSS_LATENCY_STEPS - 1);
        let fix_every = ((1.0 / (p.rate_hz * control_dt)).round() as usize).max(1);
        let a = crate::math::portable::exp(-(fix_every as f64 * control_dt) / p.wander_tau_s);
        Self {
            line: [[0.0; 2]; MAX_GNSS_LATENCY_STEPS],
            head: 0,
            latency_steps,
            fix_every,
            steps: 0,
            wander: [0.0; 2],
            a,
            fix: [0.0; 2],
        }
    }

    /// Start at the true horizontal position `xy` (2 normal pairs: the wander's stationary
    /// draw), with a first fix there.
    pub fn reset<R: RngCore + ?Sized>(&mut self, p: &GnssParams, xy: [f64; 2], rng: &mut R) {
        let (n0, n1) = standard_normal_pair(rng);
        let (w0, w1) = standard_normal_pair(rng);
        self.line = [xy; MAX_GNSS_LATENCY_STEPS];
        self.head = 0;
        self.steps = 0;
        self.wander = [p.wander_m * n0, p.wander_m * n1];
        self.fix =
            [xy[0] + self.wander[0] + p.noise_m * w0, xy[1] + self.wander[1] + p.noise_m * w1];
    }

    /// One control step with the true horizontal position `xy` now (2 normal pairs, always).
    pub fn step<R: RngCore + ?Sized>(&mut self, p: &GnssParams, xy: [f64; 2], rng: &mut R) {
        let (nx, wx) = standard_normal_pair(rng);
        let (ny, wy) = standard_normal_pair(rng);
        self.head = (self.head + 1) % MAX_GNSS_LATENCY_STEPS;
        self.line[self.head] = xy;
        self.steps += 1;
        if self.steps.is_multiple_of(self.fix_every) {
            let k =
                (self.head + MAX_GNSS_LATENCY_STEPS - self.latency_steps) % MAX_GNSS_LATENCY_STEPS;
            let old = self.line[k];
            let s = p.wander_m * (1.0 - self.a * self.a).max(0.0).sqrt();
            self.wander[0] = self.a * self.wander[0] + s * nx;
            self.wander[1] = self.a * self.wander[1] + s * ny;
            self.fix = [
                old[0] + self.wander[0] + p.noise_m * wx,
                old[1] + self.wander[1] + p.noise_m * wy,
            ];
        }
    }

    /// The latest fix: horizontal position, world x, y [m].
    pub fn fix(&self) -> [f64; 2] {
        self.fix
    }

    /// Latency in control steps.
    pub fn latency_steps(&self) -> usize {
        self.latency_steps
    }

    /// Control steps between fixes.
    pub fn fix_every(&self) -> usize {
        self.fix_every
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn a_noiseless_fix_is_the_position_latency_steps_ago_held_between_fixes() {
        let p = GnssParams { wander_m: 0.0, noise_m: 0.0, ..GnssParams::default() };
        let dt = 0.02;
        let mut g = Gnss::new(&p, dt);
        assert_eq!((g.latency_steps(), g.fix_every()), (6, 5));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        g.reset(&p, [0.0, 0.0], &mut rng);
        for k in 1..=40 {
            g.step(&p, [k as f64, -(k as f64)], &mut rng);
            // the fix of step 5m is the position of step 5m − 6 (the start before step 6)
            let last_fix = (k / 5) * 5;
            let expect = if last_fix < 6 { 0.0 } else { (last_fix - 6) as f64 };
            assert_eq!(g.fix(), [expect, -expect], "step {k}");
        }
    }

    #[test]
    fn the_wander_and_noise_have_their_configured_spread() {
        let p = GnssParams { wander_tau_s: 0.5, ..GnssParams::default() };
        let mut g = Gnss::new(&p, 0.02);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        g.reset(&p, [3.0, 4.0], &mut rng);
        let (mut n, mut ss) = (0.0, 0.0);
        for k in 0..200_000 {
            g.step(&p, [3.0, 4.0], &mut rng);
            if k % 5 == 4 {
                let e = g.fix()[0] - 3.0;
                ss += e * e;
                n += 1.0;
            }
        }
        let sigma = (ss / n).sqrt();
        let expect = (p.wander_m * p.wander_m + p.noise_m * p.noise_m).sqrt();
        assert!((sigma / expect - 1.0).abs() < 0.05, "{sigma} vs {expect}");
    }
}
