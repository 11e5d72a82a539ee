"""Deterministic evaluation of policies and of the classical baseline on fixed seeds.

Episode ``k`` of an evaluation is reset with seed ``seed + k`` (default
:data:`TEST_SEED` = 1 000 000, far from the training seeds, which start at the run's seed and
then continue each env's own stream), so the same seeds give the same numbers whatever else
runs. Episodes are stepped in batches of :class:`aifm.vector.AifmVectorEnv` (bit-identical to
single environments) and the controller acts on the whole batch at once.

A controller is anything with ``start(n)`` (a new batch of ``n`` episodes begins) and
``act(obs) -> actions`` on ``(n, obs_dim)`` float32 observations:

* :class:`BaselineController` — the task's comb-filtered PID (:class:`aifm.Baseline`), one
  instance per episode, reset at its start;
* :class:`PolicyController` — a stable-baselines3 model, deterministic actions, observations
  normalised with the run's saved ``VecNormalize`` statistics.

:func:`evaluate` writes ``evaluation.json`` (summary and every episode), ``evaluation.md`` (one
table, one column per controller), plots of one episode (trajectory, attitude, actions, forces;
tracking for the tethered task), the learning curve of a run and a GIF of the episode rendered
from ``render_mode="rgb_array"``.
"""

from __future__ import annotations

import contextlib
import json
import math
import pickle
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from .._errors import AifmError, ConfigError

__all__ = [
    "TEST_SEED",
    "VALIDATION_SEED",
    "POLICY_BLOCK",
    "Controller",
    "BaselineController",
    "PolicyController",
    "Episode",
    "run_episodes",
    "summarize",
    "replay",
    "load_run",
    "run_files",
    "make_controller",
    "evaluate",
    "markdown_table",
    "progress_reporter",
]

TEST_SEED = 1_000_000
"""First seed of ``aifm evaluate`` (held-out: training never resets with these seeds)."""
VALIDATION_SEED = 2_000_000
"""First seed of the periodic evaluations during training (best-model selection)."""

POLICY_BLOCK = 32
"""Rows per forward pass of a policy in evaluation (see :meth:`PolicyController.act`)."""

_BASELINE_NAMES = ("pid", "baseline")


class Controller(Protocol):
    """What :func:`run_episodes` drives: a batch policy with per-episode state."""

    name: str

    def start(self, n: int) -> None:
        """A new batch of ``n`` episodes starts (reset per-episode state)."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``(n, 2)`` in [-1, 1] for observations ``(n, obs_dim)``."""
        ...


class BaselineController:
    """The task's classical baseline (:class:`aifm.Baseline`, comb-filtered PID) as a batch
    controller: one controller per episode, each reset when its episode starts."""

    def __init__(self, env_id: str, env_kwargs: dict[str, Any] | None = None) -> None:
        from .. import AifmEnv, Baseline
        from ..envs.env import task_of

        self.name = "pid"
        self._proto = AifmEnv(task_of(env_id), **dict(env_kwargs or {}))
        self._make = lambda: Baseline(self._proto)
        self._ctl: list[Any] = []

    def start(self, n: int) -> None:
        self._ctl = [self._make() for _ in range(n)]
        for c in self._ctl:
            c.reset()

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.stack([c.act(o) for c, o in zip(self._ctl, obs, strict=True)])


