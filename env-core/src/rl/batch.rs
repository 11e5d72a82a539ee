//! `BatchEnv`: N environments stepped together across a fixed pool of threads (or, with one
//! thread, inline on the calling thread).
//!
//! * Each environment is an independent [`Env`] with its own random stream; the batch only
//!   partitions the work, so env i's results are bit-identical to a single `Env` with the same
//!   seed and actions, whatever N, the thread count or the split.
//! * `reset(seed = s)` seeds env i with `s + i`; per-env seeds can be given explicitly; a mask
//!   resets only some envs.
//! * Autoreset ([`AutoresetMode`]): `SameStep` (stable-baselines3 style: a finished env is reset
//!   within the same step, its final observation and final info are kept aside), `NextStep`
//!   (Gymnasium's default: the step after the end resets the env and ignores its action,
//!   returning reward 0), or `Disabled`.
//! * Output goes into caller-provided flat row-major buffers ([`BatchOut`], borrowed from an
//!   owned [`BatchBuffers`] or from any other storage); nothing is allocated per step.
//!   Actions are validated for every env before any env moves, so a bad action changes no
//!   state.
//! * With `threads == 1` there is no pool: reset and step run on the calling thread (a pool
//!   hand-off costs two cross-thread wake-ups per call, tens of µs, which dominates at small N).
//!   The per-env work is the same function on both paths, so results do not depend on it.
//! * `threads == 0` chooses the count ([`auto_threads`]): one thread per ≈ 0.2 ms of stepping
//!   (32 free-flight or 128 tethered envs), at most one per core, since a thread with less work
//!   than that costs more in hand-offs than it saves.

use rayon::prelude::*;

use crate::rl::env::{Env, EnvConfig, EnvError, ResetOptions, StepOutcome, ACTION_DIM};
use crate::rl::task::{TaskKind, MAX_METRICS, MAX_TERMS};

/// Envs one pool thread needs before it pays for its hand-offs: about 0.2 ms of stepping per
/// call. Measured on this project's 2-core machine (heading task, native vector env, quiet):
/// two threads are 0.61× one at 16 envs, 1.00× at 48, 1.13× at 64, 1.55× at 256; tethered
/// (≈ 4× cheaper per env) 0.94× at 64, 1.00× at 128, 1.40× at 512.
pub fn envs_per_thread(task: TaskKind) -> usize {
    if task.is_free_flight() {
        32
    } else {
        128
    }
}

/// The thread count `threads == 0` resolves to for `n` envs of `task`: `n /`
/// [`envs_per_thread`], at least 1 and at most the number of cores.
pub fn auto_threads(task: TaskKind, n: usize) -> usize {
    let cores = std::thread::available_parallelism().map(|c| c.get()).unwrap_or(1);
    (n / envs_per_thread(task)).clamp(1, cores)
}

/// What happens to an environment whose episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AutoresetMode {
    /// Reset in the same step; the final observation and info are reported separately.
    SameStep,
    /// Reset on the next step (that step's action is ignored; reward 0, no flags).
    NextStep,
    /// Never reset automatically; stepping a finished env is an error.
    Disabled,
}

/// Flat output buffers for one batch step (row-major, env-major). Lengths: `n` for the per-env
/// vectors, `n · obs_dim` for observations, `n · MAX_TERMS` / `n · MAX_METRICS` for terms and
/// metrics.
pub struct BatchOut<'a> {
    /// Observations after the step (after an autoreset: the reset observation).
    pub obs: &'a mut [f32],
    /// Rewards.
    pub rewards: &'a mut [f64],
    /// Terminated flags.
    pub terminated: &'a mut [bool],
    /// Truncated flags.
    pub truncated: &'a mut [bool],
    /// Divergence flags.
    pub diverged: &'a mut [bool],
    /// Episode ended at this step (terminated or truncated).
    pub done: &'a mut [bool],
    /// Success flag of a finished episode.
    pub is_success: &'a mut [bool],
    /// Last observation of a finished episode, in every mode (rows of envs that did not
    /// finish are untouched).
    pub final_obs: &'a mut [f32],
    /// Reward terms.
    pub terms: &'a mut [f64],
    /// Metrics of a finished episode.
    pub metrics: &'a mut [f64],
    /// The env was reset at the start of this step (`NextStep` only).
    pub was_reset: &'a mut [bool],
}

