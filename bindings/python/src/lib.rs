//! `aifm._core`: the Python face of `aifm-core`.
//!
//! The binding converts arguments, calls the core and maps its typed errors to the exception
//! classes of the `errors` table (all under `aifm.AifmError`, re-exported by `aifm.errors`).
//! It holds no physics and no defaults: configurations arrive as JSON overrides of the core's
//! task defaults, and every number comes from the core. The GIL is released while the core
//! computes.

use aifm_core::analysis::tethered::{TetheredDrive, TetheredStudy};
use aifm_core::controller::Baseline as CoreBaseline;
use aifm_core::env::{Env as CoreEnv, EnvConfig, EnvError, ResetOptions, ACTION_DIM};
use aifm_core::error::ConfigError;
use aifm_core::params::Params;
use aifm_core::rl::obs_fields::{self, FieldValue};
use aifm_core::rl::state::{self, StateValue};
use aifm_core::task::{Snapshot, TaskKind, MAX_OBS};
use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

mod async_batch;
mod batch;
mod errors;
mod policy;
mod shm;

use errors::{raise, Kind};

pub(crate) fn config_err(py: Python<'_>, e: ConfigError) -> PyErr {
    raise(py, Kind::Config, e.to_string())
}

pub(crate) fn env_err(py: Python<'_>, e: EnvError) -> PyErr {
    match e {
        EnvError::Config(c) => config_err(py, c),
        EnvError::Trim(t) => raise(py, Kind::Trim, t.to_string()),
        EnvError::Action(m) => raise(py, Kind::Action, m),
        EnvError::NeedsReset(m) => raise(py, Kind::ResetNeeded, m.to_string()),
        e @ EnvError::Buffer { .. } => raise(py, Kind::Aifm, e.to_string()),
    }
}

pub(crate) fn parse_task(py: Python<'_>, task: &str) -> PyResult<TaskKind> {
    TaskKind::parse(task).ok_or_else(|| {
        raise(
            py,
            Kind::Config,
            format!("unknown task {task:?}: expected one of {}", TaskKind::expected()),
        )
    })
}

pub(crate) fn parse_json(py: Python<'_>, text: Option<&str>) -> PyResult<serde_json::Value> {
    match text {
        None => Ok(serde_json::Value::Object(Default::default())),
        Some(t) => serde_json::from_str(t)
            .map_err(|e| raise(py, Kind::Config, format!("invalid JSON: {e}"))),
    }
}

/// A reset mask from Python as a `Vec` (None: no mask); an array numpy cannot view as a slice
/// is an `ActionError`.
pub(crate) fn parse_mask(
    py: Python<'_>,
    mask: Option<PyReadonlyArray1<'_, bool>>,
) -> PyResult<Option<Vec<bool>>> {
    mask.map(|a| {
        a.as_slice()
            .map(<[bool]>::to_vec)
            .map_err(|e| raise(py, Kind::Action, format!("mask: {e}")))
    })
    .transpose()
}

/// One environment of the core (see `aifm.AifmEnv` for the Gymnasium wrapper).
#[pyclass(module = "aifm._core", name = "Env")]
struct Env {
    env: CoreEnv,
}

/// `Env.state()`: the entries of [`aifm_core::rl::state`] (the one table of its keys) as a
/// dict; vectors become lists.
pub(crate) fn snapshot_dict<'py>(
    py: Python<'py>,
    s: &Snapshot,
    env: &CoreEnv,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (key, value) in state::entries(s) {
        match value {
            StateValue::Scalar(x) => d.set_item(key, x)?,
            StateValue::Vector(v) => d.set_item(key, v.to_vec())?,
        }
    }
    let m = PyDict::new(py);
    for (key, x) in state::cycle_mean_entries(s) {
        m.set_item(key, x)?;
    }
    d.set_item(state::CYCLE_MEAN_KEY, m)?;
    for (key, x) in state::stroke_entries(env) {
        d.set_item(key, x)?;
    }
    for (key, x) in state::target_entries(env) {
        d.set_item(key, x)?;
    }
    Ok(d)
}

