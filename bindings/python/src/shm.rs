//! `aifm._core.ShmClient`: a thin Python class over [`aifm_shm::client::Client`] (the learner
//! side of the shared-memory transport, `docs/shm_protocol.md`), plus `shm_serve` (the server
//! loop, for a Python process that has no `aifm-server` binary), `shm_cleanup` and
//! `shm_protocol`.
//!
//! Every call waits with the GIL released; the client's interrupt check runs Python's signal
//! handlers, so Ctrl-C ends a wait with `KeyboardInterrupt`. With a single shard and
//! `copy_obs = False` the observation array of `step` is a read-only view of the shared-memory
//! chunk; the chunk is returned to the server when the last view of it is dropped.

use std::sync::Mutex;
use std::time::Duration;

use aifm_core::batch::FLAG_NAMES;
use aifm_shm::client::{Client, ClientError, ObsSample, Options, StepOut, WaitMode};
use aifm_shm::iceoryx2;
use aifm_shm::protocol::{
    status, ActHeader, CtlHeader, Domain, ObsHeader, ACT_DIM, LAYOUT_TAG, PROTOCOL_VERSION,
};
use iceoryx2::prelude::*;
use numpy::ndarray::ArrayView2;
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{raise, Kind};

/// The Python exception of a client error.
fn py_err(py: Python<'_>, e: ClientError) -> PyErr {
    match e {
        ClientError::Gone(m) => raise(py, Kind::ServerGone, m),
        ClientError::Timeout(m) => raise(py, Kind::ShmTimeout, m),
        ClientError::Mismatch(m) => raise(py, Kind::ProtocolMismatch, m),
        ClientError::Busy(m) => raise(py, Kind::ShardBusy, m),
        ClientError::Shm(m) => raise(py, Kind::Shm, m),
        // the interrupt check left the exception of the signal handler set (see `interrupt`)
        ClientError::Interrupted => PyErr::take(py)
            .unwrap_or_else(|| PyKeyboardInterrupt::new_err("interrupted while waiting")),
        ClientError::Status(code, m) => match code {
            status::CONFIG => raise(py, Kind::Config, m),
            status::ACTION => raise(py, Kind::Action, m),
            status::NEEDS_RESET => raise(py, Kind::ResetNeeded, m),
            status::TRIM => raise(py, Kind::Trim, m),
            status::VERSION => raise(py, Kind::ProtocolMismatch, m),
            status::BUSY => raise(py, Kind::ShardBusy, m),
            _ => raise(py, Kind::Shm, format!("server error {}: {m}", status::name(code))),
        },
    }
}

/// The client's interrupt check: run Python's signal handlers; an exception they raise
/// (KeyboardInterrupt) is left set for [`py_err`] to take.
fn interrupt() -> bool {
    Python::attach(|py| match py.check_signals() {
        Ok(()) => false,
        Err(e) => {
            e.restore(py);
            true
        }
    })
}

/// Owns one received observation chunk; zero-copy numpy views use it as their `base`.
#[pyclass(module = "aifm._core", name = "ShmChunk", frozen)]
pub struct ShmChunk {
    // Sample is Send but not Sync; the Mutex makes the holder Sync for pyo3.
    _sample: Mutex<Option<ObsSample>>,
}

/// Client of the shards of one run (see `aifm.shm.ShmVectorEnv`).
#[pyclass(module = "aifm._core", name = "ShmClient")]
pub struct ShmClient {
    inner: Client,
    copy_obs: bool,
}