/// Names of the per-env flags of a step, in the order of [`BatchBuffers::flags`] (and of the
/// shm layout's flag columns).
pub const FLAG_NAMES: [&str; 6] =
    ["terminated", "truncated", "diverged", "done", "is_success", "was_reset"];

impl<'a> BatchOut<'a> {
    /// Output rows over the given buffers, with the flags in the order of [`FLAG_NAMES`].
    pub fn new(
        obs: &'a mut [f32],
        final_obs: &'a mut [f32],
        rewards: &'a mut [f64],
        terms: &'a mut [f64],
        metrics: &'a mut [f64],
        flags: &'a mut [Vec<bool>; 6],
    ) -> Self {
        let [terminated, truncated, diverged, done, is_success, was_reset] = flags;
        Self {
            obs,
            rewards,
            terminated,
            truncated,
            diverged,
            done,
            is_success,
            final_obs,
            terms,
            metrics,
            was_reset,
        }
    }

    /// Zero row `k` of every field (observation width `d`): the row of an env whose step
    /// wrote no result.
    pub fn clear_row(&mut self, k: usize, d: usize) {
        self.obs[k * d..(k + 1) * d].fill(0.0);
        self.final_obs[k * d..(k + 1) * d].fill(0.0);
        self.rewards[k] = 0.0;
        self.terms[k * MAX_TERMS..(k + 1) * MAX_TERMS].fill(0.0);
        self.metrics[k * MAX_METRICS..(k + 1) * MAX_METRICS].fill(0.0);
        for flag in [
            &mut *self.terminated,
            &mut *self.truncated,
            &mut *self.diverged,
            &mut *self.done,
            &mut *self.is_success,
            &mut *self.was_reset,
        ] {
            flag[k] = false;
        }
    }
}

/// Owned output buffers of a batch of `n` envs (the storage a [`BatchOut`] borrows), sized as
/// [`BatchEnv::step`] expects. Allocated once; stepping into them allocates nothing.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchBuffers {
    /// Observations, `n · obs_dim`.
    pub obs: Vec<f32>,
    /// Final observations of finished episodes, `n · obs_dim`.
    pub final_obs: Vec<f32>,
    /// Rewards, `n`.
    pub rewards: Vec<f64>,
    /// Per-env flags, `n` each, in the order of [`FLAG_NAMES`].
    pub flags: [Vec<bool>; 6],
    /// Reward terms, `n · MAX_TERMS`.
    pub terms: Vec<f64>,
    /// Metrics, `n · MAX_METRICS`.
    pub metrics: Vec<f64>,
}

impl BatchBuffers {
    /// Zeroed buffers for `n` envs with observations of length `obs_dim`.
    pub fn new(n: usize, obs_dim: usize) -> Self {
        Self {
            obs: vec![0.0; n * obs_dim],
            final_obs: vec![0.0; n * obs_dim],
            rewards: vec![0.0; n],
            flags: std::array::from_fn(|_| vec![false; n]),
            terms: vec![0.0; n * MAX_TERMS],
            metrics: vec![0.0; n * MAX_METRICS],
        }
    }

    /// The `done` flags (episode ended at this step).
    pub fn done(&self) -> &[bool] {
        &self.flags[3]
    }

    /// The step output borrowing these buffers.
    pub fn out(&mut self) -> BatchOut<'_> {
        BatchOut::new(
            &mut self.obs,
            &mut self.final_obs,
            &mut self.rewards,
            &mut self.terms,
            &mut self.metrics,
            &mut self.flags,
        )
    }
}

