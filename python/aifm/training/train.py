"""Training runs: ``aifm train`` and :func:`train`.

A run reads one entry of ``training_configs/<algo>.yml`` (see :mod:`aifm.training.hyperparams`),
trains a stable-baselines3 model on the envs of a transport (:mod:`aifm.training.transports`;
by default the native batch :class:`aifm.sb3.AifmVecEnv`) under ``VecMonitor``, then
``VecNormalize`` if configured, and writes a run folder (its files: :mod:`aifm.runs`), by
default ``runs/<algo>/<env>_<n>/`` (``AIFM/Heading-v0`` → ``AIFM-Heading-v0``).

Seeds: the model uses ``seed``; training env ``i`` is reset with ``seed + i`` once and then
continues its own stream; periodic evaluations reset episode ``k`` with
``VALIDATION_SEED + k``, and ``aifm evaluate`` uses ``TEST_SEED + k`` (held out).
"""

from __future__ import annotations

import contextlib
import json
import shlex
import shutil
import signal
import sys
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
from stable_baselines3.common.logger import Logger, make_output_format
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from .._errors import ConfigError
from .._extras import require_extra
from .._provenance import versions
from ..evaluation.controllers import BaselineController
from ..evaluation.episodes import VALIDATION_SEED, run_episodes, summarize
from ..runs import algo_class, run_folder_name, write_yaml
from .callbacks import EpisodeMetrics, PeriodicEval, TimedVecEnv
from .hyperparams import (
    Hyperparams,
    build_model_kwargs,
    build_policy,
    check_env_kwargs,
    load_hyperparams,
)
from .smoothness import TemporalPairs
from .transports import TRANSPORTS, make_vec_env

__all__ = ["TrainResult", "train"]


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
    require_extra("train", "aifm train")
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
        write_yaml(args, rd / "args.yml")
        (rd / "command.txt").write_text((command or _equivalent_command(args)) + "\n")
        write_yaml(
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
        write_yaml(versions(env_cfg), rd / "versions.yml")

        def say(msg: str) -> None:
            if verbose >= 1:
                print(msg, flush=True)

        if torch_threads > 0:
            torch.set_num_threads(int(torch_threads))
        n = hp.n_envs
        base = make_vec_env(transport, env_id, n, num_threads, seed, hp.env_kwargs)
        try:
            metric_names = list(base._metrics)
            inner = TimedVecEnv(base)
            venv: Any = VecMonitor(
                inner, filename=str(rd / "monitor.csv"), info_keywords=("is_success",)
            )
            norm_kw = hp.normalize_kwargs()
            if norm_kw is not None:
                venv = VecNormalize(venv, **norm_kw)
            outer = TimedVecEnv(venv)
            kwargs = build_model_kwargs(hp)
            try:
                model = cls(build_policy(hp), outer, seed=seed, device="cpu", verbose=0, **kwargs)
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
            if "smoothness" in hp.values:
                cbs.append(TemporalPairs())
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
            write_yaml(asdict(result), rd / "result.yml")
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