#[allow(unsafe_code)]
fn zero_copy_obs<'py>(
    py: Python<'py>,
    n: usize,
    d: usize,
    sample: ObsSample,
) -> PyResult<Bound<'py, PyAny>> {
    // the client checked that the payload has ObsLayout::new(n, d).total bytes; the
    // observation section comes first
    let ptr = {
        let floats: &[f32] = bytemuck::try_cast_slice(&sample.payload()[..n * d * 4])
            .map_err(|e| raise(py, Kind::Shm, format!("misaligned observations: {e:?}")))?;
        floats.as_ptr()
    };
    let owner = Bound::new(py, ShmChunk { _sample: Mutex::new(Some(sample)) })?.into_any();
    // SAFETY: `ptr` points at n·d initialised, 4-aligned f32 inside the shared-memory chunk of
    // the sample now owned by `owner`. Holding the sample keeps the chunk out of the server's
    // pool (nobody writes it) and keeps the data segment mapped (the sample holds the
    // subscriber's shared state). numpy keeps `owner` alive as the array's base for as long as
    // the array or any view of it exists, and the array is made read-only below.
    let arr = unsafe {
        let view = ArrayView2::from_shape_ptr((n, d), ptr);
        PyArray2::borrow_from_array(&view, owner)
    };
    arr.getattr("flags")?.setattr("writeable", false)?;
    Ok(arr.into_any())
}

/// The `BatchEnv.step` dict of a step reply.
fn step_dict<'py>(py: Python<'py>, out: StepOut, copy_obs: bool) -> PyResult<Bound<'py, PyDict>> {
    let (n, d, nt, nm) = (out.n, out.obs_dim, out.n_terms, out.n_metrics);
    let dict = PyDict::new(py);
    dict.set_item("rewards", PyArray1::from_slice(py, &out.rewards))?;
    for (name, v) in FLAG_NAMES.iter().zip(&out.flags) {
        dict.set_item(*name, PyArray1::from_slice(py, v))?;
    }
    dict.set_item("terms", PyArray1::from_slice(py, &out.terms).reshape([n, nt])?)?;
    if let Some((fo, m)) = &out.finals {
        dict.set_item("final_obs", PyArray1::from_slice(py, fo).reshape([n, d])?)?;
        dict.set_item("metrics", PyArray1::from_slice(py, m).reshape([n, nm])?)?;
    }
    // observations: a zero-copy view of the chunk when there is one shard
    let single = if copy_obs { Err(Box::new(out)) } else { out.into_single_sample() };
    let obs = match single {
        Ok(sample) => zero_copy_obs(py, n, d, sample)?,
        Err(out) => {
            let v = out.obs().map_err(|e| py_err(py, e))?;
            drop(out);
            PyArray1::from_vec(py, v).reshape([n, d])?.into_any()
        }
    };
    dict.set_item("obs", obs)?;
    Ok(dict)
}