pub(crate) struct Slot {
    pub(crate) env: Env,
    /// Episode over; waiting for a (next-step or manual) reset.
    pub(crate) pending_reset: bool,
}

/// One env's share of a step: its slot, its action and its rows of every [`BatchOut`] buffer,
/// nested as [`step_rows!`] zips them (slot, action, obs, final_obs, terms, metrics, reward,
/// terminated, truncated, diverged, done, is_success, was_reset).
#[rustfmt::skip]
pub(crate) type StepRow<'a> = ((((((((((((
    &'a mut Slot, &'a [f32]), &'a mut [f32]), &'a mut [f32]), &'a mut [f64]), &'a mut [f64]),
    &'a mut f64), &'a mut bool), &'a mut bool), &'a mut bool), &'a mut bool), &'a mut bool),
    &'a mut bool);

/// Zip the slots, the actions and every output buffer into per-env [`StepRow`]s, with either
/// the sequential slice iterators (`iter_mut, chunks, chunks_mut`) or rayon's parallel ones
/// (`par_iter_mut, par_chunks, par_chunks_mut`): one definition for both drivers.
macro_rules! step_rows {
    ($slots:expr, $actions:expr, $out:expr, $d:expr,
     $iter_mut:ident, $chunks:ident, $chunks_mut:ident) => {
        $slots
            .$iter_mut()
            .zip($actions.$chunks(ACTION_DIM))
            .zip($out.obs.$chunks_mut($d))
            .zip($out.final_obs.$chunks_mut($d))
            .zip($out.terms.$chunks_mut(MAX_TERMS))
            .zip($out.metrics.$chunks_mut(MAX_METRICS))
            .zip($out.rewards.$iter_mut())
            .zip($out.terminated.$iter_mut())
            .zip($out.truncated.$iter_mut())
            .zip($out.diverged.$iter_mut())
            .zip($out.done.$iter_mut())
            .zip($out.is_success.$iter_mut())
            .zip($out.was_reset.$iter_mut())
    };
}
pub(crate) use step_rows;

/// Step one env (or reset it, if a `NextStep` reset is pending) and fill its output rows.
pub(crate) fn step_row(
    mode: AutoresetMode,
    opts: &ResetOptions,
    row: StepRow<'_>,
) -> Result<(), EnvError> {
    let ((((((((((((slot, a), o), fo), te), me), r), tm), tr), dv), dn), su), wr) = row;
    *wr = false;
    if slot.pending_reset {
        // NextStep: this step resets and ignores the action
        slot.env.reset(None, opts, o)?;
        slot.pending_reset = false;
        *wr = true;
        *r = 0.0;
        (*tm, *tr, *dv, *dn, *su) = (false, false, false, false, false);
        te.fill(0.0);
        return Ok(());
    }
    let s: StepOutcome = slot.env.step(a, o)?;
    *r = s.reward;
    *tm = s.terminated;
    *tr = s.truncated;
    *dv = s.diverged;
    *dn = s.done();
    *su = s.is_success;
    te.copy_from_slice(&s.terms);
    if s.done() {
        me.copy_from_slice(&s.metrics);
        // the episode's last observation, in every mode (the shm protocol's `final_obs`)
        fo.copy_from_slice(o);
        match mode {
            AutoresetMode::SameStep => {
                slot.env.reset(None, opts, o)?;
            }
            AutoresetMode::NextStep | AutoresetMode::Disabled => {
                slot.pending_reset = true;
            }
        }
    }
    Ok(())
}

/// N environments and a thread pool.
pub struct BatchEnv {
    slots: Vec<Slot>,
    /// None with one thread: everything runs inline on the calling thread.
    pool: Option<rayon::ThreadPool>,
    threads: usize,
    obs_dim: usize,
    mode: AutoresetMode,
    initialized: bool,
}

impl std::fmt::Debug for BatchEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BatchEnv")
            .field("n", &self.slots.len())
            .field("threads", &self.threads)
            .field("mode", &self.mode)
            .finish()
    }
}

