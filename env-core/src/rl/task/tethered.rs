//! `Tethered`: the paper's test bed as a control task.
//!
//! The body is held fixed with its flapping axis at θ_a = 4° in a 5 m/s airflow (the seed's
//! Table III conditions, `Params::paper()`), the crank driven by the motor. The agent tracks a
//! commanded **cycle-mean yaw moment** and **flapping frequency** that change at random times
//! (segments of 2–4 s, the last one at least 3 s long), using the gearbox offset (yaw moment,
//! about ±1.9e-3 N m at ±5 mm) and the throttle (frequency, about 2.5–7.5 Hz).
//!
//! Observation (12 entries): see [`OBS`]. Reward (each term bounded, sum in [0, 1]):
//! `0.45 · s_f/(s_f + |f̄ − f*|) + 0.45 · s_M/(s_M + |M̄ − M*|) + 0.1 · smoothness` with
//! s_f = 0.2 Hz, s_M = 2e-4 N m, where f̄ and M̄ are cycle means (τ = 0.2 s filter).
//! No termination except divergence; truncation at the time limit (default 10 s).
//! Success: over the last 2 s, mean |f̄ − f*| < 0.2 Hz and mean |M̄ − M*| < 3e-4 N m.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::{
    action_change, closeness, smoothness, Mean, ObsField, Running, Snapshot, TaskStep,
    FLAP_COS_OBS, FLAP_SIN_OBS, OFFSET_OBS, PREV_OFFSET_OBS, PREV_THROTTLE_OBS,
};
use crate::error::{check, ConfigError};

/// Settings of the tethered task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TetheredTaskConfig {
    /// Airflow speed [m/s].
    pub speed: f64,
    /// Flapping-axis pitch relative to the airflow [deg].
    pub theta_a_deg: f64,
    /// Largest |commanded yaw moment| [N m].
    pub yaw_moment_max: f64,
    /// Range of commanded frequencies [Hz].
    pub frequency_range: [f64; 2],
    /// Range of segment durations [s].
    pub segment_s: [f64; 2],
}

impl Default for TetheredTaskConfig {
    fn default() -> Self {
        Self {
            speed: 5.0,
            theta_a_deg: 4.0,
            yaw_moment_max: 1.5e-3,
            frequency_range: [3.5, 5.0],
            segment_s: [2.0, 4.0],
        }
    }
}

impl TetheredTaskConfig {
    /// Check the settings.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check("tethered.speed", self.speed, 0.0, 20.0)?;
        check("tethered.theta_a_deg", self.theta_a_deg, -30.0, 30.0)?;
        check("tethered.yaw_moment_max", self.yaw_moment_max, 0.0, 5e-3)?;
        check("tethered.frequency_range[0]", self.frequency_range[0], 1.0, 10.0)?;
        check(
            "tethered.frequency_range[1]",
            self.frequency_range[1],
            self.frequency_range[0],
            10.0,
        )?;
        check("tethered.segment_s[0]", self.segment_s[0], 0.1, 100.0)?;
        check("tethered.segment_s[1]", self.segment_s[1], self.segment_s[0], 100.0)?;
        Ok(())
    }
}

/// Observation layout.
pub const OBS: [ObsField; 12] = [
    ObsField {
        name: "frequency_error",
        unit: "Hz",
        low: -20.0,
        high: 20.0,
        sigma: 0.02,
        description: "cycle-mean frequency minus target",
    },
    ObsField {
        name: "yaw_moment_error",
        unit: "mN m",
        low: -20.0,
        high: 20.0,
        sigma: 0.02,
        description:
            "cycle-mean yaw moment minus target (about the hinge-line centre, + nose left)",
    },
    ObsField {
        name: "frequency",
        unit: "Hz",
        low: 0.0,
        high: 20.0,
        sigma: 0.02,
        description: "cycle-mean flapping frequency",
    },
    ObsField {
        name: "yaw_moment",
        unit: "mN m",
        low: -20.0,
        high: 20.0,
        sigma: 0.02,
        description: "cycle-mean yaw moment",
    },
    ObsField {
        name: "target_frequency",
        unit: "Hz",
        low: 0.0,
        high: 20.0,
        sigma: 0.0,
        description: "commanded frequency",
    },
    ObsField {
        name: "target_yaw_moment",
        unit: "mN m",
        low: -20.0,
        high: 20.0,
        sigma: 0.0,
        description: "commanded yaw moment",
    },
    OFFSET_OBS,
    FLAP_SIN_OBS,
    FLAP_COS_OBS,
    PREV_OFFSET_OBS,
    PREV_THROTTLE_OBS,
    ObsField {
        name: "current",
        unit: "A",
        low: -10.0,
        high: 10.0,
        sigma: 0.005,
        description: "motor current",
    },
];

/// Reward term names.
pub const TERMS: [&str; 3] = ["frequency", "yaw_moment", "smoothness"];
/// Metric names.
pub const METRICS: [&str; 9] = [
    "rmse_frequency_hz",
    "rmse_yaw_moment_nm",
    "final_frequency_error_hz",
    "final_yaw_moment_error_nm",
    "mean_abs_action_change",
    "energy_used_j",
    "final_state_of_charge",
    "final_battery_voltage_v",
    "episode_time_s",
];

