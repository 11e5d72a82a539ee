//! `aifm._core.BatchEnv`: the core's batch of environments. Steps run with the GIL released;
//! results are copied out of Rust-owned buffers into fresh numpy arrays, so arrays handed to
//! Python never change afterwards (stable-baselines3 keeps references to them).

use aifm_core::batch::{AutoresetMode, BatchBuffers, BatchEnv as CoreBatch, FLAG_NAMES};
use aifm_core::env::{EnvConfig, ResetOptions};
use aifm_core::task::{MAX_METRICS, MAX_TERMS};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{raise, Kind};
use crate::{config_err, env_err, parse_json, parse_mask, parse_task};

/// N environments of one task stepped together on a thread pool.
#[pyclass(module = "aifm._core", name = "BatchEnv")]
pub struct BatchEnv {
    batch: CoreBatch,
    buf: BatchBuffers,
    n_terms: usize,
    n_metrics: usize,
}

pub(crate) fn mode_of(py: Python<'_>, s: &str) -> PyResult<AutoresetMode> {
    match s {
        "same_step" => Ok(AutoresetMode::SameStep),
        "next_step" => Ok(AutoresetMode::NextStep),
        "disabled" => Ok(AutoresetMode::Disabled),
        _ => Err(raise(
            py,
            Kind::Config,
            format!("autoreset_mode {s:?}: expected \"same_step\", \"next_step\" or \"disabled\""),
        )),
    }
}

/// The checked arguments of a batch's constructor: one configuration per env and the mode.
pub(crate) fn configs_of(
    py: Python<'_>,
    task: &str,
    num_envs: usize,
    config_json: Option<&str>,
    configs_json: Option<Vec<String>>,
    num_threads: usize,
    autoreset_mode: &str,
) -> PyResult<(Vec<EnvConfig>, AutoresetMode)> {
    let kind = parse_task(py, task)?;
    let mode = mode_of(py, autoreset_mode)?;
    if num_envs == 0 || num_envs > 1 << 20 {
        return Err(raise(
            py,
            Kind::Config,
            format!("num_envs = {num_envs} must be in 1..=1048576"),
        ));
    }
    if num_threads > 1024 {
        return Err(raise(py, Kind::Config, format!("num_threads = {num_threads} must be ≤ 1024")));
    }
    let configs: Vec<EnvConfig> = match configs_json {
        Some(list) => {
            if list.len() != num_envs {
                return Err(raise(
                    py,
                    Kind::Config,
                    format!("configs has {} entries, expected num_envs = {num_envs}", list.len()),
                ));
            }
            let mut v = Vec::with_capacity(num_envs);
            for (i, t) in list.iter().enumerate() {
                let c = EnvConfig::with_overrides(kind, parse_json(py, Some(t))?)
                    .map_err(|e| raise(py, Kind::Config, format!("configs[{i}]: {e}")))?;
                v.push(c);
            }
            v
        }
        None => {
            let c = EnvConfig::with_overrides(kind, parse_json(py, config_json)?)
                .map_err(|e| config_err(py, e))?;
            vec![c; num_envs]
        }
    };
    Ok((configs, mode))
}

#[pymethods]
impl BatchEnv {
    /// `BatchEnv(task, num_envs, config_json=None, configs_json=None, num_threads=0,
    /// autoreset_mode="same_step")`: one configuration for all envs (`config_json`) or one per
    /// env (`configs_json`, a list of JSON strings); `num_threads = 0` lets the core choose
    /// (`aifm_core::batch::auto_threads`: one thread per 32 free-flight or 128 tethered envs,
    /// at most one per core).
    #[new]
    #[pyo3(signature = (task, num_envs, config_json=None, configs_json=None, num_threads=0, autoreset_mode="same_step"))]
    fn new(
        py: Python<'_>,
        task: &str,
        num_envs: usize,
        config_json: Option<&str>,
        configs_json: Option<Vec<String>>,
        num_threads: usize,
        autoreset_mode: &str,
    ) -> PyResult<Self> {
        let (configs, mode) =
            configs_of(py, task, num_envs, config_json, configs_json, num_threads, autoreset_mode)?;
        let batch =
            py.detach(|| CoreBatch::new(configs, num_threads, mode)).map_err(|e| env_err(py, e))?;
        let (n, d) = (batch.len(), batch.obs_dim());
        let n_terms = batch.env(0).term_names().len();
        let n_metrics = batch.env(0).metric_names().len();
        Ok(Self { batch, buf: BatchBuffers::new(n, d), n_terms, n_metrics })
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.batch.len()
    }