impl BatchEnv {
    /// One env per configuration (all of the same task), stepped on `threads` threads
    /// (0 = [`auto_threads`]).
    pub fn new(
        configs: Vec<EnvConfig>,
        threads: usize,
        mode: AutoresetMode,
    ) -> Result<Self, EnvError> {
        if configs.is_empty() {
            return Err(EnvError::Config(crate::error::ConfigError::Invalid {
                field: "num_envs".into(),
                message: "a batch needs at least one environment".into(),
            }));
        }
        let task = configs[0].task;
        if let Some(c) = configs.iter().find(|c| c.task != task) {
            return Err(EnvError::Config(crate::error::ConfigError::Invalid {
                field: "task".into(),
                message: format!(
                    "all envs of a batch must run the same task ({:?} vs {:?})",
                    c.task, task
                ),
            }));
        }
        let threads = if threads == 0 { auto_threads(task, configs.len()) } else { threads };
        let pool = if threads == 1 {
            None
        } else {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .thread_name(|i| format!("aifm-batch-{i}"))
                .build()
                .map_err(|e| {
                    EnvError::Config(crate::error::ConfigError::Invalid {
                        field: "num_threads".into(),
                        message: e.to_string(),
                    })
                })?;
            Some(pool)
        };
        // building envs runs the trim: do it in parallel too; identical configs share one
        let first = Env::new(configs[0].clone())?;
        let build = |(i, c): (usize, EnvConfig)| {
            if i > 0 && c == *first.config() {
                Ok(first.clone())
            } else {
                Env::new(c)
            }
        };
        let mut envs: Vec<Result<Env, EnvError>> = Vec::with_capacity(configs.len());
        match &pool {
            None => envs.extend(configs.into_iter().enumerate().map(build)),
            Some(pool) => pool.install(|| {
                configs.into_par_iter().enumerate().map(build).collect_into_vec(&mut envs)
            }),
        }
        let mut slots = Vec::with_capacity(envs.len());
        for e in envs {
            slots.push(Slot { env: e?, pending_reset: true });
        }
        let obs_dim = slots[0].env.obs_dim();
        Ok(Self { slots, pool, threads, obs_dim, mode, initialized: false })
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// The envs, for the asynchronous batch ([`crate::rl::async_batch`]), which builds its
    /// envs as this batch does.
    pub(crate) fn into_slots(self) -> Vec<Slot> {
        self.slots
    }

    /// Always false (a batch has at least one env).
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// Observation length of each env.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Threads stepping the batch (1: inline on the calling thread, no pool).
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// Autoreset mode.
    pub fn mode(&self) -> AutoresetMode {
        self.mode
    }

    /// Env `i`.
    pub fn env(&self, i: usize) -> &Env {
        &self.slots[i].env
    }

    /// Reset the envs selected by `mask` (all if None). `seeds[i]` seeds env i (None continues
    /// its stream); `seeds` must have length N. Observations of reset envs go into `obs`
    /// (N · obs_dim); other rows are untouched.
    pub fn reset(
        &mut self,
        seeds: &[Option<u64>],
        mask: Option<&[bool]>,
        obs: &mut [f32],
    ) -> Result<(), EnvError> {
        self.reset_with(seeds, mask, None, obs)
    }

    /// [`BatchEnv::reset`] with per-env [`ResetOptions`] (`options[i]` for env i; None: the
    /// defaults for every env). Options apply to this reset only, not to later autoresets.
    pub fn reset_with(
        &mut self,
        seeds: &[Option<u64>],
        mask: Option<&[bool]>,
        options: Option<&[ResetOptions]>,
        obs: &mut [f32],
    ) -> Result<(), EnvError> {
        let n = self.slots.len();
        if let Some(o) = options {
            if o.len() != n {
                return Err(EnvError::Action(format!(
                    "options has {} entries, expected {n}",
                    o.len()
                )));
            }
        }
        let d = self.obs_dim;
        if seeds.len() != n {
            return Err(EnvError::Action(format!(
                "seeds has {} entries, expected {n}",
                seeds.len()
            )));
        }
        if let Some(m) = mask {
            if m.len() != n {
                return Err(EnvError::Action(format!(
                    "mask has {} entries, expected {n}",
                    m.len()
                )));
            }
        }
        if obs.len() != n * d {
            return Err(EnvError::Buffer { got: obs.len(), expected: n * d });
        }
        if mask.is_some() && !self.initialized {
            return Err(EnvError::NeedsReset("the first reset() of a batch must reset every env"));
        }
        let default = ResetOptions::default();
        let reset_row = |(i, (slot, o)): (usize, (&mut Slot, &mut [f32]))| {
            if mask.is_some_and(|m| !m[i]) {
                return Ok::<(), EnvError>(());
            }
            slot.env.reset(seeds[i], options.map_or(&default, |v| &v[i]), o)?;
            slot.pending_reset = false;
            Ok(())
        };
        match &self.pool {
            None => {
                self.slots.iter_mut().zip(obs.chunks_mut(d)).enumerate().try_for_each(reset_row)
            }
            Some(pool) => pool.install(|| {
                self.slots
                    .par_iter_mut()
                    .zip(obs.par_chunks_mut(d))
                    .enumerate()
                    .try_for_each(reset_row)
            }),
        }?;
        self.initialized = true;
        Ok(())
    }

    /// Check a batch of actions (N · 2) without touching any env.
    pub fn validate_actions(&self, actions: &[f32]) -> Result<(), EnvError> {
        let n = self.slots.len();
        if actions.len() != n * ACTION_DIM {
            return Err(EnvError::Action(format!(
                "actions have {} values, expected {n} × {ACTION_DIM} = {}",
                actions.len(),
                n * ACTION_DIM
            )));
        }
        if let Some(k) = actions.iter().position(|a| !a.is_finite()) {
            return Err(EnvError::Action(format!(
                "action of env {} (entry {}) = {} is not finite",
                k / ACTION_DIM,
                k % ACTION_DIM,
                actions[k]
            )));
        }
        if self.mode == AutoresetMode::Disabled {
            if let Some(i) = self.slots.iter().position(|s| s.pending_reset) {
                return Err(EnvError::NeedsReset(if i == 0 {
                    "env 0 needs a reset (autoreset is disabled or reset() was never called)"
                } else {
                    "an env of the batch needs a reset (autoreset is disabled or reset() was never called)"
                }));
            }
        }
        Ok(())
    }

    /// One step of every env. Validates everything first: on error no env has moved.
    pub fn step(&mut self, actions: &[f32], out: &mut BatchOut<'_>) -> Result<(), EnvError> {
        self.validate_actions(actions)?;
        let n = self.slots.len();
        let d = self.obs_dim;
        let lens = [
            (out.obs.len(), n * d),
            (out.final_obs.len(), n * d),
            (out.rewards.len(), n),
            (out.terminated.len(), n),
            (out.truncated.len(), n),
            (out.diverged.len(), n),
            (out.done.len(), n),
            (out.is_success.len(), n),
            (out.was_reset.len(), n),
            (out.terms.len(), n * MAX_TERMS),
            (out.metrics.len(), n * MAX_METRICS),
        ];
        if let Some(&(got, expected)) = lens.iter().find(|(g, e)| g != e) {
            return Err(EnvError::Buffer { got, expected });
        }
        if !self.initialized {
            return Err(EnvError::NeedsReset("reset() the batch before stepping it"));
        }
        let (mode, opts) = (self.mode, ResetOptions::default());
        let step = |row: StepRow<'_>| step_row(mode, &opts, row);
        match &self.pool {
            None => step_rows!(self.slots, actions, out, d, iter_mut, chunks, chunks_mut)
                .try_for_each(step),
            Some(pool) => pool.install(|| {
                step_rows!(self.slots, actions, out, d, par_iter_mut, par_chunks, par_chunks_mut)
                    .try_for_each(step)
            }),
        }
    }
}