#[pymethods]
impl ShmClient {
    /// `ShmClient(run_id, shards=None, wait="hybrid", spin_us=200, timeout=1.0,
    /// step_timeout=60.0, connect_timeout=5.0, copy_obs=False)`: attach to the shards of a
    /// running server (all of them, or the given indices).
    #[new]
    #[pyo3(signature = (run_id, shards=None, wait="hybrid", spin_us=200.0, timeout=1.0, step_timeout=60.0, connect_timeout=5.0, copy_obs=false))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        run_id: &str,
        shards: Option<Vec<u32>>,
        wait: &str,
        spin_us: f64,
        timeout: f64,
        step_timeout: f64,
        connect_timeout: f64,
        copy_obs: bool,
    ) -> PyResult<Self> {
        set_log_level_from_env_or(LogLevel::Fatal);
        if !aifm_shm::protocol::valid_run_id(run_id) {
            return Err(raise(
                py,
                Kind::Config,
                format!("run id {run_id:?} must be 1-64 of [A-Za-z0-9_-]"),
            ));
        }
        let wait = match wait {
            "hybrid" => WaitMode::Hybrid,
            "event" => WaitMode::Event,
            "poll" => WaitMode::Poll,
            _ => {
                return Err(raise(
                    py,
                    Kind::Config,
                    format!("wait={wait:?}: expected \"hybrid\", \"event\" or \"poll\""),
                ))
            }
        };
        let secs = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 && v < 1e7 {
                Ok(Duration::from_secs_f64(v))
            } else {
                Err(raise(
                    py,
                    Kind::Config,
                    format!("{name} = {v} must be a positive number of seconds"),
                ))
            }
        };
        if !(spin_us.is_finite() && (0.0..=1e6).contains(&spin_us)) {
            return Err(raise(
                py,
                Kind::Config,
                format!("spin_us = {spin_us} must be in [0, 1e6]"),
            ));
        }
        let opts = Options {
            domain: Domain::from_env(),
            run: run_id.to_string(),
            shards,
            wait,
            spin_max: Duration::from_secs_f64(spin_us * 1e-6),
            liveness: secs("timeout", timeout)?,
            step_timeout: secs("step_timeout", step_timeout)?,
            connect_timeout: secs("connect_timeout", connect_timeout)?,
        };
        let inner =
            py.detach(|| Client::connect(opts, Box::new(interrupt))).map_err(|e| py_err(py, e))?;
        Ok(Self { inner, copy_obs })
    }

    /// Build (or keep) the envs of every shard: `spec_json` is a JSON object with optional
    /// `task`, `config` (shared overrides), `configs` (a list of per-env overrides for all
    /// envs), `autoreset_mode` and `num_threads` (per shard). Returns each shard's info JSON.
    fn make(&mut self, py: Python<'_>, spec_json: &str) -> PyResult<Vec<String>> {
        let spec: serde_json::Value = serde_json::from_str(spec_json)
            .map_err(|e| raise(py, Kind::Config, format!("invalid JSON: {e}")))?;
        let c = &mut self.inner;
        py.detach(|| c.make(&spec)).map_err(|e| py_err(py, e))
    }

    /// Info JSON of every shard (spaces, names, configuration, layout).
    fn spaces(&mut self, py: Python<'_>) -> PyResult<Vec<String>> {
        let c = &mut self.inner;
        py.detach(|| c.spaces()).map_err(|e| py_err(py, e))
    }

    /// Reset the envs selected by `mask` (all if None): `seeds` has one entry (int or None)
    /// per env. Returns a copy of all observation rows, shape (N, obs_dim). Reconnects first
    /// if an earlier error broke the connection (e.g. after a server restart).
    #[pyo3(signature = (seeds, mask=None, options=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Vec<Option<u64>>,
        mask: Option<PyReadonlyArray1<'py, bool>>,
        options: Option<Vec<(Option<f64>, Option<f64>)>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let m = crate::parse_mask(py, mask)?;
        let c = &mut self.inner;
        let obs = py
            .detach(|| c.reset(&seeds, m.as_deref(), options.as_deref()))
            .map_err(|e| py_err(py, e))?;
        let (n, d) = (self.inner.num_envs(), self.inner.obs_dim());
        Ok(PyArray1::from_vec(py, obs).reshape([n, d])?.into_any())
    }

    /// Step with actions of shape (N, 2), float32: the same dict as `BatchEnv.step`.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let n = self.inner.num_envs();
        let shape = actions.shape().to_vec();
        if shape != [n, ACT_DIM] {
            return Err(raise(
                py,
                Kind::Action,
                format!("actions have shape {shape:?}, expected ({n}, 2)"),
            ));
        }
        let a = actions.as_slice().map_err(|e| raise(py, Kind::Action, format!("actions: {e}")))?;
        let c = &mut self.inner;
        let out = py.detach(|| c.step(a)).map_err(|e| py_err(py, e))?;
        step_dict(py, out, self.copy_obs)
    }

    /// The task targets of the envs reset by the last `reset` or by the last `step` that reset
    /// some env (zero for the other envs): a dict of float64 arrays of shape (N,) keyed like
    /// `BatchEnv.targets()` (`target_heading_rad`, ...).
    fn targets<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (names, values) = self.inner.targets();
        let (n, nt) = (self.inner.num_envs(), names.len());
        let d = PyDict::new(py);
        if values.len() != n * nt {
            return Ok(d);
        }
        for (k, name) in names.iter().enumerate() {
            let col: Vec<f64> = (0..n).map(|i| values[i * nt + k]).collect();
            d.set_item(name, PyArray1::from_vec(py, col))?;
        }
        Ok(d)
    }

    /// JSON of the true state of env `i` (the keys of `Env.state()`).
    fn state_json(&mut self, py: Python<'_>, i: usize) -> PyResult<String> {
        let c = &mut self.inner;
        py.detach(|| c.state_json(i)).map_err(|e| py_err(py, e))
    }

    /// End the sessions; with `shutdown` the servers exit (refused by a server that still
    /// serves other learners). Idempotent.
    #[pyo3(signature = (shutdown=false))]
    fn close(&mut self, py: Python<'_>, shutdown: bool) -> PyResult<()> {
        let c = &mut self.inner;
        py.detach(|| c.close(shutdown));
        Ok(())
    }

    /// Drop the connection and attach again (to a restarted server). The envs must then be
    /// reset.
    fn reconnect(&mut self, py: Python<'_>) -> PyResult<()> {
        let c = &mut self.inner;
        py.detach(|| c.reconnect()).map_err(|e| py_err(py, e))
    }

    /// Run id.
    #[getter]
    fn run_id(&self) -> &str {
        self.inner.run_id()
    }

    /// Number of envs over all attached shards.
    #[getter]
    fn num_envs(&self) -> usize {
        self.inner.num_envs()
    }

    /// Observation length (0 if the shards have no envs yet).
    #[getter]
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }

    /// Threads stepping the envs, summed over shards.
    #[getter]
    fn num_threads(&self) -> usize {
        self.inner.num_threads()
    }

    /// Attached shard indices.
    #[getter]
    fn shards(&self) -> Vec<u32> {
        self.inner.shards()
    }

    /// Info JSON of every attached shard as of the last ATTACH/MAKE.
    #[getter]
    fn shard_info(&self) -> Vec<String> {
        self.inner.shard_info()
    }

    /// Server compute time of the last step of each shard [ns].
    #[getter]
    fn last_compute_ns(&self) -> Vec<u64> {
        self.inner.last_compute_ns()
    }

    /// Whether `step` returns observations as copies (else a view of shared memory when
    /// there is one shard).
    #[getter]
    fn get_copy_obs(&self) -> bool {
        self.copy_obs
    }

    /// Set the copy mode.
    #[setter]
    fn set_copy_obs(&mut self, value: bool) {
        self.copy_obs = value;
    }

    /// The reason the connection is broken (None if healthy).
    #[getter]
    fn broken(&self) -> Option<String> {
        self.inner.broken().map(String::from)
    }
}

