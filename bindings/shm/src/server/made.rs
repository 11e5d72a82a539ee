//! The built envs of a shard ([`Made`]): the `BatchEnv` of a MAKE's resolved configurations
//! and the observation payload assembled in place, without allocation per step.

use aifm_core::rl::batch::{AutoresetMode, BatchEnv, BatchOut};
use aifm_core::rl::env::{Env, EnvConfig, ResetOptions};
use aifm_core::rl::task::TaskKind;
use serde_json::Value;

use super::meta::meta_of;
use super::requests::{env_reply, Reply};
use crate::protocol::{
    obs_flags, ObsLayout, ResetLayout, METRICS_STRIDE, TARGETS_STRIDE, TERMS_STRIDE,
};

/// What a MAKE builds: the resolved configurations and the mode.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Spec {
    pub(crate) task: TaskKind,
    /// Shared overrides (the source of spaces/config/trim, like the in-process probe env).
    pub(crate) overrides: Value,
    /// Resolved shared configuration.
    pub(crate) base: EnvConfig,
    /// Per-env resolved configurations.
    pub(crate) configs: Vec<EnvConfig>,
    pub(crate) mode: AutoresetMode,
    pub(crate) threads: usize,
}

/// The built envs of a shard and their output buffers.
pub(crate) struct Made {
    pub(crate) spec: Spec,
    pub(crate) batch: BatchEnv,
    /// Metadata JSON (spaces etc.) of the shared configuration.
    pub(crate) meta: Value,
    pub(crate) n_terms: usize,
    pub(crate) n_metrics: usize,
    pub(crate) layout: ObsLayout,
    /// The observation payload, assembled in place (u64 for alignment); padding stays zero.
    pub(crate) stage: Vec<u64>,
    pub(crate) flags: [Vec<bool>; 6],
    /// Every env was reset at least once since MAKE.
    pub(crate) initialized: bool,
}

impl Made {
    pub(crate) fn build(spec: Spec) -> Result<Self, Reply> {
        let n = spec.configs.len();
        let batch =
            BatchEnv::new(spec.configs.clone(), spec.threads, spec.mode).map_err(env_reply)?;
        let probe_owned;
        let probe = if spec.configs.iter().all(|c| *c == spec.base) {
            batch.env(0)
        } else {
            probe_owned = Env::new(spec.base.clone()).map_err(env_reply)?;
            &probe_owned
        };
        let meta = meta_of(probe);
        let n_terms = probe.term_names().len();
        let n_metrics = probe.metric_names().len();
        let layout = ObsLayout::new(n, batch.obs_dim());
        let flags = std::array::from_fn(|_| vec![false; n]);
        Ok(Self {
            spec,
            batch,
            meta,
            n_terms,
            n_metrics,
            layout,
            stage: vec![0u64; layout.total / 8],
            flags,
            initialized: false,
        })
    }

    /// Write the targets section of `stage`: the targets of the envs where `reset` is true,
    /// zero elsewhere. No allocation.
    pub(crate) fn fill_targets(
        stage: &mut [u64],
        batch: &BatchEnv,
        l: &ObsLayout,
        reset: impl Fn(usize) -> bool,
    ) {
        let rows: &mut [f64] = bytemuck::cast_slice_mut(
            &mut stage[l.targets / 8..(l.targets + l.n * TARGETS_STRIDE * 8) / 8],
        );
        for (i, row) in rows.chunks_exact_mut(TARGETS_STRIDE).enumerate() {
            if reset(i) {
                for (x, (_, v, _)) in row.iter_mut().zip(batch.env(i).targets()) {
                    *x = v;
                }
            } else {
                row.fill(0.0);
            }
        }
    }

    /// Reset and return the RESET reply ([`ResetLayout`]): every env's observation, then the
    /// targets of the envs reset.
    pub(crate) fn reset(
        &mut self,
        seeds: &[Option<u64>],
        mask: Option<&[bool]>,
        options: Option<&[ResetOptions]>,
    ) -> Result<Vec<u8>, Reply> {
        let l = self.layout;
        let obs: &mut [f32] = bytemuck::cast_slice_mut(&mut self.stage[l.obs / 8..l.final_obs / 8]);
        self.batch
            .reset_with(seeds, mask, options, &mut obs[..l.n * l.obs_dim])
            .map_err(env_reply)?;
        self.initialized = true;
        Self::fill_targets(&mut self.stage, &self.batch, &l, |i| mask.is_none_or(|m| m[i]));
        let r = ResetLayout::new(l.n, l.obs_dim);
        let stage: &[u8] = bytemuck::cast_slice(&self.stage);
        let mut reply = vec![0u8; r.total];
        let obs_len = l.n * l.obs_dim * 4;
        reply[r.obs..r.obs + obs_len].copy_from_slice(&stage[l.obs..l.obs + obs_len]);
        let tgt_len = l.n * TARGETS_STRIDE * 8;
        reply[r.targets..r.targets + tgt_len]
            .copy_from_slice(&stage[l.targets..l.targets + tgt_len]);
        Ok(reply)
    }

    /// Step and assemble the payload in `stage`. Returns the [`obs_flags`] of the reply.
    pub(crate) fn step(&mut self, actions: &[f32]) -> Result<u32, Reply> {
        let l = self.layout;
        let (n, d) = (l.n, l.obs_dim);
        let (head, flags_part) = self.stage.split_at_mut(l.terminated / 8);
        let (obs, rest) = head.split_at_mut(l.final_obs / 8);
        let (final_obs, rest) = rest.split_at_mut((l.rewards - l.final_obs) / 8);
        let (rewards, rest) = rest.split_at_mut((l.terms - l.rewards) / 8);
        let (terms, rest) = rest.split_at_mut((l.metrics - l.terms) / 8);
        let (metrics, _targets) = rest.split_at_mut((l.targets - l.metrics) / 8);
        let obs: &mut [f32] = bytemuck::cast_slice_mut(obs);
        let final_obs: &mut [f32] = bytemuck::cast_slice_mut(final_obs);
        let rewards: &mut [f64] = bytemuck::cast_slice_mut(rewards);
        let terms: &mut [f64] = bytemuck::cast_slice_mut(terms);
        let metrics: &mut [f64] = bytemuck::cast_slice_mut(metrics);
        metrics.fill(0.0);
        let mut out = BatchOut::new(
            &mut obs[..n * d],
            &mut final_obs[..n * d],
            &mut rewards[..n],
            &mut terms[..n * TERMS_STRIDE],
            &mut metrics[..n * METRICS_STRIDE],
            &mut self.flags,
        );
        self.batch.step(actions, &mut out).map_err(env_reply)?;
        let bytes: &mut [u8] = bytemuck::cast_slice_mut(flags_part);
        for (off, f) in l.flag_offsets().iter().zip(&self.flags) {
            let start = off - l.terminated;
            for (b, &v) in bytes[start..start + n].iter_mut().zip(f) {
                *b = v as u8;
            }
        }
        let mut flags = 0;
        if self.flags[3].iter().any(|&x| x) {
            flags |= obs_flags::ANY_DONE;
        }
        // the envs reset within this step: next-step autoreset marks them was_reset, same-step
        // autoreset resets the envs that are done now
        let same_step = self.spec.mode == AutoresetMode::SameStep;
        let (done, was_reset) = (&self.flags[3], &self.flags[5]);
        let reset_now = |i: usize| was_reset[i] || (same_step && done[i]);
        if (0..n).any(reset_now) {
            flags |= obs_flags::TARGETS;
            Self::fill_targets(&mut self.stage, &self.batch, &l, reset_now);
        }
        Ok(flags)
    }
}
