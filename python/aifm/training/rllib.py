"""RLlib (new API stack) on the aifm envs: configuration from YAML, training, evaluation.

The envs need no adapter: RLlib's ``SingleAgentEnvRunner`` builds its envs with
``gymnasium.make_vec(id, num_envs, vectorization_mode="vector_entry_point")``, which for the
aifm ids is the native Rust batch :class:`aifm.envs.vector.AifmVectorEnv` (the id is given as
``"aifm:AIFM/Heading-v0"`` so every env-runner process imports aifm and registers them).

Config files (``training_configs/rllib_ppo.yml``) hold one entry per env id plus ``default``;
an entry has the sections of ``AlgorithmConfig`` — ``env_runners``, ``training``,
``rl_module``, ``learners``, ``resources`` — each passed as keyword arguments to the method
of that name, and ``env_config`` (aifm env kwargs), ``stop`` (``timesteps`` or
``iterations``), ``seed`` and ``normalize`` (RLlib's ``MeanStdFilter`` on the observations;
its final statistics are saved as ``obs_stats.npz`` and used by the evaluation). Runs on
the Ray back end (:mod:`aifm.ray`); Ray is imported at the top of this module. Unknown
sections or keywords are errors naming them.

:func:`train` writes a run folder: ``config.yml`` (the resolved entry), ``progress.csv`` (one
row per iteration), ``checkpoint/`` (``Algorithm.save_to_path``) and the evaluation of the
final policy against the PID baseline on the held-out seeds (``evaluation.json``/``.md``, as
``aifm evaluate``) and ``summary.json`` (steps, wall time, throughput, success rates), with
:class:`aifm.evaluation.rllib.RLModuleController` acting deterministically (the mean of
the Gaussian, clipped to [-1, 1]: RLlib's env runner maps actions to the bounds the same way
for these [-1, 1] bounds, up to rounding).
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.connectors.env_to_module import MeanStdFilter

from .. import _core
from .._errors import ConfigError
from ..config import build_overrides, to_json
from ..envs.registry import ENV_SPECS, env_id_of, task_of, versioned
from ..evaluation.controllers import BaselineController
from ..evaluation.episodes import TEST_SEED, run_episodes, summarize, torch_threads
from ..evaluation.report import markdown_table
from ..evaluation.rllib import RLModuleController
from ..ray.cluster import init
from ..runs import read_yaml
from .hyperparams import config_dir

__all__ = [
    "DEFAULT_CONFIG",
    "build_config",
    "lint_file",
    "read_entry",
    "train",
]

DEFAULT_CONFIG = "rllib_ppo.yml"
"""File name of the shipped RLlib PPO configuration in ``training_configs/``."""

SECTIONS = ("env_runners", "training", "rl_module", "learners", "resources")
"""Entry sections passed to the ``AlgorithmConfig`` method of the same name."""
_PLAIN = ("algo", "env_config", "stop", "seed", "normalize")
_FORCED_RUNNER: dict[str, Any] = {"gym_env_vectorize_mode": "vector_entry_point"}


def _default_path() -> Path:
    return config_dir() / DEFAULT_CONFIG


def _env_id(env: str) -> str:
    """The env id of an env id or task name (``"heading"`` → ``"AIFM/Heading-v0"``), as
    everywhere in aifm; else aifm's ConfigError listing both."""
    return env_id_of(env)


def read_entry(env_id: str, path: str | Path | None = None) -> dict[str, Any]:
    """The entry of ``env_id`` (an env id or task name; else ``default``) of an RLlib config
    file, checked."""
    p = Path(path) if path is not None else _default_path()
    data = read_yaml(p)
    known = set(ENV_SPECS) | {"default"}
    for key in data:
        if key not in known:
            raise ConfigError(
                f"{p}: top-level key {key!r} is not an environment id nor 'default' "
                f"(expected {', '.join(sorted(known))})"
            )
    env_id = _env_id(env_id)
    entry = data.get(env_id, data.get("default"))
    if not isinstance(entry, dict):
        raise ConfigError(f"{p} has no entry for {env_id} and no default")
    _check_entry(entry, f"{p.name}:{env_id if env_id in data else 'default'}")
    return dict(entry)