#[pymethods]
impl Env {
    /// `Env(task, config_json=None)`: `task` is a task name (`aifm_core::task::TaskKind::name`);
    /// `config_json` a JSON object of overrides of the task's default configuration.
    #[new]
    #[pyo3(signature = (task, config_json=None))]
    fn new(py: Python<'_>, task: &str, config_json: Option<&str>) -> PyResult<Self> {
        let kind = parse_task(py, task)?;
        let over = parse_json(py, config_json)?;
        let cfg = EnvConfig::with_overrides(kind, over).map_err(|e| config_err(py, e))?;
        let env = py.detach(|| CoreEnv::new(cfg)).map_err(|e| env_err(py, e))?;
        Ok(Self { env })
    }

    /// Observation length.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.env.obs_dim()
    }

    /// Action length (2).
    #[getter]
    fn action_dim(&self) -> usize {
        ACTION_DIM
    }

    /// Control step [s].
    #[getter]
    fn control_dt(&self) -> f64 {
        self.env.control_dt()
    }

    /// Task name.
    #[getter]
    fn task(&self) -> &'static str {
        self.env.config().task.name()
    }

    /// Steps taken in the current episode.
    #[getter]
    fn elapsed_steps(&self) -> usize {
        self.env.elapsed_steps()
    }

    /// Time limit in steps.
    #[getter]
    fn max_episode_steps(&self) -> usize {
        self.env.config().max_episode_steps
    }

    /// Observation layout: a list of dicts (the keys of `aifm_core::rl::obs_fields`: name,
    /// unit, low, high, sigma, description).
    fn obs_fields<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let out = PyList::empty(py);
        for f in self.env.obs_fields() {
            let d = PyDict::new(py);
            for (key, value) in obs_fields::entries(f) {
                match value {
                    FieldValue::Text(t) => d.set_item(key, t)?,
                    FieldValue::Number(x) => d.set_item(key, x)?,
                }
            }
            out.append(d)?;
        }
        Ok(out)
    }

    /// Names of the reward terms.
    fn term_names(&self) -> Vec<&'static str> {
        self.env.term_names().to_vec()
    }

    /// Names of the episode metrics.
    fn metric_names(&self) -> Vec<&'static str> {
        self.env.metric_names().to_vec()
    }

    /// The resolved configuration as JSON.
    fn config_json(&self) -> String {
        serde_json::to_string(self.env.config()).unwrap_or_default()
    }

    /// The waypoint task's gate centres (world frame [m]) and the number passed (None for the
    /// other tasks).
    #[allow(clippy::type_complexity)]
    fn gates(&self) -> Option<(Vec<[f64; 3]>, usize)> {
        self.env.gates().map(|(g, passed)| (g.to_vec(), passed))
    }

    /// The free-flight trim as JSON (None for the tethered task).
    fn trim_json(&self) -> Option<String> {
        self.env.trim().and_then(|t| serde_json::to_string(t).ok())
    }

    /// Start an episode; returns the observation (float32).
    #[pyo3(signature = (seed=None, target_heading=None, initial_heading=None, gates=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        target_heading: Option<f64>,
        initial_heading: Option<f64>,
        gates: Option<[[f64; 3]; aifm_core::task::waypoints::GATES]>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let options = ResetOptions { target_heading, initial_heading, gates };
        let n = self.env.obs_dim();
        let mut obs = [0f32; MAX_OBS];
        let env = &mut self.env;
        py.detach(|| env.reset(seed, &options, &mut obs[..n])).map_err(|e| env_err(py, e))?;
        Ok(PyArray1::from_slice(py, &obs[..n]))
    }

    /// One control step with action (a0, a1); returns (obs, reward, terminated, truncated,
    /// diverged, terms, episode) where `episode` is None or (is_success, metrics).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        a0: f32,
        a1: f32,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        bool,
        Vec<f64>,
        Option<(bool, Vec<f64>)>,
    )> {
        let n = self.env.obs_dim();
        let mut obs = [0f32; MAX_OBS];
        let env = &mut self.env;
        let out = py.detach(|| env.step(&[a0, a1], &mut obs[..n])).map_err(|e| env_err(py, e))?;
        let terms = out.terms[..self.env.term_names().len()].to_vec();
        let episode = out
            .done()
            .then(|| (out.is_success, out.metrics[..self.env.metric_names().len()].to_vec()));
        Ok((
            PyArray1::from_slice(py, &obs[..n]),
            out.reward,
            out.terminated,
            out.truncated,
            out.diverged,
            terms,
            episode,
        ))
    }

    /// The true vehicle state after the last reset or step (SI units; keys carry the unit).
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        snapshot_dict(py, self.env.snapshot(), &self.env)
    }

    /// Random stream state (seed bytes, word position as a decimal string).
    fn rng_state(&self) -> (Vec<u8>, String) {
        let (seed, pos) = self.env.rng_state();
        (seed.to_vec(), pos.to_string())
    }

    /// Restore a state from [`Env::rng_state`].
    fn set_rng_state(&mut self, py: Python<'_>, seed: Vec<u8>, pos: &str) -> PyResult<()> {
        let s: [u8; 32] =
            seed.try_into().map_err(|_| raise(py, Kind::Aifm, "rng seed must be 32 bytes"))?;
        let p: u128 =
            pos.parse().map_err(|_| raise(py, Kind::Aifm, format!("bad rng position {pos:?}")))?;
        self.env.set_rng_state(s, p);
        Ok(())
    }
}