const SEGMENTS: usize = 16;

/// Task state.
#[derive(Debug, Clone, PartialEq)]
pub struct TetheredTask {
    cfg: TetheredTaskConfig,
    starts: [f64; SEGMENTS],
    freq: [f64; SEGMENTS],
    moment: [f64; SEGMENTS],
    n_seg: usize,
    episode_s: f64,
    err_f: Running,
    err_m: Running,
    tail_f: Mean,
    tail_m: Mean,
    action_change: Mean,
}

impl TetheredTask {
    /// New task for episodes of `episode_s` seconds.
    pub fn new(cfg: TetheredTaskConfig, episode_s: f64) -> Self {
        Self {
            cfg,
            starts: [0.0; SEGMENTS],
            freq: [4.0; SEGMENTS],
            moment: [0.0; SEGMENTS],
            n_seg: 1,
            episode_s,
            err_f: Running::default(),
            err_m: Running::default(),
            tail_f: Mean::default(),
            tail_m: Mean::default(),
            action_change: Mean::default(),
        }
    }

    /// Settings.
    pub fn config(&self) -> &TetheredTaskConfig {
        &self.cfg
    }

    /// Draw the target schedule (2 + 2 draws per segment, `SEGMENTS` segments always drawn so
    /// the stream does not depend on the episode length).
    pub fn reset<R: Rng>(&mut self, rng: &mut R) {
        let c = &self.cfg;
        let mut t = 0.0;
        self.n_seg = 0;
        for i in 0..SEGMENTS {
            let d: f64 = rng.gen_range(0.0..1.0);
            let f: f64 = rng.gen_range(0.0..1.0);
            let m: f64 = rng.gen_range(-1.0..1.0);
            let _: f64 = rng.gen_range(0.0..1.0); // reserved
            self.freq[i] = c.frequency_range[0] + f * (c.frequency_range[1] - c.frequency_range[0]);
            self.moment[i] = m * c.yaw_moment_max;
            if t <= self.episode_s - 3.0 || i == 0 {
                self.starts[i] = t;
                self.n_seg = i + 1;
            }
            t += c.segment_s[0] + d * (c.segment_s[1] - c.segment_s[0]);
        }
        self.err_f = Running::default();
        self.err_m = Running::default();
        self.tail_f = Mean::default();
        self.tail_m = Mean::default();
        self.action_change = Mean::default();
    }

    /// Current targets (frequency [Hz], yaw moment [N m]) at time `t`.
    pub fn targets(&self, t: f64) -> (f64, f64) {
        let mut k = 0;
        while k + 1 < self.n_seg && self.starts[k + 1] <= t {
            k += 1;
        }
        (self.freq[k], self.moment[k])
    }

    /// Fill the observation.
    pub fn observe(&self, s: &Snapshot, prev: [f64; 2], out: &mut [f64]) {
        let (f_t, m_t) = self.targets(s.time);
        let (sq, cq) = crate::math::portable::sin_cos(s.crank_angle);
        let v = [
            s.mean.frequency - f_t,
            (s.mean.yaw_moment - m_t) * 1e3,
            s.mean.frequency,
            s.mean.yaw_moment * 1e3,
            f_t,
            m_t * 1e3,
            s.offset_fraction(),
            sq,
            cq,
            prev[0],
            prev[1],
            s.current,
        ];
        out[..v.len()].copy_from_slice(&v);
    }

    /// Reward terms and termination after a step.
    pub fn step(
        &mut self,
        s: &Snapshot,
        action: [f64; 2],
        prev: [f64; 2],
        terms: &mut [f64],
    ) -> TaskStep {
        let (f_t, m_t) = self.targets(s.time);
        let (ef, em) = (s.mean.frequency - f_t, s.mean.yaw_moment - m_t);
        terms[0] = 0.45 * closeness(ef, 0.2);
        terms[1] = 0.45 * closeness(em, 2e-4);
        terms[2] = 0.1 * smoothness(action, prev);
        self.err_f.push(ef);
        self.err_m.push(em);
        if s.time > self.episode_s - 2.0 - 1e-9 {
            self.tail_f.push(ef.abs());
            self.tail_m.push(em.abs());
        }
        self.action_change.push(action_change(action, prev));
        TaskStep { terminated: false }
    }

    /// Success and metrics at the episode end.
    pub fn finish(&self, s: &Snapshot, metrics: &mut [f64]) -> bool {
        let (f_t, m_t) = self.targets(s.time);
        let v = [
            self.err_f.rms(),
            self.err_m.rms(),
            s.mean.frequency - f_t,
            s.mean.yaw_moment - m_t,
            self.action_change.mean_or(f64::INFINITY),
            s.energy,
            s.state_of_charge,
            s.battery_voltage,
            s.time,
        ];
        metrics[..v.len()].copy_from_slice(&v);
        self.tail_f.mean_or(f64::INFINITY) < 0.2 && self.tail_m.mean_or(f64::INFINITY) < 3e-4
    }
}
