"""Training runs: ``aifm train`` and :func:`train`.

A run reads one entry of ``training_configs/<algo>.yml`` (see :mod:`aifm.configs`), trains a
stable-baselines3 model on the native batch :class:`aifm.sb3.AifmVecEnv` (under
``VecMonitor``, then ``VecNormalize`` if configured) and writes a run folder, by default
``runs/<algo>/<env>_<n>/`` (``AIFM/Heading-v0`` → ``AIFM-Heading-v0``):

==========================  ===============================================================
``config.yml``              algorithm, env id, the resolved entry (sorted), seed, source file
``args.yml``                the arguments of the run (sorted)
``command.txt``             the command line that reproduces it
``versions.yml``            aifm, core, Python and library versions, git commit (and whether
                            the tree had local changes), hash of the resolved env config
``env_config.json``         the fully resolved environment configuration
``model.zip``               the final model (also written on Ctrl-C / SIGTERM)
``vecnormalize.pkl``        its ``VecNormalize`` statistics (if normalising)
``best_model.zip``          the best model on the validation seeds, and
``best_vecnormalize.pkl``   the statistics it was evaluated with
``checkpoints/``            ``model_<N>_steps.zip`` and ``model_vecnormalize_<N>_steps.pkl``
``evaluations.csv``         periodic evaluations (steps, success rate, return, metrics)
``baseline_eval.json``      the PID baseline on the same validation seeds
``progress.csv``, ``tb/``   SB3's logs as CSV and TensorBoard (``tensorboard --logdir tb``)
``monitor.csv``             every training episode (return, length, time, success)
``result.yml``              status (completed / interrupted), steps, wall time and how much of
                            it went into stepping the environment, best and final success
==========================  ===============================================================

Seeds: the model uses ``seed``; training env ``i`` is reset with ``seed + i`` once and then
continues its own stream; periodic evaluations reset episode ``k`` with
``VALIDATION_SEED + k``, and ``aifm evaluate`` uses ``TEST_SEED + k`` (held out).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ConfigError
from .hyperparams import (
    Hyperparams,
    algo_class,
    build_model_kwargs,
    check_env_kwargs,
    load_hyperparams,
)
from ..evaluation.evaluate import (
    VALIDATION_SEED,
    BaselineController,
    PolicyController,
    run_episodes,
    summarize,
)

__all__ = ["TRANSPORTS", "TrainResult", "train", "run_folder_name", "versions", "core_sha256"]

TRANSPORTS = ("inproc", "shm", "ray")


@dataclass
class TrainResult:
    """What :func:`train` returns (also written as ``result.yml``).

    ``env_step_s`` is the wall time spent inside the native batch's ``step``/``reset`` (Rust
    stepping plus building SB3's info dicts), ``wrapper_step_s`` the same measured above
    ``VecMonitor``/``VecNormalize``, ``eval_s`` the periodic evaluations; fractions are of
    ``wall_s`` (the ``learn`` call)."""

    run_dir: str
    status: str
    algo: str
    env_id: str
    seed: int
    n_envs: int
    timesteps: int
    requested_timesteps: int
    wall_s: float
    env_step_s: float
    wrapper_step_s: float
    eval_s: float
    env_fraction: float
    steps_per_s: float
    best_success_rate: float | None = None
    best_timesteps: int | None = None
    final_success_rate: float | None = None
    baseline_success_rate: float | None = None
    evaluations: list[dict[str, Any]] = field(default_factory=list)


def _yaml_dump(data: Any, path: Path) -> None:
    import yaml

    with open(path, "w") as f:
        yaml.safe_dump(_plain(data), f, sort_keys=True, default_flow_style=False)


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, Path):
        return str(x)
    return x


def run_folder_name(env_id: str) -> str:
    """``AIFM/Heading-v0`` → ``AIFM-Heading-v0``."""
    return env_id.replace("aifm:", "").replace("/", "-")


def _git(args: list[str], cwd: Path) -> str | None:
    try:
        r = subprocess.run(
            ["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10, check=False
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() if r.returncode == 0 else None


def core_sha256() -> str | None:
    """SHA-256 of the compiled core (``aifm/_core*.so``) actually loaded: the git commit does
    not say which build of a dirty tree ran, this does."""
    from .. import _core

    path = getattr(_core, "__file__", None)
    if not path:
        return None
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def versions(env_config: dict[str, Any] | None = None) -> dict[str, Any]:
    """Versions of aifm, its core and the libraries, the git commit of the source tree (and
    whether it had local changes), and the SHA-256 of the resolved env config."""
    import platform

    from .. import __version__, _core

    out: dict[str, Any] = {
        "aifm": __version__,
        "core": _core.core_version(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
    }
    for mod in ("numpy", "gymnasium", "stable_baselines3", "torch", "yaml"):
        try:
            out[mod] = str(__import__(mod).__version__)
        except (ImportError, AttributeError):
            out[mod] = None
    src = Path(__file__).resolve().parent
    out["core_sha256"] = core_sha256()
    out["core_source_sha256"] = getattr(_core, "built_source_hash", lambda: None)()
    commit = _git(["rev-parse", "HEAD"], src)
    out["git_commit"] = commit or "unknown"
    status = _git(["status", "--porcelain", "--untracked-files=no"], src)
    out["git_dirty"] = bool(status) if status is not None else None
    if env_config is not None:
        blob = json.dumps(env_config, sort_keys=True).encode()
        out["env_config_sha256"] = hashlib.sha256(blob).hexdigest()
    return out


def _discard(rd: Path, keep_folder: bool) -> None:
    """Remove what a failed set-up wrote into ``rd`` (and ``rd`` itself unless it existed)."""
    if not keep_folder:
        shutil.rmtree(rd, ignore_errors=True)
        return
    for p in rd.iterdir():
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)


def _prepare_dir(out: str | Path | None, algo: str, env_id: str, force: bool) -> Path:
    if out is None:
        root = Path("runs") / algo
        root.mkdir(parents=True, exist_ok=True)
        base = run_folder_name(env_id)
        n = 1
        while (root / f"{base}_{n}").exists():
            n += 1
        rd = root / f"{base}_{n}"
    else:
        rd = Path(out)
        if rd.exists() and not rd.is_dir():
            raise ConfigError(f"--out {rd} exists and is not a folder")
        if rd.is_dir() and any(rd.iterdir()):
            if not force:
                raise ConfigError(
                    f"run folder {rd} is not empty: choose another --out or pass --force"
                )
            if not (rd / "args.yml").exists():
                raise ConfigError(
                    f"--force would delete {rd}, which does not look like a run folder "
                    "(no args.yml): remove it yourself"
                )
            shutil.rmtree(rd)
    rd.mkdir(parents=True, exist_ok=True)
    return rd


class _Timed:
    """``VecEnvWrapper`` factory (imported lazily): accumulates the wall time of reset/step."""

    @staticmethod
    def make(venv: Any) -> Any:
        from stable_baselines3.common.vec_env import VecEnvWrapper

        class TimedVecEnv(VecEnvWrapper):
            """Accumulates the wall time spent in ``reset`` and ``step`` of the env below."""

            def __init__(self, venv: Any) -> None:
                super().__init__(venv)
                self.seconds = 0.0
                self.calls = 0
                self._t = 0.0

            def reset(self) -> Any:
                t = time.perf_counter()
                obs = self.venv.reset()
                self.seconds += time.perf_counter() - t
                return obs

            def step_async(self, actions: np.ndarray) -> None:
                self._t = time.perf_counter()
                self.venv.step_async(actions)

            def step_wait(self) -> Any:
                out = self.venv.step_wait()
                self.seconds += time.perf_counter() - self._t
                self.calls += 1
                return out

        return TimedVecEnv(venv)


def _callbacks() -> Any:
    """The callback classes (defined lazily so that importing aifm does not import SB3)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class PeriodicEval(BaseCallback):
        """Every ``freq`` environment steps, evaluate the deterministic policy on the fixed
        validation seeds with :func:`aifm.evaluate.run_episodes` (the same code as ``aifm
        evaluate``), log ``eval/*``, append to ``evaluations.csv`` and keep the best model
        (highest success rate, then highest mean return) with its ``VecNormalize`` stats."""

        def __init__(
            self,
            env_id: str,
            env_kwargs: dict[str, Any],
            seeds: list[int],
            freq: int,
            run_dir: Path,
            algo: str,
            printer: Any,
        ) -> None:
            super().__init__(verbose=0)
            self.env_id = env_id
            self.env_kwargs = env_kwargs
            self.seeds = seeds
            self.freq = int(freq)
            self.next_at = int(freq)
            self.run_dir = run_dir
            self.algo = algo
            self.printer = printer
            self.best: tuple[float, float] | None = None
            self.best_ts: int | None = None
            self.rows: list[dict[str, Any]] = []
            self.seconds = 0.0

        def _on_step(self) -> bool:
            if self.freq > 0 and self.num_timesteps >= self.next_at:
                while self.next_at <= self.num_timesteps:
                    self.next_at += self.freq
                self.evaluate()
            return True

        def evaluate(self) -> dict[str, Any]:
            t0 = time.perf_counter()
            vn = self.model.get_vec_normalize_env()
            ctl = PolicyController.from_vecnormalize(self.model, vn, name=self.algo)
            eps = run_episodes(ctl, self.env_id, self.seeds, self.env_kwargs)
            s = summarize(eps)
            row: dict[str, Any] = {
                "timesteps": int(self.num_timesteps),
                "success_rate": s["success_rate"],
                "crash_rate": s["crash_rate"],
                "mean_return": s["return"]["mean"],
                "std_return": s["return"]["std"],
                "mean_length": s["length"]["mean"],
            }
            for m, st in s["metrics"].items():
                if not m.endswith("_success"):
                    row[m] = st["mean"]
            self.logger.record("eval/success_rate", s["success_rate"])
            self.logger.record("eval/crash_rate", s["crash_rate"])
            self.logger.record("eval/mean_reward", s["return"]["mean"])
            self.logger.record("eval/mean_ep_length", s["length"]["mean"])
            for m, st in s["metrics"].items():
                if st["mean"] is not None and not m.endswith("_success"):
                    self.logger.record(f"eval/{m}", st["mean"])
            key = (s["success_rate"], s["return"]["mean"] or -np.inf)
            new_best = self.best is None or key > self.best
            if new_best:
                self.best, self.best_ts = key, int(self.num_timesteps)
                self.model.save(self.run_dir / "best_model.zip")
                if vn is not None:
                    vn.save(str(self.run_dir / "best_vecnormalize.pkl"))
            row["best"] = new_best
            self.rows.append(row)
            _write_csv(self.run_dir / "evaluations.csv", self.rows)
            self.seconds += time.perf_counter() - t0
            self.printer(
                f"eval @ {self.num_timesteps:>9,d} steps: success "
                f"{100 * s['success_rate']:5.1f} %, crash {100 * s['crash_rate']:5.1f} %, "
                f"return {s['return']['mean']:8.1f}" + ("  (new best)" if new_best else "")
            )
            return row

    class EpisodeMetrics(BaseCallback):
        """Log the mean of every task metric over the last 100 training episodes as
        ``episode/<metric>``, and the env-stepping share of the wall time as
        ``time/env_fraction``."""

        def __init__(self, metric_names: list[str], timer: Any, t_start: float) -> None:
            super().__init__(verbose=0)
            self.names = metric_names
            self.buf: deque[dict[str, float]] = deque(maxlen=100)
            self.timer = timer
            self.t_start = t_start

        def _on_step(self) -> bool:
            for info, done in zip(self.locals["infos"], self.locals["dones"], strict=False):
                if done and "is_success" in info:
                    self.buf.append({m: info[m] for m in self.names if m in info})
            return True

        def _on_rollout_end(self) -> None:
            if self.buf:
                for m in self.names:
                    vals = [b[m] for b in self.buf if m in b and np.isfinite(b[m])]
                    if vals:
                        self.logger.record(f"episode/{m}", float(np.mean(vals)))
            wall = time.perf_counter() - self.t_start
            if wall > 0:
                self.logger.record("time/env_fraction", self.timer.seconds / wall)

    return PeriodicEval, EpisodeMetrics


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    import csv

    keys: list[str] = []
    for r in rows:
        for k in r:
            if k not in keys:
                keys.append(k)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """Turn SIGTERM into KeyboardInterrupt while training (main thread only)."""

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    try:
        old = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _equivalent_command(args: dict[str, Any]) -> str:
    parts = ["aifm", "train", "--algo", args["algo"], "--env", args["env_id"]]
    for key, flag in (
        ("config_file", "--config"),
        ("n_envs", "--n-envs"),
        ("transport", "--transport"),
        ("timesteps", "--timesteps"),
        ("seed", "--seed"),
        ("out", "--out"),
        ("eval_freq", "--eval-freq"),
        ("eval_episodes", "--eval-episodes"),
        ("checkpoint_freq", "--checkpoint-freq"),
    ):
        if args.get(key) is not None:
            parts += [flag, str(args[key])]
    if args.get("hyperparams"):
        parts.append("--hyperparams")
        parts += [f"{k}={json.dumps(v)}" for k, v in _flatten(args["hyperparams"]).items()]
    return shlex.join(parts)


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _make_vec_env(
    transport: str,
    env_id: str,
    n: int,
    workers: int,
    seed: int,
    env_kwargs: dict[str, Any],
) -> Any:
    """The SB3 ``VecEnv`` of a transport (all give the same observations for a seed)."""
    if transport == "inproc":
        from ..sb3 import AifmVecEnv

        return AifmVecEnv(env_id, n_envs=n, num_threads=workers, seed=seed, env_kwargs=env_kwargs)
    if transport == "shm":
        count = workers or min(n, os.cpu_count() or 1)
        from ..shm import ShmVecEnv

        return ShmVecEnv(env_id, n_envs=n, workers=min(count, n), seed=seed, env_kwargs=env_kwargs)
    try:
        from ..ray import RayVecEnv
    except ImportError as e:
        raise ConfigError(f"--transport ray: {e}") from e
    # 0: one actor per CPU of the cluster (not of this machine), at most one per env
    actors = min(workers, n) if workers else None
    return RayVecEnv(env_id, n_envs=n, num_actors=actors, seed=seed, env_kwargs=env_kwargs)