/// The classical baseline controller of a task (observation → action).
#[pyclass(module = "aifm._core", name = "Baseline")]
struct Baseline {
    inner: CoreBaseline,
    obs_dim: usize,
}

#[pymethods]
impl Baseline {
    /// `Baseline(task, trim_throttle, control_dt, obs_dim)`.
    #[new]
    fn new(
        py: Python<'_>,
        task: &str,
        trim_throttle: f64,
        control_dt: f64,
        obs_dim: usize,
    ) -> PyResult<Self> {
        let kind = parse_task(py, task)?;
        if !(trim_throttle.is_finite() && (0.0..=1.0).contains(&trim_throttle)) {
            return Err(raise(
                py,
                Kind::Config,
                format!("trim_throttle = {trim_throttle} must be in [0, 1]"),
            ));
        }
        if !(control_dt.is_finite() && control_dt > 0.0) {
            return Err(raise(py, Kind::Config, format!("control_dt = {control_dt} must be > 0")));
        }
        Ok(Self { inner: CoreBaseline::new(kind, trim_throttle, control_dt), obs_dim })
    }

    /// Forget the controller state (call at every episode start).
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// Action (a0, a1) for an observation (float32 array of the task's layout).
    fn act(&mut self, py: Python<'_>, obs: PyReadonlyArray1<'_, f32>) -> PyResult<(f32, f32)> {
        let o = obs.as_slice().map_err(|e| raise(py, Kind::Config, format!("observation: {e}")))?;
        if o.len() != self.obs_dim {
            return Err(raise(
                py,
                Kind::Config,
                format!(
                    "observation has {} entries, expected shape ({},) for this task",
                    o.len(),
                    self.obs_dim
                ),
            ));
        }
        let mut v = [0f64; MAX_OBS];
        for (d, s) in v.iter_mut().zip(o) {
            *d = *s as f64;
        }
        let a = self.inner.act(&v[..o.len()]);
        Ok((a[0] as f32, a[1] as f32))
    }
}

