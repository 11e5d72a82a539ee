//! Dependency-free inference of an exported policy: the deterministic MLP actor written by
//! `aifm export RUN_DIR --format flat` (Python `aifm.export.flat`), run in plain Rust.
//!
//! **File** (safetensors: an 8-byte little-endian header length, a JSON header with each
//! tensor's dtype, shape and byte range, then the raw little-endian data; parsed with the
//! `safetensors` crate). Tensors, `k` = 0 .. `n_layers` − 1 from the input:
//! `weight.k` F32 `(out, in)` and `bias.k` F32 `(out)`; optional `obs_mean`, `obs_std` F64
//! `(obs_dim)`; `action_low`, `action_high` F32 `(act_dim)`. Metadata (strings): `format` =
//! [`FORMAT`], `n_layers`, `activation` (`tanh` | `relu`), `output` (`clip` | `tanh`),
//! `clip_obs`, and descriptive keys (`env_id`, `algo`, `obs_layout`, `aifm_version`, ...).
//!
//! **Model** (what stable-baselines3's `model.predict(vec_normalize.normalize_obs(obs),
//! deterministic=True)` computes):
//! 1. `z = clip((obs − mean) / std, ±clip_obs)` in f64 (`std = √(var + ε)`, as
//!    `VecNormalize`), rounded to f32: the network's input, bit for bit SB3's;
//! 2. `h = act(W h + b)` for every layer but the last, then the linear output `y = W h + b`,
//!    accumulated in f64 from the f32 weights (f64 inside);
//! 3. `clip`: `a = clip(y, low, high)` (PPO, A2C); `tanh`: `a = low + ½ (tanh y + 1)(high − low)`
//!    (SAC, TD3); rounded to f32.
//!
//! The f32 runtimes (torch, onnxruntime) round every product and sum to f32, so they differ
//! from this module by their own rounding, below 1e-6 on the actions
//! (`tests/policy.rs`). `tanh` is computed from [`crate::math::portable::exp`], so the actions
//! have the same bits on every platform. [`MlpPolicy::act`] does not allocate.

use std::collections::BTreeMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors};

use crate::math::portable as fastmath;

/// The `format` metadata of a flat policy file this module reads.
pub const FORMAT: &str = "aifm-policy-flat/1";

/// Why a policy file cannot be used, or an input cannot be acted on.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// The file cannot be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not a valid policy file; the message says what is wrong.
    #[error("not an aifm flat policy: {0}")]
    Format(String),
    /// An observation or action buffer of the wrong length, or a non-finite observation.
    #[error("{0}")]
    Input(String),
}

/// Hidden-layer activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    /// Hyperbolic tangent.
    Tanh,
    /// max(0, x).
    Relu,
}

/// How the last layer becomes an action.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// Clip to the action bounds (Gaussian mean: PPO, A2C).
    Clip,
    /// `tanh`, then rescale from [−1, 1] to the bounds (SAC, TD3).
    Tanh,
}

/// One dense layer: `y = W x + b`, `W` row-major `(n_out, n_in)`, widened to f64.
#[derive(Debug, Clone)]
struct Layer {
    n_in: usize,
    n_out: usize,
    w: Vec<f64>,
    b: Vec<f64>,
}

/// A deterministic MLP policy loaded from a flat policy file (see the module doc).
#[derive(Debug, Clone)]
pub struct MlpPolicy {
    layers: Vec<Layer>,
    activation: Activation,
    output: Output,
    norm: Option<(Vec<f64>, Vec<f64>)>,
    clip_obs: f64,
    low: Vec<f64>,
    high: Vec<f64>,
    metadata: BTreeMap<String, String>,
    // two scratch vectors of the widest layer: act() does not allocate
    scratch: [Vec<f64>; 2],
}

fn format_err(msg: impl Into<String>) -> PolicyError {
    PolicyError::Format(msg.into())
}

