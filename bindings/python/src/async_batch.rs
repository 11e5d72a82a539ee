//! `aifm._core.AsyncBatchEnv`: the core's asynchronous batch (EnvPool's `send`/`recv`,
//! `aifm_core::async_batch`). `send` returns at once; `recv` waits with the GIL released and
//! copies the `batch_size` finished rows into fresh numpy arrays.

use aifm_core::async_batch::{AsyncBatchEnv as CoreAsync, AsyncError};
use aifm_core::batch::BatchBuffers;
use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::batch::{configs_of, out_dict};
use crate::env_err;
use crate::errors::{raise, Kind};

fn async_err(py: Python<'_>, e: AsyncError) -> PyErr {
    match e {
        AsyncError::Env(e) => env_err(py, e),
        e @ (AsyncError::UnknownId { .. } | AsyncError::DuplicateId(_)) => {
            raise(py, Kind::Action, e.to_string())
        }
        AsyncError::Order(m) => raise(py, Kind::AsyncOrder, m),
        AsyncError::Step { env_id, source } => {
            let e = env_err(py, source);
            // the message names the env; `env_id` carries it as a value
            let msg = format!("env {env_id}: {}", e.value(py));
            let e = PyErr::from_type(e.get_type(py), msg);
            let _ = e.value(py).setattr("env_id", env_id);
            e
        }
    }
}

/// N environments stepped asynchronously: `send(actions, env_ids)`, `recv()`.
#[pyclass(module = "aifm._core", name = "AsyncBatchEnv")]
pub struct AsyncBatchEnv {
    inner: CoreAsync,
    buf: BatchBuffers,
    ids: Vec<usize>,
    n_terms: usize,
    n_metrics: usize,
}

#[pymethods]
impl AsyncBatchEnv {
    /// `AsyncBatchEnv(task, num_envs, batch_size, config_json=None, configs_json=None,
    /// num_threads=0, autoreset_mode="same_step")`: as `BatchEnv`, with `recv` returning
    /// `batch_size` envs (1..=num_envs).
    #[new]
    #[pyo3(signature = (task, num_envs, batch_size, config_json=None, configs_json=None, num_threads=0, autoreset_mode="same_step"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        task: &str,
        num_envs: usize,
        batch_size: usize,
        config_json: Option<&str>,
        configs_json: Option<Vec<String>>,
        num_threads: usize,
        autoreset_mode: &str,
    ) -> PyResult<Self> {
        let (configs, mode) =
            configs_of(py, task, num_envs, config_json, configs_json, num_threads, autoreset_mode)?;
        let inner = py
            .detach(|| CoreAsync::new(configs, num_threads, mode, batch_size))
            .map_err(|e| async_err(py, e))?;
        let (b, d) = (inner.batch_size(), inner.obs_dim());
        let (n_terms, n_metrics) =
            inner.with_env(0, |e| (e.term_names().len(), e.metric_names().len()));
        Ok(Self { inner, buf: BatchBuffers::new(b, d), ids: vec![0; b], n_terms, n_metrics })
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.inner.len()
    }

    /// Envs per `recv`.
    #[getter]
    fn batch_size(&self) -> usize {
        self.inner.batch_size()
    }

    /// Observation length.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }

    /// Worker threads.
    #[getter]
    fn num_threads(&self) -> usize {
        self.inner.threads()
    }

    /// Envs sent (or reset) whose results `recv` has not returned.
    #[getter]
    fn in_flight(&self) -> usize {
        self.inner.in_flight()
    }

    /// Reset every env (`seeds`: N ints or None) and put all in flight.
    fn async_reset(&mut self, py: Python<'_>, seeds: Vec<Option<u64>>) -> PyResult<()> {
        self.inner.async_reset(&seeds).map_err(|e| async_err(py, e))
    }

    /// Hand env `env_ids[k]` the action `actions[k]` (shape (k, 2), float32; ids int64) and
    /// return at once.
    fn send<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
        env_ids: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<()> {
        let ids =
            env_ids.as_slice().map_err(|e| raise(py, Kind::Action, format!("env_ids: {e}")))?;
        let shape = actions.shape().to_vec();
        if shape != [ids.len(), 2] {
            return Err(raise(
                py,
                Kind::Action,
                format!(
                    "actions have shape {shape:?}, expected ({}, 2) for {} env ids",
                    ids.len(),
                    ids.len()
                ),
            ));
        }
        let n = self.inner.len();
        let mut v = Vec::with_capacity(ids.len());
        for &i in ids {
            // a negative id is as unknown as one past the end
            v.push(usize::try_from(i).map_err(|_| {
                raise(py, Kind::Action, format!("env_id {i} is not an env of this batch (0..{n})"))
            })?);
        }
        let a = actions.as_slice().map_err(|e| raise(py, Kind::Action, format!("actions: {e}")))?;
        self.inner.send(a, &v).map_err(|e| async_err(py, e))
    }

    /// Wait for `batch_size` envs to finish. Returns a dict of fresh arrays: env_id (int64),
    /// obs, rewards, the flags of `BatchEnv.step`, terms (b, n_terms), and — where an episode
    /// ended — final_obs and metrics (rows of envs that did not finish are zero). If an env's
    /// step failed, raises its error (e.g. `ResetNeeded`) with attributes `env_id` and
    /// `results`, the batch's dict (the failed env's row zero, the others valid).
    fn recv<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (inner, ids, buf) = (&mut self.inner, &mut self.ids, &mut self.buf);
        match py.detach(|| inner.recv(ids, &mut buf.out())) {
            Ok(()) => self.results(py),
            Err(e @ AsyncError::Step { .. }) => {
                let err = async_err(py, e);
                err.value(py).setattr("results", self.results(py)?)?;
                Err(err)
            }
            Err(e) => Err(async_err(py, e)),
        }
    }

    /// The true state of env `i` (same dict as `Env.state()`; waits while a worker steps it).
    fn state<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyDict>> {
        if i >= self.inner.len() {
            return Err(raise(
                py,
                Kind::Config,
                format!("env index {i} out of range 0..{}", self.inner.len()),
            ));
        }
        self.inner.with_env(i, |e| crate::snapshot_dict(py, e.snapshot(), e))
    }
}

impl AsyncBatchEnv {
    /// The dict of the last `recv`'s buffers, with the env ids.
    fn results<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let widths = (self.inner.obs_dim(), self.n_terms, self.n_metrics);
        let d = out_dict(py, &self.buf, self.inner.batch_size(), widths)?;
        let ids: Vec<i64> = self.ids.iter().map(|&i| i as i64).collect();
        d.set_item("env_id", PyArray1::from_vec(py, ids))?;
        Ok(d)
    }
}
