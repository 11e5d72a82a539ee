"""Episodes on fixed seeds: the runner every evaluation uses (local, during training, on Ray
actors) and the statistics of its results.

Episode ``k`` of an evaluation is reset with seed ``seed + k`` (default :data:`TEST_SEED` =
1 000 000, far from the training seeds, which start at the run's seed and then continue each
env's own stream), so the same seeds give the same numbers whatever else runs. Episodes are
stepped in batches of :class:`aifm.envs.vector.AifmVectorEnv` (bit-identical to single
environments) and the controller acts on the whole batch at once.

A controller (:class:`Controller`) is anything with ``start(n)`` (a new batch of ``n``
episodes begins) and ``act(obs) -> actions`` on ``(n, obs_dim)`` float32 observations
(:mod:`aifm.evaluation.controllers` has the baseline's and the policies').
"""

from __future__ import annotations

import contextlib
import importlib.util
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from gymnasium.vector import AutoresetMode

from .._errors import AifmError, ConfigError
from .._validate import SEED_MAX, check_int
from ..envs.env import AifmEnv
from ..envs.registry import env_id_of, task_of, versioned
from ..envs.vector import AifmVectorEnv

try:  # the progress bar is optional (plain lines without it)
    from tqdm import tqdm
except ImportError:  # pragma: no cover - tqdm comes with the train and ray extras
    tqdm = None

__all__ = [
    "POLICY_BLOCK",
    "TEST_SEED",
    "VALIDATION_SEED",
    "Controller",
    "Episode",
    "act_in_blocks",
    "check_eval_seeds",
    "is_signed_error",
    "progress_reporter",
    "replay",
    "run_episodes",
    "summarize",
    "torch_threads",
]

TEST_SEED = 1_000_000
"""First seed of ``aifm evaluate`` (held-out: training never resets with these seeds)."""
VALIDATION_SEED = 2_000_000
"""First seed of the periodic evaluations during training (best-model selection)."""

POLICY_BLOCK = 32
"""Rows per forward pass of a policy in evaluation: a BLAS matrix product gives different bits
for a row depending on how many rows it is computed with, so policies act in zero-padded
blocks of this size and an episode's actions do not depend on the batch it runs in
(:meth:`aifm.evaluation.controllers.PolicyController.act`)."""


def act_in_blocks(predict: Any, x: np.ndarray) -> np.ndarray:
    """``predict`` on zero-padded blocks of :data:`POLICY_BLOCK` rows of ``x``, as float32: a
    BLAS matrix product gives different bits for a row depending on how many rows it is
    computed with, so fixed-size blocks make each episode's actions independent of the batch
    it is evaluated in (local, distributed, any ``batch``)."""
    n, b = len(x), POLICY_BLOCK
    pad = (-n) % b
    if pad:
        x = np.concatenate([x, np.zeros((pad, *x.shape[1:]), dtype=x.dtype)])
    parts = [predict(x[s : s + b]) for s in range(0, n, b)]
    return np.asarray(np.concatenate(parts)[:n], dtype=np.float32)


class Controller(Protocol):
    """What :func:`run_episodes` drives: a batch policy with per-episode state."""

    name: str

    def start(self, n: int) -> None:
        """A new batch of ``n`` episodes starts (reset per-episode state)."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``(n, 2)`` in [-1, 1] for observations ``(n, obs_dim)``."""
        ...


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
        if tqdm is None:  # the bar is a nicety: plain lines without tqdm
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
    (0: chosen by the core, see :func:`aifm.envs.vector.check_num_threads`); results do not
    depend on it. ``progress``: a bar (True) or a callable
    ``(episodes done, total)``."""
    task = task_of(env_id)
    seeds = check_eval_seeds(seeds)
    batch = max(1, min(int(batch), len(seeds)))
    kwargs = versioned(env_id, dict(env_kwargs or {}), (env_kwargs or {}).get("config"))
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
            rec: dict[int, list[np.ndarray]] = {i: [] for i in range(n) if start + i in record_set}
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
                for i in map(int, np.flatnonzero(done)):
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
    "battery_current_a",
    "battery_voltage_v",
    "state_of_charge",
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
    env = AifmEnv(
        env_id_of(env_id),
        render_mode="rgb_array" if render else None,
        **dict(env_kwargs or {}),
    )
    frames: list[Any] = []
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


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run the block with torch on ``n`` CPU threads (restored afterwards; 0: leave torch's
    setting). One thread is fastest for these small networks and keeps the numbers
    independent of the machine's core count."""
    if n <= 0 or importlib.util.find_spec("torch") is None:  # no torch: no policy to run
        yield
        return
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(old)