def _check_entry(entry: dict[str, Any], where: str) -> None:
    for key, val in entry.items():
        if key not in SECTIONS and key not in _PLAIN:
            raise ConfigError(
                f"{where}: unknown key {key!r} (expected {', '.join((*_PLAIN, *SECTIONS))})"
            )
        if key in (*SECTIONS, "env_config", "stop") and not isinstance(val, dict):
            raise ConfigError(f"{where}: {key} must be a mapping, got {type(val).__name__}")
    if not isinstance(entry.get("normalize", False), bool):
        raise ConfigError(f"{where}: normalize must be true or false")
    algo = str(entry.get("algo", "PPO"))
    if algo.upper() != "PPO":
        raise ConfigError(f"{where}: algo {algo!r} is not supported (PPO)")
    stop = entry.get("stop", {})
    bad = set(stop) - {"timesteps", "iterations"}
    if bad:
        raise ConfigError(f"{where}: stop has unknown key(s) {sorted(bad)}")
    forced = set(entry.get("env_runners", {})) & set(_FORCED_RUNNER)
    if forced:
        raise ConfigError(f"{where}: env_runners.{forced.pop()} is set by aifm (native vector env)")


def build_config(
    env_id: str,
    entry: dict[str, Any],
    seed: int | None = None,
    env_config: dict[str, Any] | None = None,
) -> Any:
    """The ``PPOConfig`` of an entry (see :func:`read_entry`) for ``env_id`` (an env id or
    task name); ``env_config`` overrides the entry's env kwargs, ``seed`` its seed. Validated
    by RLlib; errors name the section."""
    env_id = _env_id(env_id)
    _check_entry(entry, env_id)
    env_kw = {**entry.get("env_config", {}), **(env_config or {})}
    # aifm's own errors, naming the key, here rather than in an env runner
    _core.Env(task_of(env_id), to_json(build_overrides(**versioned(env_id, env_kw))))
    cfg = PPOConfig().api_stack(
        enable_rl_module_and_learner=True, enable_env_runner_and_connector_v2=True
    )
    cfg = cfg.environment(f"aifm:{env_id}", env_config=env_kw)
    cfg = cfg.env_runners(**_FORCED_RUNNER)
    for section in SECTIONS:
        kwargs = dict(entry.get(section, {}))
        if not kwargs:
            continue
        try:
            cfg = getattr(cfg, section)(**kwargs)
        except TypeError as e:
            raise ConfigError(f"{env_id}: section {section}: {e}") from e
    if entry.get("normalize", False):
        cfg = cfg.env_runners(env_to_module_connector=mean_std_filter)
    s = entry.get("seed", 0) if seed is None else seed
    cfg = cfg.debugging(seed=int(s))
    try:
        cfg.validate()
    except (ValueError, TypeError) as e:
        raise ConfigError(f"{env_id}: RLlib rejects the configuration: {e}") from e
    return cfg


def lint_file(path: str | Path) -> list[str]:
    """Check every entry of an RLlib config file: its structure, aifm's env kwargs and
    RLlib's validation of the built config. Returns the checked top-level keys."""
    p = Path(path)
    data = read_yaml(p)
    for key, entry in data.items():
        env_id = "AIFM/Heading-v0" if key == "default" else key
        if key != "default":
            read_entry(key, p)  # the top-level keys and this entry's structure
        if not isinstance(entry, dict):
            raise ConfigError(f"{p.name}:{key}: the entry must be a mapping")
        _check_entry(entry, f"{p.name}:{key}")
        build_config(env_id, entry)
    return list(data)