/// The values of an F32 or F64 tensor as f64, with its shape.
fn tensor(
    st: &SafeTensors<'_>,
    name: &str,
    dtype: Dtype,
) -> Result<(Vec<usize>, Vec<f64>), PolicyError> {
    let t = st.tensor(name).map_err(|e| format_err(format!("tensor {name}: {e}")))?;
    if t.dtype() != dtype {
        return Err(format_err(format!("tensor {name} is {:?}, expected {dtype:?}", t.dtype())));
    }
    let data = t.data();
    let values: Vec<f64> = match dtype {
        Dtype::F32 => data
            .chunks_exact(4)
            .map(|c| f64::from(f32::from_le_bytes([c[0], c[1], c[2], c[3]])))
            .collect(),
        Dtype::F64 => data
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect(),
        _ => unreachable!("only F32 and F64 tensors are read"),
    };
    if values.iter().any(|v| !v.is_finite()) {
        return Err(format_err(format!("tensor {name} holds a non-finite value")));
    }
    Ok((t.shape().to_vec(), values))
}

fn vector(
    st: &SafeTensors<'_>,
    name: &str,
    dtype: Dtype,
    len: usize,
) -> Result<Vec<f64>, PolicyError> {
    let (shape, v) = tensor(st, name, dtype)?;
    if shape != [len] {
        return Err(format_err(format!("tensor {name} has shape {shape:?}, expected [{len}]")));
    }
    Ok(v)
}

/// tanh from the portable exponential: `sign(x) (1 − 2 / (e^{2|x|} + 1))`, ±1 beyond |x| = 20
/// (where tanh differs from ±1 by < 1e-17). Absolute error below 3e-16.
fn tanh(x: f64) -> f64 {
    let a = x.abs();
    let t = if a > 20.0 { 1.0 } else { 1.0 - 2.0 / (fastmath::exp(2.0 * a) + 1.0) };
    t.copysign(x)
}