/// Default configuration of a task as JSON.
#[pyfunction]
fn default_config_json(py: Python<'_>, task: &str) -> PyResult<String> {
    let kind = parse_task(py, task)?;
    Ok(serde_json::to_string(&EnvConfig::for_task(kind)).unwrap_or_default())
}

/// Validate overrides of a task's configuration and return the resolved JSON.
#[pyfunction]
#[pyo3(signature = (task, config_json=None))]
fn resolve_config_json(py: Python<'_>, task: &str, config_json: Option<&str>) -> PyResult<String> {
    let kind = parse_task(py, task)?;
    let cfg = EnvConfig::with_overrides(kind, parse_json(py, config_json)?)
        .map_err(|e| config_err(py, e))?;
    Ok(serde_json::to_string(&cfg).unwrap_or_default())
}

/// Parameters of a preset ("paper" or "free_flight"), optionally with a parameter file
/// (.toml/.json) applied over it, as JSON.
#[pyfunction]
#[pyo3(signature = (preset, path=None))]
fn params_json(py: Python<'_>, preset: &str, path: Option<std::path::PathBuf>) -> PyResult<String> {
    let mut p = Params::preset(preset).map_err(|e| config_err(py, e))?;
    if let Some(path) = path {
        p = p.overlay_file(&path).map_err(|e| config_err(py, e))?;
    }
    Ok(serde_json::to_string(&p).unwrap_or_default())
}

/// The seed paper's tethered study settings (`TetheredStudy::default`) as JSON: `offsets_mm`,
/// `speed`, `theta_a_deg`, `drive` (`{"frequency": Hz}` or `{"throttle": u}`), `cycles`, `settle`.
#[pyfunction]
fn tethered_study_defaults() -> String {
    serde_json::to_string(&TetheredStudy::default()).unwrap_or_default()
}

/// Tethered test bed: cycle means per offset and the last cycle sampled every 1° of crank
/// angle. Returns a list of (means_json, samples) with samples a dict of lists. `None` takes
/// the paper's setting (`tethered_study_defaults`).
#[pyfunction]
#[pyo3(signature = (offsets_mm=None, speed=None, theta_a_deg=None, frequency=None, throttle=None, cycles=None, settle=None, params_json=None))]
#[allow(clippy::too_many_arguments)]
fn tethered_study<'py>(
    py: Python<'py>,
    offsets_mm: Option<Vec<f64>>,
    speed: Option<f64>,
    theta_a_deg: Option<f64>,
    frequency: Option<f64>,
    throttle: Option<f64>,
    cycles: Option<usize>,
    settle: Option<f64>,
    params_json: Option<&str>,
) -> PyResult<Bound<'py, PyList>> {
    let base = Params::paper();
    let p = match params_json {
        Some(t) => base.overlay_json_str(t).map_err(|e| config_err(py, e))?,
        None => base,
    };
    let d = TetheredStudy::default();
    let drive = match (frequency, throttle) {
        (Some(_), Some(_)) => {
            return Err(raise(py, Kind::Config, "give frequency or throttle, not both"))
        }
        (_, Some(u)) => TetheredDrive::Throttle(u),
        (Some(f), None) => TetheredDrive::Frequency(f),
        (None, None) => d.drive,
    };
    let study = TetheredStudy {
        offsets_mm: offsets_mm.unwrap_or(d.offsets_mm),
        speed: speed.unwrap_or(d.speed),
        theta_a_deg: theta_a_deg.unwrap_or(d.theta_a_deg),
        drive,
        cycles: cycles.unwrap_or(d.cycles),
        settle: settle.unwrap_or(d.settle),
    };
    let results = py.detach(|| study.run(&p)).map_err(|e| config_err(py, e))?;
    let out = PyList::empty(py);
    for r in results {
        let (means, samples) = (r.means, r.samples);
        let s = PyDict::new(py);
        let q0 = samples[0].q1;
        s.set_item(
            "crank_deg",
            samples.iter().map(|x| 90.0 + (x.q1 - q0).to_degrees()).collect::<Vec<_>>(),
        )?;
        s.set_item("q4_deg", samples.iter().map(|x| x.q4.to_degrees()).collect::<Vec<_>>())?;
        s.set_item("q7_deg", samples.iter().map(|x| x.q7.to_degrees()).collect::<Vec<_>>())?;
        s.set_item("lift_right_n", samples.iter().map(|x| x.lift[0]).collect::<Vec<_>>())?;
        s.set_item("lift_left_n", samples.iter().map(|x| x.lift[1]).collect::<Vec<_>>())?;
        s.set_item("thrust_right_n", samples.iter().map(|x| x.thrust[0]).collect::<Vec<_>>())?;
        s.set_item("thrust_left_n", samples.iter().map(|x| x.thrust[1]).collect::<Vec<_>>())?;
        s.set_item("roll_moment_nm", samples.iter().map(|x| x.moment[0]).collect::<Vec<_>>())?;
        s.set_item("pitch_moment_nm", samples.iter().map(|x| x.moment[1]).collect::<Vec<_>>())?;
        s.set_item("yaw_moment_nm", samples.iter().map(|x| x.moment[2]).collect::<Vec<_>>())?;
        s.set_item("crank_torque_nm", samples.iter().map(|x| x.crank_torque).collect::<Vec<_>>())?;
        s.set_item("current_a", samples.iter().map(|x| x.current).collect::<Vec<_>>())?;
        out.append((serde_json::to_string(&means).unwrap_or_default(), s))?;
    }
    Ok(out)
}

