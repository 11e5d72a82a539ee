//! The reply to a step gathered over the shards ([`StepOut`]): rewards, flags, reward terms
//! and, when an episode ended, the final observations and metrics are copied out of the
//! shared-memory chunks; the observations stay in them until the caller copies them
//! ([`StepOut::obs`]) or takes the single chunk to view in place
//! ([`StepOut::into_single_sample`]).

use aifm_core::rl::batch::FLAG_NAMES;
use iceoryx2::sample::Sample;

use super::conn::Svc;
use super::ClientError;
use crate::protocol::{
    obs_flags, ObsHeader, ObsLayout, METRICS_STRIDE, TARGETS_STRIDE, TERMS_STRIDE,
};

/// One received observation chunk (held until dropped: the server cannot reuse it before).
pub type ObsSample = Sample<Svc, [u8], ObsHeader>;

/// The reply to one step over every shard (`n` envs, in env order).
pub struct StepOut {
    /// Envs.
    pub n: usize,
    /// Observation length.
    pub obs_dim: usize,
    /// Reward terms per env.
    pub n_terms: usize,
    /// Episode metrics per env.
    pub n_metrics: usize,
    /// Rewards, one per env.
    pub rewards: Vec<f64>,
    /// One `n`-vector per flag of [`FLAG_NAMES`], in that order.
    pub flags: Vec<Vec<bool>>,
    /// Reward terms, `n × n_terms`.
    pub terms: Vec<f64>,
    /// When some episode ended: final observations (`n × obs_dim`) and metrics
    /// (`n × n_metrics`).
    pub finals: Option<(Vec<f32>, Vec<f64>)>,
    sizes: Vec<usize>,
    samples: Vec<ObsSample>,
}

impl std::fmt::Debug for StepOut {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StepOut")
            .field("n", &self.n)
            .field("obs_dim", &self.obs_dim)
            .field("rewards", &self.rewards)
            .field("flags", &self.flags)
            .field("finals", &self.finals.is_some())
            .field("shards", &self.samples.len())
            .finish_non_exhaustive()
    }
}

fn cast<T: bytemuck::Pod>(b: &[u8]) -> Result<&[T], ClientError> {
    bytemuck::try_cast_slice::<u8, T>(b)
        .map_err(|e| ClientError::Shm(format!("misaligned payload: {e:?}")))
}

impl StepOut {
    /// Check the replies (`sizes`: envs per shard, `indices`: the shard indices, for messages)
    /// against the layout and gather them; the
    /// targets of the envs reset in this step are written into `targets`
    /// (`n × target_names.len()`) when some shard reset an env.
    pub(crate) fn gather(
        samples: Vec<ObsSample>,
        sizes: &[usize],
        indices: &[u32],
        target_names: &[String],
        targets: &mut [f64],
    ) -> Result<Self, ClientError> {
        let h0 = *samples[0].user_header();
        let d = h0.obs_dim as usize;
        let (nt, nm) = (h0.n_terms as usize, h0.n_metrics as usize);
        let mut any_done = false;
        for ((&sn, smp), index) in sizes.iter().zip(&samples).zip(indices) {
            let h = smp.user_header();
            let l = ObsLayout::new(sn, h.obs_dim as usize);
            if h.n_envs as usize != sn || h.obs_dim as usize != d || smp.payload().len() != l.total
            {
                return Err(ClientError::Shm(format!(
                    "shard {index}: reply of {} bytes for {} envs × {} obs does not match the layout",
                    smp.payload().len(),
                    h.n_envs,
                    h.obs_dim
                )));
            }
            any_done |= h.flags & obs_flags::ANY_DONE != 0;
        }
        // the targets of the envs reset in this step: only when some shard reset an env
        if samples.iter().any(|smp| smp.user_header().flags & obs_flags::TARGETS != 0) {
            let ntg = target_names.len();
            let mut rows = targets.chunks_exact_mut(ntg.max(1));
            for (&sn, smp) in sizes.iter().zip(&samples) {
                let l = ObsLayout::new(sn, d);
                let x: &[f64] =
                    cast(&smp.payload()[l.targets..l.targets + sn * TARGETS_STRIDE * 8])?;
                let valid = smp.user_header().flags & obs_flags::TARGETS != 0;
                for (src, dst) in x.chunks_exact(TARGETS_STRIDE).zip(rows.by_ref()) {
                    if valid {
                        dst.copy_from_slice(&src[..ntg]);
                    } else {
                        dst.fill(0.0);
                    }
                }
            }
        }
        let n: usize = sizes.iter().sum();
        let mut out = Self {
            n,
            obs_dim: d,
            n_terms: nt,
            n_metrics: nm,
            rewards: Vec::new(),
            flags: Vec::new(),
            terms: Vec::new(),
            finals: None,
            sizes: sizes.to_vec(),
            samples,
        };
        out.rewards = out.f64rows(|l| l.rewards, 1, 1)?;
        out.flags = (0..FLAG_NAMES.len()).map(|k| out.bools(k)).collect();
        out.terms = out.f64rows(|l| l.terms, TERMS_STRIDE, nt)?;
        if any_done {
            out.finals =
                Some((out.f32s(|l| l.final_obs)?, out.f64rows(|l| l.metrics, METRICS_STRIDE, nm)?));
        }
        Ok(out)
    }

    fn f32s(&self, off: fn(&ObsLayout) -> usize) -> Result<Vec<f32>, ClientError> {
        let d = self.obs_dim;
        let mut v = Vec::with_capacity(self.n * d);
        for (&sn, smp) in self.sizes.iter().zip(&self.samples) {
            let l = ObsLayout::new(sn, d);
            v.extend_from_slice(cast::<f32>(&smp.payload()[off(&l)..off(&l) + sn * d * 4])?);
        }
        Ok(v)
    }

    fn f64rows(
        &self,
        off: fn(&ObsLayout) -> usize,
        stride: usize,
        width: usize,
    ) -> Result<Vec<f64>, ClientError> {
        let mut v = Vec::with_capacity(self.n * width);
        for (&sn, smp) in self.sizes.iter().zip(&self.samples) {
            let l = ObsLayout::new(sn, self.obs_dim);
            let x = cast::<f64>(&smp.payload()[off(&l)..off(&l) + sn * stride * 8])?;
            for row in x.chunks_exact(stride) {
                v.extend_from_slice(&row[..width]);
            }
        }
        Ok(v)
    }

    fn bools(&self, k: usize) -> Vec<bool> {
        let mut v = Vec::with_capacity(self.n);
        for (&sn, smp) in self.sizes.iter().zip(&self.samples) {
            let l = ObsLayout::new(sn, self.obs_dim);
            let off = l.flag_offsets()[k];
            v.extend(smp.payload()[off..off + sn].iter().map(|&b| b != 0));
        }
        v
    }

    /// A copy of the observations, `n × obs_dim`.
    pub fn obs(&self) -> Result<Vec<f32>, ClientError> {
        self.f32s(|l| l.obs)
    }

    /// The one shard's chunk (its observation section first: `n × obs_dim` f32 at offset 0),
    /// or the reply back when it spans several shards.
    pub fn into_single_sample(mut self) -> Result<ObsSample, Box<Self>> {
        if self.samples.len() == 1 {
            Ok(self.samples.pop().expect("one sample"))
        } else {
            Err(Box::new(self))
        }
    }
}
