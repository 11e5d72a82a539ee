//! `aifm._core.MlpPolicy`: the core's dependency-free inference of an exported policy
//! (`aifm_core::rl::policy`, file written by `aifm export --format flat`), for checking it against
//! onnxruntime and flying it from Python.

use aifm_core::rl::policy::{MlpPolicy as CorePolicy, PolicyError};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::errors::{raise, Kind};

fn policy_err(py: Python<'_>, e: PolicyError) -> PyErr {
    raise(py, Kind::Config, e.to_string())
}

/// A flat policy file loaded by the core; `act` maps raw observations to actions.
#[pyclass(module = "aifm._core")]
pub struct MlpPolicy {
    inner: CorePolicy,
}

#[pymethods]
impl MlpPolicy {
    /// `MlpPolicy(path)`: read a flat policy file.
    #[new]
    fn new(py: Python<'_>, path: &str) -> PyResult<Self> {
        CorePolicy::load(path).map(|inner| Self { inner }).map_err(|e| policy_err(py, e))
    }

    /// Length of an observation.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }

    /// Length of an action.
    #[getter]
    fn act_dim(&self) -> usize {
        self.inner.act_dim()
    }

    /// A metadata value of the file (None if absent).
    fn metadata(&self, key: &str) -> Option<String> {
        self.inner.metadata(key).map(str::to_owned)
    }

    /// Actions (n, act_dim) float32 for raw observations (n, obs_dim) float32.
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let shape = obs.shape().to_vec();
        let (n_obs, n_act) = (self.inner.obs_dim(), self.inner.act_dim());
        if shape[1] != n_obs {
            return Err(raise(
                py,
                Kind::Config,
                format!("observations have shape {shape:?}, expected (n, {n_obs})"),
            ));
        }
        let o =
            obs.as_slice().map_err(|e| raise(py, Kind::Config, format!("observations: {e}")))?;
        let mut out = vec![0f32; shape[0] * n_act];
        for (row, a) in o.chunks_exact(n_obs).zip(out.chunks_exact_mut(n_act)) {
            self.inner.act(row, a).map_err(|e| policy_err(py, e))?;
        }
        Ok(PyArray1::from_vec(py, out).reshape([shape[0], n_act])?.into_any())
    }
}