    /// Observation length.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.batch.obs_dim()
    }

    /// Threads in the pool.
    #[getter]
    fn num_threads(&self) -> usize {
        self.batch.threads()
    }

    /// Reset the envs selected by `mask` (all if None): `seeds` is a list of N ints or None;
    /// `options` None or a list of N `(target_heading, initial_heading)` pairs [rad] (None
    /// entries: the default), as `Env.reset`'s. Returns a copy of all N observation rows,
    /// shape (N, obs_dim), float32.
    #[pyo3(signature = (seeds, mask=None, options=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Vec<Option<u64>>,
        mask: Option<PyReadonlyArray1<'py, bool>>,
        options: Option<Vec<(Option<f64>, Option<f64>)>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let m = parse_mask(py, mask)?;
        let opts: Option<Vec<ResetOptions>> = options.map(|v| {
            v.into_iter()
                .map(|(target_heading, initial_heading)| ResetOptions {
                    target_heading,
                    initial_heading,
                    ..ResetOptions::default()
                })
                .collect()
        });
        let (batch, obs) = (&mut self.batch, &mut self.buf.obs);
        py.detach(|| batch.reset_with(&seeds, m.as_deref(), opts.as_deref(), obs))
            .map_err(|e| env_err(py, e))?;
        self.obs_array(py, false)
    }

    /// Step with actions of shape (N, 2), float32. Returns a dict of fresh arrays: obs,
    /// rewards, terminated, truncated, diverged, done, is_success, was_reset, terms (N, n_terms),
    /// and — where an episode ended — final_obs and metrics (N, n_metrics; rows of envs that did
    /// not finish are zero).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let n = self.batch.len();
        let shape = actions.shape().to_vec();
        if shape != [n, 2] {
            return Err(raise(
                py,
                Kind::Action,
                format!("actions have shape {shape:?}, expected ({n}, 2)"),
            ));
        }
        let a = actions.as_slice().map_err(|e| raise(py, Kind::Action, format!("actions: {e}")))?;
        self.buf.metrics.fill(0.0);
        let mut out = self.buf.out();
        let batch = &mut self.batch;
        py.detach(|| batch.step(a, &mut out)).map_err(|e| env_err(py, e))?;
        let widths = (self.batch.obs_dim(), self.n_terms, self.n_metrics);
        out_dict(py, &self.buf, n, widths)
    }

    /// The true state of env `i` (same dict as `Env.state()`).
    fn state<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyDict>> {
        if i >= self.batch.len() {
            return Err(raise(
                py,
                Kind::Config,
                format!("env index {i} out of range 0..{}", self.batch.len()),
            ));
        }
        let e = self.batch.env(i);
        crate::snapshot_dict(py, e.snapshot(), e)
    }

    /// The task targets of every env now (the `target_*` keys of `state()`): a dict of
    /// float64 arrays of shape (N,).
    fn targets<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let n = self.batch.len();
        let first = self.batch.env(0).targets();
        let mut cols: Vec<Vec<f64>> = first.iter().map(|_| Vec::with_capacity(n)).collect();
        for i in 0..n {
            for (col, (_, v, _)) in cols.iter_mut().zip(self.batch.env(i).targets()) {
                col.push(v);
            }
        }
        let d = PyDict::new(py);
        for ((name, _, unit), col) in first.iter().zip(cols) {
            d.set_item(aifm_core::env::target_key(name, unit), PyArray1::from_vec(py, col))?;
        }
        Ok(d)
    }
}