def train(
    algo: str = "ppo",
    env_id: str = "AIFM/Heading-v0",
    config_file: str | Path | None = None,
    n_envs: int | None = None,
    transport: str = "inproc",
    timesteps: int | None = None,
    seed: int | None = None,
    out: str | Path | None = None,
    hyperparams: dict[str, Any] | None = None,
    eval_freq: int = 50_000,
    eval_episodes: int = 20,
    checkpoint_freq: int = 250_000,
    num_threads: int = 0,
    torch_threads: int = 1,
    progress_bar: bool = True,
    force: bool = False,
    verbose: int = 1,
    command: str | None = None,
) -> TrainResult:
    """Train ``algo`` on ``env_id`` with the entry of ``config_file`` (default
    ``training_configs/<algo>.yml``) and write the run folder (see the module docstring).

    Args:
        n_envs, timesteps: override the entry's ``n_envs`` / ``n_timesteps``.
        transport: where the envs are stepped — ``"inproc"`` (the native batch in this
            process), ``"shm"`` (``aifm-server`` processes over shared memory,
            :class:`aifm.shm.ShmVecEnv`) or ``"ray"`` (Ray actors, :class:`aifm.ray.RayVecEnv`;
            ``pip install 'aifm[ray]'``). The same seed trains the same model on each.
        seed: model and env seed (default: the entry's ``seed``, else 0).
        out: the run folder (default ``runs/<algo>/<env>_<n>``); must be empty unless
            ``force`` (which deletes an earlier run folder there).
        hyperparams: overrides of the entry (nested mapping, e.g. ``{"n_steps": 64}``).
        eval_freq: environment steps between evaluations (0: no evaluation at all, not even
            a final one: no ``best_model.zip``);
        eval_episodes: episodes per evaluation (validation seeds ``VALIDATION_SEED + k``).
        checkpoint_freq: environment steps between checkpoints (0: none).
        num_threads: env workers — threads (inproc), server processes (shm) or actors (ray);
            0: one per core (at most one per env) for shm and ray; for inproc one thread per
            32 free-flight or 128 tethered envs, at most one per core (fewer envs per thread
            cost more in hand-offs than they save). torch_threads: torch's CPU threads.
        progress_bar: show SB3's progress bar (tqdm + rich).
        verbose: 0 silent, 1 evaluations and summary, 2 also SB3's log tables.
        command: the command line to record (default: the equivalent ``aifm train``).

    Interrupting (Ctrl-C or SIGTERM) saves the model and its statistics and returns with
    ``status="interrupted"``."""
    if transport not in TRANSPORTS:
        raise ConfigError(f"--transport {transport!r}: expected one of {', '.join(TRANSPORTS)}")
    algo = str(algo).lower()
    cls = algo_class(algo)
    over: dict[str, Any] = dict(hyperparams or {})
    if n_envs is not None:
        if not isinstance(n_envs, int) or n_envs < 1:
            raise ConfigError(f"--n-envs {n_envs!r} must be a positive integer")
        over["n_envs"] = n_envs
    if timesteps is not None:
        if not isinstance(timesteps, int) or timesteps < 1:
            raise ConfigError(f"--timesteps {timesteps!r} must be a positive integer")
        over["n_timesteps"] = timesteps
    for name, v in (
        ("eval_freq", eval_freq),
        ("eval_episodes", eval_episodes),
        ("checkpoint_freq", checkpoint_freq),
    ):
        if not isinstance(v, int) or v < 0:
            raise ConfigError(f"--{name.replace('_', '-')} {v!r} must be a non-negative integer")
    hp: Hyperparams = load_hyperparams(algo, env_id, config_file, over)
    if seed is None:
        seed = int(hp.values.get("seed", 0))
    if not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"--seed {seed!r} must be a non-negative integer")
    env_cfg = check_env_kwargs(env_id, hp.env_kwargs)
    existed = out is not None and Path(out).is_dir()
    rd = _prepare_dir(out, algo, env_id, force)
    learning = False
    evaluating = eval_freq > 0 and eval_episodes > 0  # --eval-freq 0: none, not even a final one
    try:
        args = {
            "algo": algo,
            "env_id": env_id,
            "config_file": str(config_file) if config_file is not None else None,
            "n_envs": n_envs,
            "transport": transport,
            "timesteps": timesteps,
            "seed": seed,
            "out": str(out) if out is not None else None,
            "hyperparams": hyperparams or {},
            "eval_freq": eval_freq,
            "eval_episodes": eval_episodes,
            "checkpoint_freq": checkpoint_freq,
            "num_threads": num_threads,
            "torch_threads": torch_threads,
        }
        _yaml_dump(args, rd / "args.yml")
        (rd / "command.txt").write_text((command or _equivalent_command(args)) + "\n")
        _yaml_dump(
            {
                "algo": algo,
                "env_id": env_id,
                "seed": seed,
                "source": hp.source,
                "entry": hp.key,
                "hyperparams": hp.values,
            },
            rd / "config.yml",
        )
        (rd / "env_config.json").write_text(json.dumps(env_cfg, indent=1, sort_keys=True) + "\n")
        _yaml_dump(versions(env_cfg), rd / "versions.yml")

        def say(msg: str) -> None:
            if verbose >= 1:
                print(msg, flush=True)

        import torch
        from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
        from stable_baselines3.common.logger import Logger, make_output_format
        from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

        if torch_threads > 0:
            torch.set_num_threads(int(torch_threads))
        n = hp.n_envs
        base = _make_vec_env(transport, env_id, n, num_threads, seed, hp.env_kwargs)
        try:
            metric_names = list(base._metrics)
            inner = _Timed.make(base)
            venv: Any = VecMonitor(
                inner, filename=str(rd / "monitor.csv"), info_keywords=("is_success",)
            )
            norm_kw = hp.normalize_kwargs()
            if norm_kw is not None:
                venv = VecNormalize(venv, **norm_kw)
            outer = _Timed.make(venv)
            kwargs = build_model_kwargs(hp)
            try:
                model = cls(hp.policy, outer, seed=seed, device="cpu", verbose=0, **kwargs)
            except (TypeError, ValueError, AssertionError) as e:
                raise ConfigError(
                    f"{hp.source}:{hp.key}: {cls.__name__} rejected the entry: {e}"
                ) from e
            formats = [make_output_format("csv", str(rd))]
            try:
                formats.append(make_output_format("tensorboard", str(rd / "tb")))
            except (ImportError, AssertionError):
                say("tensorboard is not installed: TensorBoard logs skipped")
                say("(pip install tensorboard)")
            if verbose >= 2:
                formats.append(make_output_format("stdout", str(rd)))
            model.set_logger(Logger(str(rd), formats))

            seeds = list(range(VALIDATION_SEED, VALIDATION_SEED + eval_episodes))
            PeriodicEval, EpisodeMetrics = _callbacks()
            baseline_rate = None
            if evaluating:
                pid = BaselineController(env_id, hp.env_kwargs)
                bs = summarize(run_episodes(pid, env_id, seeds, hp.env_kwargs))
                (rd / "baseline_eval.json").write_text(json.dumps(bs, indent=1))
                baseline_rate = bs["success_rate"]
                say(
                    f"PID baseline on the {eval_episodes} validation seeds: success "
                    f"{100 * bs['success_rate']:.1f} %, return {bs['return']['mean']:.1f}"
                )
            evaluator = PeriodicEval(
                env_id, hp.env_kwargs, seeds, eval_freq if evaluating else 0, rd, algo, say
            )
            t_start = time.perf_counter()
            cbs: list[Any] = [evaluator, EpisodeMetrics(metric_names, inner, t_start)]
            if checkpoint_freq > 0:
                cbs.append(
                    CheckpointCallback(
                        save_freq=max(checkpoint_freq // n, 1),
                        save_path=str(rd / "checkpoints"),
                        name_prefix="model",
                        save_vecnormalize=True,
                    )
                )
            total = hp.n_timesteps
            say(f"training {algo.upper()} on {env_id}: {total:,d} steps, {n} envs, seed {seed}")
            say(f"run folder {rd}")
            status = "completed"
            try:
                learning = True
                with _sigterm_as_interrupt():
                    model.learn(
                        total_timesteps=total, callback=CallbackList(cbs), progress_bar=progress_bar
                    )
            except KeyboardInterrupt:
                status = "interrupted"
                say(f"\ninterrupted at {model.num_timesteps:,d} steps: saving the model")
            wall = time.perf_counter() - t_start  # of the learning (steps/s, env fraction)
            with _sigterm_as_interrupt(), contextlib.suppress(KeyboardInterrupt):
                model.save(rd / "model.zip")
                vn = model.get_vec_normalize_env()
                if vn is not None:
                    vn.save(str(rd / "vecnormalize.pkl"))
            final_rate = None
            if status == "completed" and evaluating:
                if not evaluator.rows or evaluator.rows[-1]["timesteps"] != model.num_timesteps:
                    evaluator.evaluate()
                    model.logger.dump(model.num_timesteps)
                final_rate = evaluator.rows[-1]["success_rate"]
            total_s = time.perf_counter() - t_start  # also the final evaluation
            env_s = inner.seconds
            result = TrainResult(
                run_dir=str(rd),
                status=status,
                algo=algo,
                env_id=env_id,
                seed=seed,
                n_envs=n,
                timesteps=int(model.num_timesteps),
                requested_timesteps=total,
                wall_s=wall,
                env_step_s=env_s,
                wrapper_step_s=outer.seconds,
                eval_s=evaluator.seconds,
                env_fraction=env_s / wall if wall > 0 else 0.0,
                steps_per_s=model.num_timesteps / wall if wall > 0 else 0.0,
                best_success_rate=evaluator.best[0] if evaluator.best else None,
                best_timesteps=evaluator.best_ts,
                final_success_rate=final_rate,
                baseline_success_rate=baseline_rate,
                evaluations=evaluator.rows,
            )
            _yaml_dump(asdict(result), rd / "result.yml")
        finally:
            base.close()  # also on errors: no actors or servers left holding CPUs
    except BaseException:
        if not learning:  # failed in the set-up: leave no half-written run folder behind
            _discard(rd, keep_folder=existed)
        raise
    say(
        f"{status}: {result.timesteps:,d} steps in {wall:.1f} s ({result.steps_per_s:,.0f} "
        f"steps/s); env stepping {100 * result.env_fraction:.1f} % of the wall time, "
        f"evaluations {100 * result.eval_s / max(total_s, 1e-9):.1f} % of {total_s:.1f} s"
    )
    if result.best_success_rate is not None:
        say(
            f"best validation success {100 * result.best_success_rate:.1f} % at "
            f"{result.best_timesteps:,d} steps (PID: "
            f"{100 * (baseline_rate or 0):.1f} %); run folder {rd}"
        )
    if sys.stdout is not None:
        sys.stdout.flush()
    return result