def mean_std_filter(env: Any, spaces: Any = None, device: Any = None) -> Any:
    """The env-to-module connector of ``normalize: true``: RLlib's ``MeanStdFilter``
    (running mean and std of the observations, clipped at 10)."""
    return MeanStdFilter()


def _runner_obs_stats(runner: Any) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(mean, std, clip) of an env runner's ``MeanStdFilter`` (None without one)."""
    for piece in getattr(runner._env_to_module, "connectors", []):
        if isinstance(piece, MeanStdFilter) and piece._filters:
            f = next(iter(piece._filters.values()))
            rs = f.running_stats
            return np.array(rs.mean, dtype=np.float64), np.array(rs.std), float(f.clip or 0.0)
    return None


def obs_stats(algo: Any) -> tuple[np.ndarray, np.ndarray, float] | None:
    """The observation statistics the policy was trained with (those of the first env
    runner, which RLlib synchronises after every iteration), or None."""
    group = algo.env_runner_group
    remote = group.num_remote_env_runners() > 0
    stats = group.foreach_env_runner(_runner_obs_stats, local_env_runner=not remote)
    return stats[0] if stats else None


def _metric(result: dict[str, Any], *path: str) -> float:
    cur: Any = result
    for p in path:
        if not isinstance(cur, dict) or p not in cur:
            return math.nan
        cur = cur[p]
    try:
        return float(cur)
    except (TypeError, ValueError):
        return math.nan


def train(
    env_id: str = "AIFM/Heading-v0",
    config_file: str | Path | None = None,
    out: str | Path | None = None,
    timesteps: int | None = None,
    iterations: int | None = None,
    seed: int | None = None,
    env_config: dict[str, Any] | None = None,
    eval_episodes: int = 100,
    address: str | None = None,
    progress: bool = True,
    force: bool = False,
) -> dict[str, Any]:
    """Train RLlib PPO on ``env_id`` (an env id or task name) with the entry of
    ``config_file`` (default the shipped ``training_configs/rllib_ppo.yml``) until
    ``timesteps`` env steps or ``iterations`` (default: the entry's ``stop``), then evaluate
    the final policy and the PID baseline on ``eval_episodes`` held-out seeds (0: no
    evaluation). Returns a summary (also in ``summary.json`` of the run folder)."""
    env_id = _env_id(env_id)
    entry = read_entry(env_id, config_file)
    stop = dict(entry.get("stop", {}))
    if timesteps is not None:
        stop = {"timesteps": int(timesteps)}
    if iterations is not None:
        stop = {"iterations": int(iterations)}
    if not stop:
        raise ConfigError("no stop criterion: give timesteps or iterations")
    for k, v in stop.items():
        if not isinstance(v, (int, float)) or v < 1:
            raise ConfigError(f"stop.{k} = {v!r} must be a positive number")
    if not isinstance(eval_episodes, int) or eval_episodes < 0:
        raise ConfigError(f"eval_episodes = {eval_episodes!r} must be a non-negative integer")
    cfg = build_config(env_id, entry, seed, env_config)
    outp = Path(out) if out is not None else Path("runs") / "rllib_ppo" / env_id.replace("/", "-")
    if outp.exists() and any(outp.iterdir()) and not force:
        raise ConfigError(f"{outp} exists and is not empty (use force=True / --force)")
    # Ray and the algorithm first: a set-up that fails (a wrong address, no room for the env
    # runners) leaves no half-written run folder, and --force keeps the old run until then
    init(address)
    algo = cfg.build_algo()
    try:
        if outp.exists() and any(outp.iterdir()):
            shutil.rmtree(outp)
        outp.mkdir(parents=True, exist_ok=True)
        resolved = {**entry, "stop": stop, "seed": cfg.seed, "env_id": env_id}
        (outp / "config.yml").write_text(yaml.safe_dump({"framework": "rllib", **resolved}))
        summary = _train_and_evaluate(
            algo, env_id, entry, env_config, stop, outp, eval_episodes, progress
        )
    finally:
        algo.stop()  # also on errors and Ctrl-C: the env runners release their CPUs
        with contextlib.suppress(OSError):  # RLlib's own log folder in ~/ray_results: unused
            os.rmdir(algo.logdir)  # (removed only when empty)
    if not math.isfinite(summary["env_steps_per_s"]):
        summary["env_steps_per_s"] = None
    with open(outp / "summary.json", "w") as f:
        json.dump(summary, f, indent=1, allow_nan=False)
    return summary