/// Run the shard server in this process (the `aifm-server` command line without the program
/// name); returns when it shuts down.
#[pyfunction]
pub fn shm_serve(py: Python<'_>, argv: Vec<String>) -> PyResult<()> {
    use clap::Parser;
    let mut full = vec!["aifm-server".to_string()];
    full.extend(argv);
    let args = aifm_shm::server::ServerArgs::try_parse_from(full)
        .map_err(|e| raise(py, Kind::Config, e.to_string()))?;
    py.detach(|| aifm_shm::server::run(args)).map_err(|e| raise(py, Kind::Shm, e.to_string()))
}

/// Remove the resources of dead iceoryx2 processes of this user's aifm domain; returns the
/// number of dead nodes cleaned.
#[pyfunction]
pub fn shm_cleanup(py: Python<'_>) -> PyResult<u64> {
    aifm_shm::server::cleanup_dead_nodes(&Domain::from_env())
        .map_err(|e| raise(py, Kind::Shm, e.to_string()))
}

/// Protocol constants: version, layout tag, header sizes, domain root and prefix.
#[pyfunction]
pub fn shm_protocol(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    let dom = Domain::from_env();
    d.set_item("version", PROTOCOL_VERSION)?;
    d.set_item("layout", LAYOUT_TAG)?;
    d.set_item("act_header_size", std::mem::size_of::<ActHeader>())?;
    d.set_item("obs_header_size", std::mem::size_of::<ObsHeader>())?;
    d.set_item("ctl_header_size", std::mem::size_of::<CtlHeader>())?;
    d.set_item("root", dom.root.display().to_string())?;
    d.set_item("prefix", dom.prefix)?;
    Ok(d)
}