class PolicyController:
    """A stable-baselines3 model acting deterministically.

    Args:
        model: the SB3 algorithm (``PPO``, ``SAC``...).
        obs_rms: ``(mean, var)`` of the observation normalisation, or None.
        clip_obs: clip of normalised observations (``VecNormalize.clip_obs``).
        epsilon: ``VecNormalize.epsilon``.
        name: label in reports.
    """

    def __init__(
        self,
        model: Any,
        obs_rms: tuple[np.ndarray, np.ndarray] | None = None,
        clip_obs: float = 10.0,
        epsilon: float = 1e-8,
        name: str = "policy",
    ) -> None:
        self.model = model
        self.obs_rms = obs_rms
        self.clip_obs = float(clip_obs)
        self.epsilon = float(epsilon)
        self.name = name

    @classmethod
    def from_vecnormalize(cls, model: Any, vecnorm: Any, name: str = "policy") -> PolicyController:
        """Take the normalisation of a ``VecNormalize`` (None: no normalisation). The
        statistics are copied, so later training does not change this controller."""
        if vecnorm is None or not getattr(vecnorm, "norm_obs", False):
            return cls(model, None, name=name)
        rms = (np.array(vecnorm.obs_rms.mean), np.array(vecnorm.obs_rms.var))
        return cls(model, rms, vecnorm.clip_obs, vecnorm.epsilon, name=name)

    def start(self, n: int) -> None:
        return None

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.obs_rms is None:
            return obs
        mean, var = self.obs_rms
        z = (obs - mean) / np.sqrt(var + self.epsilon)
        return np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic actions, computed in zero-padded blocks of :data:`POLICY_BLOCK` rows:
        a BLAS matrix product gives different bits for a row depending on how many rows it is
        computed with, so fixed-size blocks make each episode's actions independent of the
        batch it is evaluated in (local, distributed, any ``batch``)."""
        x = self.normalize(obs)
        n, b = len(x), POLICY_BLOCK
        pad = (-n) % b
        if pad:
            x = np.concatenate([x, np.zeros((pad, *x.shape[1:]), dtype=x.dtype)])
        parts = [self.model.predict(x[s : s + b], deterministic=True)[0] for s in range(0, n, b)]
        return np.asarray(np.concatenate(parts)[:n], dtype=np.float32)


@dataclass
class Episode:
    """One evaluated episode: its seed, return, length [steps], success, whether it was
    terminated (left the envelope or diverged) and the task metrics at its end."""

    seed: int
    ret: float
    length: int
    success: bool
    terminated: bool
    metrics: dict[str, float]
    actions: np.ndarray | None = field(default=None, repr=False)

    def to_json(self) -> dict[str, Any]:
        return {
            "seed": self.seed,
            "return": self.ret,
            "length": self.length,
            "success": self.success,
            "terminated": self.terminated,
            **{k: _finite_or_none(v) for k, v in self.metrics.items()},
        }


def _finite_or_none(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def progress_reporter(
    progress: bool | Callable[[int, int], None], total: int, desc: str = "evaluating"
) -> tuple[Any, Callable[[int], None]]:
    """``(bar, report)``: ``report(done)`` updates a tqdm bar (``progress=True``; plain lines
    without tqdm), calls ``progress(done, total)`` (a callable) or does nothing; close
    ``bar`` (None unless a tqdm bar) when done."""
    if callable(progress):
        cb = progress
        return None, lambda done: cb(done, total)
    if progress:
        try:
            from tqdm import tqdm
        except ImportError:  # the bar is a nicety: plain lines without tqdm
            return None, lambda done: print(f"  {done}/{total} episodes", flush=True)
        bar = tqdm(total=total, unit="episode", desc=desc, leave=False)
        state = {"n": 0}

        def report(done: int) -> None:
            bar.update(done - state["n"])
            state["n"] = done

        return bar, report
    return None, lambda done: None


def check_eval_seeds(seeds: Any) -> list[int]:
    """Evaluation seeds as Python ints: a non-empty sequence of integers (Python or numpy,
    not bool) in 0..=2**64-1, else :class:`ConfigError` naming the first bad one."""
    from ..envs.env import SEED_MAX, check_int

    if isinstance(seeds, (str, bytes, dict)) or not isinstance(seeds, Iterable):
        raise ConfigError(f"seeds = {seeds!r} must be a sequence of integers")
    out = [check_int(f"seeds[{i}]", s, 0, SEED_MAX) for i, s in enumerate(list(seeds))]
    if not out:
        raise ConfigError("no episodes to evaluate (episodes must be ≥ 1)")
    return out


def run_episodes(
    controller: Controller,
    env_id: str,
    seeds: Sequence[int],
    env_kwargs: dict[str, Any] | None = None,
    batch: int = 128,
    record: Sequence[int] = (),
    num_threads: int = 0,
    progress: bool | Callable[[int, int], None] = False,
) -> list[Episode]:
    """Roll out one episode per seed with ``controller`` (batches of ``batch`` episodes).

    ``record`` lists indices (into ``seeds``) whose action sequences are kept in
    :attr:`Episode.actions` (for :func:`replay`). Env stepping uses ``num_threads`` threads
    (0: chosen by the core, see :func:`aifm.vector.check_num_threads`); results do not
    depend on it. ``progress``: a bar (True) or a callable
    ``(episodes done, total)``."""
    from gymnasium.vector import AutoresetMode

    from ..envs.env import task_of
    from ..envs.vector import AifmVectorEnv

    task = task_of(env_id)
    seeds = check_eval_seeds(seeds)
    batch = max(1, min(int(batch), len(seeds)))
    kwargs = dict(env_kwargs or {})
    episodes: list[Episode] = []
    record_set = set(record)
    venv: AifmVectorEnv | None = None
    bar, report = progress_reporter(progress, len(seeds))
    try:
        for start in range(0, len(seeds), batch):
            chunk = seeds[start : start + batch]
            n = len(chunk)
            if venv is None or venv.num_envs != n:
                if venv is not None:
                    venv.close()
                venv = AifmVectorEnv(
                    task,
                    num_envs=n,
                    num_threads=num_threads,
                    autoreset_mode=AutoresetMode.NEXT_STEP,
                    **kwargs,
                )
            metric_names = venv.metric_names
            obs, _ = venv.reset(seed=list(chunk))
            controller.start(n)
            active = np.ones(n, dtype=bool)
            rets = np.zeros(n)
            lens = np.zeros(n, dtype=np.int64)
            result: list[Episode | None] = [None] * n
            rec = {i: [] for i in range(n) if start + i in record_set}
            while active.any():
                actions = np.asarray(controller.act(obs), dtype=np.float32)
                if actions.shape != (n, 2):
                    raise AifmError(f"controller returned actions of shape {actions.shape}")
                for i, lst in rec.items():
                    if active[i]:
                        lst.append(actions[i].copy())
                obs, rew, term, trunc, info = venv.step(actions)
                rets[active] += rew[active]
                lens[active] += 1
                done = (term | trunc) & active
                for i in np.flatnonzero(done):
                    metrics = {m: float(info[m][i]) for m in metric_names}
                    result[i] = Episode(
                        seed=chunk[i],
                        ret=float(rets[i]),
                        length=int(lens[i]),
                        success=bool(info["is_success"][i]),
                        terminated=bool(term[i]),
                        metrics=metrics,
                        actions=np.array(rec[i], dtype=np.float32) if i in rec else None,
                    )
                active &= ~done
                if done.any():
                    report(len(episodes) + n - int(active.sum()))
            episodes.extend(e for e in result if e is not None)
    finally:
        if bar is not None:
            bar.close()
        if venv is not None:
            venv.close()
    return episodes


def _stats(values: Sequence[float]) -> dict[str, float | int | None]:
    a = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64)
    if a.size == 0:
        return {"mean": None, "std": None, "median": None, "min": None, "max": None, "n": 0}
    return {
        "mean": float(a.mean()),
        "std": float(a.std()),
        "median": float(np.median(a)),
        "min": float(a.min()),
        "max": float(a.max()),
        "n": int(a.size),
    }


def is_signed_error(metric: str) -> bool:
    """A task metric that is a signed error (``final_heading_error_deg``), not a magnitude
    (``rmse_*``, ``max_*``)."""
    return "_error" in metric and not metric.startswith(("rmse_", "max_", "abs_"))


def summarize(episodes: Sequence[Episode]) -> dict[str, Any]:
    """Success rate, crash rate (terminated episodes: envelope exceeded or diverged), return
    and length statistics, and mean/std/median/min/max of every task metric (non-finite
    values left out; ``n`` counts the values used). Signed errors also get the statistics
    of their magnitude (``abs_<name>``). Settling and rise times are also given over the
    successful episodes only (``<name>_success``)."""
    n = len(episodes)
    out: dict[str, Any] = {
        "episodes": n,
        "success_rate": float(np.mean([e.success for e in episodes])) if n else 0.0,
        "crash_rate": float(np.mean([e.terminated for e in episodes])) if n else 0.0,
        "return": _stats([e.ret for e in episodes]),
        "length": _stats([float(e.length) for e in episodes]),
        "metrics": {},
    }
    names = list(episodes[0].metrics) if episodes else []
    for m in names:
        out["metrics"][m] = _stats([e.metrics[m] for e in episodes])
        if is_signed_error(m):  # a mean of signed errors lets +127° and −146° cancel
            out["metrics"][f"abs_{m}"] = _stats([abs(e.metrics[m]) for e in episodes])
        if m.endswith("_time_s") and m != "episode_time_s":
            out["metrics"][f"{m}_success"] = _stats([e.metrics[m] for e in episodes if e.success])
    return out


# ---------------------------------------------------------------------------- replay
_TRACE_SCALARS = (
    "time_s",
    "airspeed_m_s",
    "alpha_rad",
    "beta_rad",
    "roll_rad",
    "pitch_rad",
    "heading_rad",
    "frequency_hz",
    "offset_m",
    "offset_command_m",
    "throttle",
    "current_a",
    "battery_power_w",
    "energy_j",
    "roll_moment_nm",
    "yaw_moment_nm",
)


def replay(
    env_id: str,
    seed: int,
    actions: np.ndarray,
    env_kwargs: dict[str, Any] | None = None,
    render: bool = False,
    frame_stride: int = 4,
) -> tuple[dict[str, np.ndarray], list[np.ndarray]]:
    """Replay an episode (reset with ``seed``, then ``actions``) in one :class:`aifm.AifmEnv`
    and record its true state at every step (SI units, world frame z up). With ``render``,
    also every ``frame_stride``-th ``rgb_array`` frame. The replay is bit-identical to the
    evaluated episode (the batch equals single environments)."""
    from .. import AifmEnv
    from ..envs.env import task_of

    env = AifmEnv(
        task_of(env_id),
        render_mode="rgb_array" if render else None,
        **dict(env_kwargs or {}),
    )
    frames: list[np.ndarray] = []
    rows: list[dict[str, Any]] = []
    rewards: list[float] = []
    try:
        env.reset(seed=int(seed))
        rows.append(env.state())
        if render:
            frames.append(env.render())
        for k, a in enumerate(actions):
            _, r, te, tr, _ = env.step(np.asarray(a, dtype=np.float32))
            rewards.append(float(r))
            rows.append(env.state())
            if render and ((k + 1) % max(1, frame_stride) == 0 or te or tr):
                frames.append(env.render())
            if te or tr:
                break
    finally:
        env.close()
    trace: dict[str, np.ndarray] = {}
    for key in _TRACE_SCALARS:
        trace[key] = np.array([r.get(key, np.nan) for r in rows], dtype=np.float64)
    trace["position_m"] = np.array([r["position_m"] for r in rows], dtype=np.float64)
    trace["rates_body_rad_s"] = np.array([r["rates_body_rad_s"] for r in rows])
    for key in rows[0].get("cycle_mean", {}):
        trace[f"mean_{key}"] = np.array([r["cycle_mean"][key] for r in rows])
    for key in rows[0]:
        if key.startswith("target_"):
            trace[key] = np.array([r[key] for r in rows], dtype=np.float64)
    trace["action"] = np.vstack([np.full((1, 2), np.nan), np.asarray(actions, dtype=np.float64)])[
        : len(rows)
    ]
    trace["reward"] = np.concatenate([[np.nan], rewards])
    return trace, frames


# ----------------------------------------------------------------------- run loading
def _vecnormalize_name(model_name: str) -> str:
    """The statistics saved with a model: ``model.zip`` → ``vecnormalize.pkl``,
    ``best_model.zip`` → ``best_vecnormalize.pkl``, checkpoint ``model_N_steps.zip`` →
    ``model_vecnormalize_N_steps.pkl``."""
    stem = model_name.removesuffix(".zip")
    if stem == "model":
        return "vecnormalize.pkl"
    if stem == "best_model":
        return "best_vecnormalize.pkl"
    if stem.startswith("model_"):
        return "model_vecnormalize_" + stem[len("model_") :] + ".pkl"
    return stem + "_vecnormalize.pkl"


def run_files(run_dir: str | Path, which: str = "best") -> tuple[dict[str, Any], Path, Path | None]:
    """The files a run's controller is made of: its parsed ``config.yml``, the model file
    (``best``: ``best_model.zip`` if present, else the final one; ``final``: ``model.zip``;
    or a path to a ``.zip``) and its ``VecNormalize`` statistics file (None if the run did
    not normalise)."""
    from ..training.hyperparams import read_yaml

    rd = Path(run_dir)
    if not rd.is_dir():
        raise ConfigError(f"run folder {rd} does not exist")
    cfg_path = rd / "config.yml"
    if not cfg_path.exists():
        raise ConfigError(f"{rd} is not a run folder: it has no config.yml (made by aifm train)")
    cfg = read_yaml(cfg_path)
    for k in ("algo", "env_id"):
        if k not in cfg:
            raise ConfigError(f"{cfg_path} has no {k!r}")
    if which == "best":
        cands = [rd / "best_model.zip", rd / "model.zip"]
    elif which == "final":
        cands = [rd / "model.zip"]
    else:
        p = Path(which)
        cands = [p if p.is_absolute() or p.exists() else rd / p]
    model_path = next((c for c in cands if c.exists()), None)
    if model_path is None:
        raise ConfigError(
            f"{rd} holds no model ({', '.join(c.name for c in cands)}): has the training saved one?"
        )
    norm_path = None
    if cfg.get("hyperparams", {}).get("normalize"):
        norm_path = model_path.parent / _vecnormalize_name(model_path.name)
        if not norm_path.exists():
            raise ConfigError(
                f"{rd}: the run normalised observations but {norm_path.name} is missing"
            )
    return cfg, model_path, norm_path


def load_run(run_dir: str | Path, which: str = "best") -> tuple[dict[str, Any], Any, Any]:
    """Read a run folder (files as for :func:`run_files`): its configuration, the model and
    its ``VecNormalize`` statistics (None if the run did not normalise)."""
    from ..training.hyperparams import algo_class

    cfg, model_path, norm_path = run_files(run_dir, which)
    model = algo_class(cfg["algo"]).load(str(model_path), device="cpu")
    vecnorm = None
    if norm_path is not None:
        with open(norm_path, "rb") as f:
            vecnorm = pickle.load(f)
    cfg["_model_path"] = str(model_path)
    return cfg, model, vecnorm


def make_controller(
    spec: str | Path,
    env_id: str | None = None,
    env_kwargs: dict[str, Any] | None = None,
    model: str = "best",
) -> tuple[Controller, str, dict[str, Any], dict[str, Any]]:
    """A controller from ``"pid"`` (needs ``env_id``) or a run folder. Returns the controller,
    the env id, its env kwargs and a description (model path, algo...)."""
    s = str(spec)
    if s.lower() in _BASELINE_NAMES:
        if env_id is None:
            raise ConfigError("--controller pid needs --env (e.g. --env AIFM/Heading-v0)")
        ctl = BaselineController(env_id, env_kwargs)
        return ctl, env_id, dict(env_kwargs or {}), {"controller": "pid"}
    if not Path(s).is_dir():
        raise ConfigError(
            f"controller {s!r} is neither 'pid' nor a run folder ({s} does not exist)"
        )
    if is_rllib_run(s):
        try:
            from ..training.rllib import load_controller
        except ImportError as e:
            raise ConfigError(f"{s} is an RLlib run: {e}") from e
        ctl, cfg = load_controller(s)
        kw = dict(cfg.get("env_config") or {})
        desc = {"controller": ctl.name, "run": s, "model": "rllib checkpoint"}
    else:
        cfg, mdl, vecnorm = load_run(s, model)
        kw = dict(cfg.get("hyperparams", {}).get("env_kwargs") or {})
        ctl = PolicyController.from_vecnormalize(mdl, vecnorm, name=cfg["algo"])
        desc = {"controller": cfg["algo"], "run": s, "model": cfg["_model_path"]}
    run_env = cfg["env_id"]
    if env_id is not None and env_id != run_env:
        raise ConfigError(f"run {s} was trained on {run_env}, not {env_id}")
    if env_kwargs:
        kw.update(env_kwargs)
    return ctl, run_env, kw, desc


def is_rllib_run(run_dir: str | Path) -> bool:
    """Whether ``run_dir`` was written by ``aifm rllib`` (its config says framework rllib)."""
    from ..training.hyperparams import read_yaml

    cfg = Path(run_dir) / "config.yml"
    return cfg.is_file() and read_yaml(cfg).get("framework") == "rllib"


# ----------------------------------------------------------------------------- report
_LABELS = {
    "success_rate": ("success rate", "%"),
    "crash_rate": ("crash rate", "%"),
}


def _unit(name: str) -> str:
    for suf, u in (
        ("_deg", "°"),
        ("_m_s", "m/s"),
        ("_s", "s"),
        ("_hz", "Hz"),
        ("_nm", "N m"),
        ("_j", "J"),
        ("_m", "m"),
    ):
        if name.endswith(suf):
            return u
    return ""


def _fmt(v: float | None, digits: int = 3) -> str:
    if v is None:
        return "–"
    if v != 0 and (abs(v) < 1e-2 or abs(v) >= 1e4):
        return f"{v:.2e}"
    if abs(v) >= 10**digits:  # 1000, not 1e+03
        return f"{v:.0f}"
    return f"{v:.{digits}g}"


def _mean_std(st: dict[str, Any]) -> str:
    """``mean ± std``; a spread at rounding level (20 s ± 3.6e-15) is written 0."""
    mean, std = st["mean"], st["std"]
    if mean is not None and std is not None and std <= 1e-9 * abs(mean):
        std = 0.0
    return f"{_fmt(mean)} ± {_fmt(std)}"


def markdown_table(summaries: dict[str, dict[str, Any]], title: str = "") -> str:
    """One Markdown table: a row per quantity, a column per controller (mean ± std)."""
    names = list(summaries)
    lines = []
    if title:
        lines += [f"### {title}", ""]
    lines.append("| quantity | " + " | ".join(names) + " |")
    lines.append("|---|" + "---|" * len(names))

    def row(label: str, cells: list[str]) -> None:
        lines.append(f"| {label} | " + " | ".join(cells) + " |")

    row("episodes", [str(summaries[n]["episodes"]) for n in names])
    for key, (label, _) in _LABELS.items():
        row(f"{label} [%]", [f"{100 * summaries[n][key]:.1f}" for n in names])
    for key, label in (("return", "return"), ("length", "length [steps]")):
        row(
            label,
            [_mean_std(summaries[n][key]) for n in names],
        )
    metrics = list(summaries[names[0]]["metrics"]) if names else []
    for m in metrics:
        if f"abs_{m}" in metrics or m == "crashed":
            continue  # the magnitude's row, the crash-rate row stand for these (in the JSON)
        u = _unit(m.removesuffix("_success"))
        label = m.replace("_success", " (successful episodes)")
        if m.startswith("abs_"):
            label = f"\\|{m.removeprefix('abs_')}\\|"
        cells = []
        for n in names:
            st = summaries[n]["metrics"].get(m, {})
            if st.get("mean") is None:
                cells.append("–")
            else:
                cells.append(_mean_std(st))
        row(f"{label}" + (f" [{u}]" if u else ""), cells)
    return "\n".join(lines) + "\n"


def _versions() -> dict[str, str]:
    import platform

    from .. import __version__, _core
    from ..training.train import core_sha256

    out = {"aifm": __version__, "core": _core.core_version(), "python": platform.python_version()}
    out["core_sha256"] = core_sha256() or ""
    for mod in ("numpy", "gymnasium", "stable_baselines3", "torch"):
        try:
            out[mod] = __import__(mod).__version__
        except ImportError:  # pragma: no cover
            pass
    return out


def evaluate(
    run_dir: str | Path | None = None,
    controller: str | None = None,
    env_id: str | None = None,
    episodes: int = 100,
    seed: int = TEST_SEED,
    compare: Sequence[str] = (),
    out: str | Path | None = None,
    model: str = "best",
    env_kwargs: dict[str, Any] | None = None,
    plots: bool = True,
    video: bool = True,
    trace_episode: int = 0,
    frame_stride: int = 4,
    batch: int = 128,
    num_threads: int = 0,
    torch_threads: int = 1,
    quiet: bool = True,
    ray_address: str | None = None,
    ray_actors: int | None = None,
) -> dict[str, Any]:
    """Evaluate a run (``run_dir``) or a controller (``controller="pid"`` with ``env_id``) on
    ``episodes`` episodes with seeds ``seed, seed + 1, ...``, optionally with the controllers
    of ``compare`` (``"pid"`` or other run folders) on the same seeds.

    Writes under ``out`` (default ``RUN_DIR/eval`` or ``runs/eval/<controller>_<env>``):
    ``evaluation.json``, ``evaluation.md``, plots (PNG) and ``episode.gif``. Returns the report
    (the content of ``evaluation.json`` plus ``"files"``).

    ``torch_threads`` (default 1; 0 keeps torch's setting) is used for the policy's forward
    passes and restored afterwards: one thread is fastest for these small networks and keeps
    the numbers independent of the machine's core count.

    ``ray_address`` runs the episodes on Ray actors (:mod:`aifm.ray`, ``pip install
    'aifm[ray]'``): ``"local"`` joins the cluster of ``RAY_ADDRESS`` or starts a local one,
    anything else is an address (``"auto"``, ``"ray://host:10001"``); ``ray_actors`` actors
    (default one per CPU), in chunks of about ``episodes / (2 actors)`` seeds (``batch`` is for
    local runs; ``num_threads`` too, and ``ray_actors`` without ``ray_address`` or
    ``num_threads`` with it is a :class:`ConfigError`). The episodes are the local ones bit for
    bit."""
    with _torch_threads(torch_threads):
        return _evaluate(
            run_dir, controller, env_id, episodes, seed, compare, out, model, env_kwargs,
            plots, video, trace_episode, frame_stride, batch, num_threads, quiet,
            ray_address, ray_actors, torch_threads,
        )  # fmt: skip


def check_ray_options(
    ray_address: str | None,
    ray_actors: int | None,
    num_threads: int,
    names: tuple[str, str, str] = ("ray_address", "ray_actors", "num_threads"),
) -> None:
    """Refuse options that would be ignored: actors without Ray, local threads with Ray.
    ``names`` are what the caller calls them (the CLI passes its flags)."""
    address, actors, threads = names
    if ray_actors is not None and ray_address is None:
        raise ConfigError(f"{actors} needs {address} (without it the episodes run here)")
    if num_threads and ray_address is not None:
        raise ConfigError(
            f"{threads} sets the threads of a local evaluation; with {address} each actor "
            f"steps on one thread: set the number of actors with {actors}"
        )


@contextlib.contextmanager
def _torch_threads(n: int) -> Iterator[None]:
    if n <= 0:
        yield
        return
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(old)


def _evaluate(
    run_dir: str | Path | None,
    controller: str | None,
    env_id: str | None,
    episodes: int,
    seed: int,
    compare: Sequence[str],
    out: str | Path | None,
    model: str,
    env_kwargs: dict[str, Any] | None,
    plots: bool,
    video: bool,
    trace_episode: int,
    frame_stride: int,
    batch: int,
    num_threads: int,
    quiet: bool,
    ray_address: str | None = None,
    ray_actors: int | None = None,
    torch_threads: int = 1,
) -> dict[str, Any]:
    if run_dir is None and controller is None:
        raise ConfigError("give a run folder or --controller pid")
    if run_dir is not None and controller is not None:
        raise ConfigError("give either a run folder or --controller, not both")
    if not isinstance(episodes, int) or episodes < 1:
        raise ConfigError(f"episodes = {episodes!r} must be a positive integer")
    if not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed = {seed!r} must be a non-negative integer")
    if not 0 <= trace_episode < episodes:
        raise ConfigError(f"trace episode {trace_episode} is not in 0..{episodes - 1}")
    check_ray_options(ray_address, ray_actors, num_threads)
    primary = str(run_dir) if run_dir is not None else str(controller)
    ctl, eid, kw, desc = make_controller(primary, env_id, env_kwargs, model)
    controllers: list[tuple[Controller, dict[str, Any]]] = [(ctl, desc)]
    specs = [primary, *compare]
    for c in compare:
        other, oeid, _, odesc = make_controller(c, eid, kw, model)
        if oeid != eid:
            raise ConfigError(f"cannot compare {c} (trained on {oeid}) on {eid}")
        controllers.append((other, odesc))
    with _episode_runner(ray_address, ray_actors, num_threads, torch_threads, quiet) as (
        runner,
        where,
    ):
        return _evaluate_controllers(
            controllers, specs, runner, where, eid, kw, episodes, seed, out, run_dir, model,
            plots, video, trace_episode, frame_stride, batch, quiet,
        )  # fmt: skip


@contextlib.contextmanager
def _episode_runner(
    ray_address: str | None,
    ray_actors: int | None,
    num_threads: int,
    torch_threads: int,
    quiet: bool,
) -> Iterator[tuple[Callable[..., list[Episode]], dict[str, Any]]]:
    """``runner(controller, spec, env_id, seeds, env_kwargs, batch, record, model)`` for
    local or Ray execution, and a description of where episodes run (for the report)."""
    if ray_address is None:

        def local(ctl: Controller, spec: str, eid: str, seeds: list[int], kw: dict[str, Any],
                  batch: int, record: list[int], model: str) -> list[Episode]:  # fmt: skip
            return run_episodes(ctl, eid, seeds, kw, batch=batch, record=record,
                                num_threads=num_threads, progress=not quiet)  # fmt: skip

        yield local, {"backend": "local"}
        return
    try:
        from ..ray import DistributedEvaluator
    except ImportError as e:
        raise ConfigError(str(e)) from e
    address = None if ray_address in ("", "local") else ray_address
    with DistributedEvaluator(ray_actors, torch_threads=torch_threads, address=address) as pool:
        where: dict[str, Any] = {"backend": "ray", "actors": pool.num_actors}

        def remote(ctl: Controller, spec: str, eid: str, seeds: list[int], kw: dict[str, Any],
                   batch: int, record: list[int], model: str) -> list[Episode]:  # fmt: skip
            eps = pool.run(spec, eid, seeds, kw, record=record, model=model, progress=not quiet)
            where["replaced_actors"] = pool.replaced
            return eps

        yield remote, where


def _evaluate_controllers(
    controllers: list[tuple[Controller, dict[str, Any]]],
    specs: list[str],
    runner: Callable[..., list[Episode]],
    where: dict[str, Any],
    eid: str,
    kw: dict[str, Any],
    episodes: int,
    seed: int,
    out: str | Path | None,
    run_dir: str | Path | None,
    model: str,
    plots: bool,
    video: bool,
    trace_episode: int,
    frame_stride: int,
    batch: int,
    quiet: bool,
) -> dict[str, Any]:
    seeds = list(range(seed, seed + episodes))
    labels: list[str] = []
    for c, _ in controllers:
        name = c.name
        k = 2
        while name in labels:
            name = f"{c.name}_{k}"
            k += 1
        labels.append(name)
    if out is None:
        if run_dir is not None:
            out = Path(run_dir) / "eval"
        else:
            out = Path("runs") / "eval" / f"{labels[0]}_{eid.replace('/', '-')}"
    outp = Path(out)
    outp.mkdir(parents=True, exist_ok=True)
    summaries: dict[str, dict[str, Any]] = {}
    per_episode: dict[str, list[dict[str, Any]]] = {}
    traces: dict[str, dict[str, np.ndarray]] = {}
    frames: list[np.ndarray] = []
    timing: dict[str, float] = {}
    for (c, d), spec, label in zip(controllers, specs, labels, strict=True):
        if not quiet and model == "best" and Path(str(d.get("model", ""))).name == "model.zip":
            print(f"{label}: {d['run']} has no best_model.zip (trained without evaluations): "
                  "evaluating its final model.zip")  # fmt: skip
        t0 = time.perf_counter()
        eps = runner(c, spec, eid, seeds, kw, batch, [trace_episode], model)
        timing[label] = time.perf_counter() - t0
        summaries[label] = summarize(eps)
        per_episode[label] = [e.to_json() for e in eps]
        if not quiet:
            s = summaries[label]
            print(
                f"{label}: success {100 * s['success_rate']:.1f} %, crash "
                f"{100 * s['crash_rate']:.1f} %, return {s['return']['mean']:.1f} "
                f"({episodes} episodes, {timing[label]:.1f} s)"
            )
        if plots or video:
            ep = eps[trace_episode]
            assert ep.actions is not None
            want_frames = video and label == labels[0]
            try:
                tr, fr = replay(
                    eid, ep.seed, ep.actions, kw, render=want_frames, frame_stride=frame_stride
                )
            except (ImportError, AttributeError, NotImplementedError) as e:
                # the renderer is optional: plots still come from a replay without frames
                if not quiet:
                    print(f"rendering unavailable ({e}); no GIF")
                tr, fr = replay(eid, ep.seed, ep.actions, kw, render=False)
            traces[label] = tr
            if want_frames:
                frames = fr
    from ..envs.env import task_of

    task = task_of(eid)
    report: dict[str, Any] = {
        "env_id": eid,
        "task": task,
        "episodes": episodes,
        "seeds": [seeds[0], seeds[-1]],
        "env_kwargs": kw,
        "controllers": {lab: d for lab, (_, d) in zip(labels, controllers, strict=True)},
        "summary": summaries,
        "per_episode": per_episode,
        "trace_episode": {"index": trace_episode, "seed": seeds[trace_episode]},
        "wall_time_s": timing,
        "execution": where,
        "versions": _versions(),
    }
    files: list[str] = []
    title = f"{eid}: {episodes} episodes, seeds {seeds[0]}..{seeds[-1]}"
    md = markdown_table(summaries, title)
    (outp / "evaluation.md").write_text(md)
    files.append(str(outp / "evaluation.md"))
    with open(outp / "evaluation.json", "w") as f:
        json.dump(report, f, indent=1, allow_nan=False)
    files.append(str(outp / "evaluation.json"))
    if plots:
        from ..viz import plots as P

        files += [str(p) for p in P.episode_plots(traces, task, outp, seeds[trace_episode])]
        if run_dir is not None:
            lc = P.learning_curve(Path(run_dir), outp / "learning_curve.png")
            if lc is not None:
                files.append(str(lc))
    if video and frames:
        from ..viz import plots as P

        tt = traces[labels[0]]["time_s"]
        dt = float(tt[1] - tt[0]) if len(tt) > 1 else 0.02
        fps = 1.0 / (dt * max(1, frame_stride))
        files.append(str(P.save_gif(frames, outp / "episode.gif", fps)))
    report["files"] = files
    if not quiet:
        print(md)
        print(f"report written to {outp}")
    return report