impl BatchEnv {
    fn obs_array<'py>(&self, py: Python<'py>, final_rows: bool) -> PyResult<Bound<'py, PyAny>> {
        let (n, d) = (self.batch.len(), self.batch.obs_dim());
        let src = if final_rows { &self.buf.final_obs } else { &self.buf.obs };
        Ok(PyArray1::from_slice(py, src).reshape([n, d])?.into_any())
    }

    /// Rows `0..n` of a flat `stride`-wide buffer, the first `width` columns, as (n, width).
    pub(crate) fn rows<'py>(
        py: Python<'py>,
        flat: &[f64],
        n: usize,
        stride: usize,
        width: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let mut v = Vec::with_capacity(n * width);
        for i in 0..n {
            v.extend_from_slice(&flat[i * stride..i * stride + width]);
        }
        Ok(PyArray1::from_vec(py, v).reshape([n, width])?.into_any())
    }
}

/// The step results of rows `0..n` of `buf` as a dict of fresh arrays: obs (n, obs_dim),
/// rewards, the flags of [`FLAG_NAMES`], terms (n, n_terms) and, where an episode ended,
/// final_obs and metrics (n, n_metrics). `widths` = (obs_dim, n_terms, n_metrics). One
/// conversion for the sync and the async batch.
pub(crate) fn out_dict<'py>(
    py: Python<'py>,
    buf: &BatchBuffers,
    n: usize,
    (dim, n_terms, n_metrics): (usize, usize, usize),
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("obs", PyArray1::from_slice(py, &buf.obs[..n * dim]).reshape([n, dim])?)?;
    d.set_item("rewards", PyArray1::from_slice(py, &buf.rewards[..n]))?;
    for (name, flags) in FLAG_NAMES.iter().zip(&buf.flags) {
        d.set_item(*name, PyArray1::from_slice(py, &flags[..n]))?;
    }
    d.set_item("terms", BatchEnv::rows(py, &buf.terms, n, MAX_TERMS, n_terms)?)?;
    if buf.done().iter().any(|x| *x) {
        let fo = PyArray1::from_slice(py, &buf.final_obs[..n * dim]).reshape([n, dim])?;
        d.set_item("final_obs", fo)?;
        d.set_item("metrics", BatchEnv::rows(py, &buf.metrics, n, MAX_METRICS, n_metrics)?)?;
    }
    Ok(d)
}

/// Pure-Rust batch throughput: build `num_envs` envs, reset with seed 0, then run `steps`
/// batch steps with fixed pseudo-random actions without returning to Python. Returns
/// env-steps per second (wall clock of the stepping loop only).
#[pyfunction]
#[pyo3(signature = (task, num_envs, num_threads=0, steps=100, config_json=None))]
pub fn bench_batch(
    py: Python<'_>,
    task: &str,
    num_envs: usize,
    num_threads: usize,
    steps: usize,
    config_json: Option<&str>,
) -> PyResult<f64> {
    let kind = parse_task(py, task)?;
    let cfg = EnvConfig::with_overrides(kind, parse_json(py, config_json)?)
        .map_err(|e| config_err(py, e))?;
    py.detach(|| {
        let mut b = CoreBatch::new(vec![cfg; num_envs], num_threads, AutoresetMode::SameStep)?;
        let n = b.len();
        let mut buf = BatchBuffers::new(n, b.obs_dim());
        let seeds: Vec<Option<u64>> = (0..n as u64).map(Some).collect();
        b.reset(&seeds, None, &mut buf.obs)?;
        let actions: Vec<f32> =
            (0..n * 2).map(|k| ((k * 37 % 17) as f32 / 8.0 - 1.0) * 0.3).collect();
        let t0 = std::time::Instant::now();
        for _ in 0..steps {
            b.step(&actions, &mut buf.out())?;
        }
        Ok((n * steps) as f64 / t0.elapsed().as_secs_f64())
    })
    .map_err(|e| env_err(py, e))
}