/// Every registered environment id (`aifm_core::registry::ENV_SPECS`): dicts with `id`,
/// `task`, `version` and `max_episode_steps`, oldest version first per task.
#[pyfunction]
fn env_specs(py: Python<'_>) -> PyResult<Vec<Bound<'_, PyDict>>> {
    aifm_core::registry::ENV_SPECS
        .iter()
        .map(|s| {
            let d = PyDict::new(py);
            d.set_item("id", s.id)?;
            d.set_item("task", s.task.name())?;
            d.set_item("version", s.version)?;
            d.set_item("max_episode_steps", s.max_episode_steps)?;
            Ok(d)
        })
        .collect()
}

/// The compiled core's version.
#[pyfunction]
fn core_version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

/// SHA-256 (hex) of the Rust sources this extension was built from (see `build.rs`):
/// `aifm.checkout_source_hash(root)` computes the same from a checkout's files.
#[pyfunction]
fn built_source_hash() -> &'static str {
    env!("AIFM_SOURCE_HASH")
}

/// The module.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    m.add_function(wrap_pyfunction!(built_source_hash, m)?)?;
    m.add_class::<Env>()?;
    m.add_class::<Baseline>()?;
    m.add_class::<batch::BatchEnv>()?;
    m.add_class::<async_batch::AsyncBatchEnv>()?;
    m.add_class::<policy::MlpPolicy>()?;
    m.add_function(wrap_pyfunction!(batch::bench_batch, m)?)?;
    m.add_function(wrap_pyfunction!(default_config_json, m)?)?;
    m.add_function(wrap_pyfunction!(env_specs, m)?)?;
    m.add_function(wrap_pyfunction!(resolve_config_json, m)?)?;
    m.add_function(wrap_pyfunction!(params_json, m)?)?;
    m.add_function(wrap_pyfunction!(tethered_study, m)?)?;
    m.add_function(wrap_pyfunction!(tethered_study_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(core_version, m)?)?;
    m.add_class::<shm::ShmClient>()?;
    m.add_function(wrap_pyfunction!(shm::shm_serve, m)?)?;
    m.add_function(wrap_pyfunction!(shm::shm_cleanup, m)?)?;
    m.add_function(wrap_pyfunction!(shm::shm_protocol, m)?)?;
    Ok(())
}