def _train_and_evaluate(
    algo: Any,
    env_id: str,
    entry: dict[str, Any],
    env_config: dict[str, Any] | None,
    stop: dict[str, Any],
    outp: Path,
    eval_episodes: int,
    progress: bool,
) -> dict[str, Any]:

    bar = None
    if progress:
        try:
            from tqdm import tqdm  # the bar is optional

            total = stop.get("timesteps", stop.get("iterations", 0))
            bar = tqdm(total=int(total), unit="step" if "timesteps" in stop else "iter")
        except ImportError:
            bar = None
    log = _CsvLog(outp / "progress.csv")
    t0 = time.perf_counter()
    steps, it = 0, 0
    try:
        while True:
            r = algo.train()
            it += 1
            new_steps = int(_metric(r, "num_env_steps_sampled_lifetime") or 0)
            row = {
                "iteration": it,
                "timesteps": new_steps,
                "time_s": time.perf_counter() - t0,
                "episode_return_mean": _metric(r, "env_runners", "episode_return_mean"),
                "episode_len_mean": _metric(r, "env_runners", "episode_len_mean"),
            }
            log.write(row)
            if bar is not None:
                bar.update(new_steps - steps if "timesteps" in stop else 1)
                bar.set_postfix(ret=f"{row['episode_return_mean']:.1f}")
            steps = new_steps
            if steps >= stop.get("timesteps", math.inf) or it >= stop.get("iterations", math.inf):
                break
        ckpt = outp / "checkpoint"
        algo.save_to_path(str(ckpt.resolve()))
        module = algo.get_module()
        stats = obs_stats(algo)
        if stats is not None:
            np.savez(outp / "obs_stats.npz", mean=stats[0], std=stats[1], clip=stats[2])
    finally:
        if bar is not None:
            bar.close()
        log.close()
    wall = time.perf_counter() - t0
    summary: dict[str, Any] = {
        "env_id": env_id,
        "iterations": it,
        "timesteps": steps,
        "wall_time_s": wall,
        "env_steps_per_s": steps / wall if wall > 0 else math.nan,
        "checkpoint": str(ckpt),
    }
    if eval_episodes:
        seeds = list(range(TEST_SEED, TEST_SEED + eval_episodes))
        kw = dict(entry.get("env_config", {}), **(env_config or {}))
        ctls = (RLModuleController(module, stats), BaselineController(env_id, kw))
        with torch_threads(1):  # as aifm evaluate: the same numbers
            sums = {c.name: summarize(run_episodes(c, env_id, seeds, kw)) for c in ctls}
        summary["evaluation"] = sums
        md = markdown_table(sums, f"{env_id}: {eval_episodes} episodes, seeds {seeds[0]}..")
        (outp / "evaluation.md").write_text(md)
        with open(outp / "evaluation.json", "w") as f:
            report = {"env_id": env_id, "seeds": [seeds[0], seeds[-1]], "summary": sums}
            json.dump(report, f, indent=1, allow_nan=False)
    return summary


class _CsvLog:
    """``progress.csv``, one row per iteration, flushed as it goes."""

    def __init__(self, path: Path) -> None:
        self._f = open(path, "w", newline="")
        self._w: csv.DictWriter[str] | None = None

    def write(self, row: dict[str, float]) -> None:
        if self._w is None:
            self._w = csv.DictWriter(self._f, fieldnames=list(row))
            self._w.writeheader()
        self._w.writerow(row)
        self._f.flush()

    def close(self) -> None:
        self._f.close()