impl MlpPolicy {
    /// Read a flat policy file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, PolicyError> {
        let p = path.as_ref();
        let bytes = std::fs::read(p)
            .map_err(|source| PolicyError::Io { path: p.display().to_string(), source })?;
        Self::from_safetensors(&bytes)
    }

    /// Parse the bytes of a flat policy file (checks the format, every shape and that every
    /// number is finite).
    pub fn from_safetensors(bytes: &[u8]) -> Result<Self, PolicyError> {
        let (_, header) =
            SafeTensors::read_metadata(bytes).map_err(|e| format_err(e.to_string()))?;
        let metadata: BTreeMap<String, String> =
            header.metadata().clone().unwrap_or_default().into_iter().collect();
        let st = SafeTensors::deserialize(bytes).map_err(|e| format_err(e.to_string()))?;
        let meta = |k: &str| {
            metadata
                .get(k)
                .map(String::as_str)
                .ok_or_else(|| format_err(format!("no metadata {k:?}")))
        };
        if meta("format")? != FORMAT {
            return Err(format_err(format!("format {:?}, expected {FORMAT:?}", meta("format")?)));
        }
        let n_layers: usize =
            meta("n_layers")?.parse().map_err(|_| format_err("n_layers is not an integer"))?;
        if n_layers == 0 {
            return Err(format_err("n_layers is 0"));
        }
        let activation = match meta("activation")? {
            "tanh" => Activation::Tanh,
            "relu" => Activation::Relu,
            other => {
                return Err(format_err(format!("activation {other:?}: expected tanh or relu")))
            }
        };
        let output = match meta("output")? {
            "clip" => Output::Clip,
            "tanh" => Output::Tanh,
            other => return Err(format_err(format!("output {other:?}: expected clip or tanh"))),
        };
        let clip_obs: f64 = meta("clip_obs")?
            .parse()
            .ok()
            .filter(|c: &f64| *c > 0.0)
            .ok_or_else(|| format_err("clip_obs is not a positive number"))?;
        let mut layers = Vec::with_capacity(n_layers);
        for k in 0..n_layers {
            let (shape, w) = tensor(&st, &format!("weight.{k}"), Dtype::F32)?;
            let [n_out, n_in] = shape[..] else {
                return Err(format_err(format!("weight.{k} has shape {shape:?}, expected 2-D")));
            };
            if let Some(prev) = layers.last().map(|l: &Layer| l.n_out) {
                if prev != n_in {
                    return Err(format_err(format!(
                        "weight.{k} takes {n_in} inputs, layer {} gives {prev}",
                        k - 1
                    )));
                }
            }
            let b = vector(&st, &format!("bias.{k}"), Dtype::F32, n_out)?;
            layers.push(Layer { n_in, n_out, w, b });
        }
        let obs_dim = layers[0].n_in;
        let act_dim = layers[n_layers - 1].n_out;
        let norm = match (st.tensor("obs_mean").is_ok(), st.tensor("obs_std").is_ok()) {
            (false, false) => None,
            (true, true) => {
                let mean = vector(&st, "obs_mean", Dtype::F64, obs_dim)?;
                let std = vector(&st, "obs_std", Dtype::F64, obs_dim)?;
                if std.iter().any(|s| *s <= 0.0) {
                    return Err(format_err("obs_std holds a value ≤ 0"));
                }
                Some((mean, std))
            }
            _ => return Err(format_err("obs_mean and obs_std come together")),
        };
        let low = vector(&st, "action_low", Dtype::F32, act_dim)?;
        let high = vector(&st, "action_high", Dtype::F32, act_dim)?;
        if low.iter().zip(&high).any(|(l, h)| l > h) {
            return Err(format_err("action_low above action_high"));
        }
        let width = layers.iter().map(|l| l.n_out.max(l.n_in)).max().unwrap_or(0);
        Ok(Self {
            layers,
            activation,
            output,
            norm,
            clip_obs,
            low,
            high,
            metadata,
            scratch: [vec![0.0; width], vec![0.0; width]],
        })
    }

    /// Length of an observation.
    pub fn obs_dim(&self) -> usize {
        self.layers[0].n_in
    }

    /// Length of an action.
    pub fn act_dim(&self) -> usize {
        self.layers[self.layers.len() - 1].n_out
    }

    /// The hidden activation.
    pub fn activation(&self) -> Activation {
        self.activation
    }

    /// The output transform.
    pub fn output(&self) -> Output {
        self.output
    }

    /// A metadata value of the file (`env_id`, `algo`, `obs_layout`, ...).
    pub fn metadata(&self, key: &str) -> Option<&str> {
        self.metadata.get(key).map(String::as_str)
    }

    /// The deterministic action for one raw observation (as the env returns it), written into
    /// `action`. Errors (wrong lengths, a non-finite observation) leave `action` unchanged.
    pub fn act(&mut self, obs: &[f32], action: &mut [f32]) -> Result<(), PolicyError> {
        let (n_obs, n_act) = (self.obs_dim(), self.act_dim());
        if obs.len() != n_obs || action.len() != n_act {
            return Err(PolicyError::Input(format!(
                "observation of length {} and action of length {} given, the policy takes {n_obs} and gives {n_act}",
                obs.len(),
                action.len()
            )));
        }
        if let Some(i) = obs.iter().position(|v| !v.is_finite()) {
            return Err(PolicyError::Input(format!("observation[{i}] = {} is not finite", obs[i])));
        }
        let [x, y] = &mut self.scratch;
        for (i, &o) in obs.iter().enumerate() {
            x[i] = match &self.norm {
                // f64 as VecNormalize, then the f32 the network sees
                Some((mean, std)) => {
                    let z =
                        ((f64::from(o) - mean[i]) / std[i]).clamp(-self.clip_obs, self.clip_obs);
                    f64::from(z as f32)
                }
                None => f64::from(o),
            };
        }
        let last = self.layers.len() - 1;
        for (k, l) in self.layers.iter().enumerate() {
            for j in 0..l.n_out {
                let row = &l.w[j * l.n_in..(j + 1) * l.n_in];
                let s: f64 = row.iter().zip(&x[..l.n_in]).map(|(w, v)| w * v).sum::<f64>() + l.b[j];
                y[j] = if k == last {
                    s
                } else {
                    match self.activation {
                        Activation::Tanh => tanh(s),
                        Activation::Relu => s.max(0.0),
                    }
                };
            }
            std::mem::swap(x, y);
        }
        for (j, a) in action.iter_mut().enumerate() {
            let (lo, hi) = (self.low[j], self.high[j]);
            let v = match self.output {
                Output::Clip => x[j].clamp(lo, hi),
                Output::Tanh => lo + 0.5 * (tanh(x[j]) + 1.0) * (hi - lo),
            };
            *a = v as f32;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[allow(clippy::disallowed_methods)] // compares against std's tanh on purpose
    fn tanh_matches_std_within_3e_16() {
        let mut worst: f64 = 0.0;
        for i in -40_000..=40_000 {
            let x = f64::from(i) * 1e-3;
            worst = worst.max((tanh(x) - x.tanh()).abs());
        }
        assert!(worst < 3e-16, "worst |tanh - std| = {worst:e}");
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!(tanh(-50.0), -1.0);
    }
}
