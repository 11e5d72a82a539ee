"""The ``aifm`` command line (``aifm`` or ``python -m aifm``).

::

    aifm train    --algo ppo --env AIFM/Heading-v0 [--config FILE] [--n-envs N]
                  [--transport inproc|shm|ray] [--timesteps N] [--seed S] [--out DIR] ...
    aifm evaluate RUN_DIR [--compare pid] [--episodes 100] [--seed S] [--out DIR] ...
    aifm evaluate --controller pid --env ID [--episodes 100] [--seed S] [--setting robust] ...
    aifm evaluate ... --ray [ADDRESS] [--ray-actors N]
    aifm evaluate --onnx FILE [--env ID] [--episodes 100] ...
    aifm export   RUN_DIR --format onnx|flat --out FILE [--model best|final|FILE]
    aifm benchmark --env ID [--algo ppo] [--seeds 0,1,2] --out DIR [--setting robust]
                  [--timesteps N] [--episodes 100] ...
    aifm record   --controller pid|RUN_DIR|FILE.onnx --env ID --episodes N --out DATASET_ID
    aifm rllib    [--env AIFM/Heading-v0] [--config training_configs/rllib_ppo.yml] ...
    aifm serve    --num-envs N [--env ID] [--workers W] [--run-id ID] ...
    aifm sim tethered [--offsets=5,0,-5] [--speed 5] [--frequency 4 | --throttle U] ...
    aifm lint-configs [--algo ALGO] [FILE ...]

Errors in the arguments or configuration print ``aifm: error: ...`` and exit with code 2;
an interrupted training saves its model and exits with code 130.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

from . import _core
from ._errors import AifmError
from ._extras import require_extra
from .envs.registry import ENV_SPECS, SETTINGS
from .evaluation.episodes import TEST_SEED
from .evaluation.evaluate import EvalSettings, check_ray_options, evaluate
from .runs import ALGOS
from .shm.serve import read_config_arg, serve
from .shm.vector import domain
from .sim import STUDY_DEFAULTS, tethered_figure7
from .training.transports import TRANSPORTS

__all__ = ["build_parser", "main", "shm_main"]

# The commands that need an optional extra import it when they run (training: SB3 and torch;
# rllib: Ray), so `aifm evaluate --controller pid` needs neither.


def _floats(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from e


def _nonneg_int(text: str) -> int:
    try:
        v = int(float(text)) if "e" in text.lower() else int(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from e
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return v


def _pos_int(text: str) -> int:
    v = _nonneg_int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    """The ``aifm`` argument parser (every command)."""
    envs = ", ".join(ENV_SPECS)
    p = argparse.ArgumentParser(
        prog="aifm", description="aifm: flapping-wing MAV simulator — training and evaluation"
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    t = sub.add_parser(
        "train",
        help="train a policy (stable-baselines3) on an aifm env",
        description="Train a policy; writes a run folder (see docs/training.md).",
    )
    t.add_argument("--algo", default="ppo", choices=ALGOS, help="algorithm (default ppo)")
    t.add_argument("--env", default="AIFM/Heading-v0", help=f"env id ({envs})")
    t.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="training config YAML (default training_configs/<algo>.yml)",
    )
    t.add_argument("--n-envs", type=_pos_int, default=None, help="override n_envs")
    t.add_argument(
        "--transport",
        default="inproc",
        choices=TRANSPORTS,
        help="where envs step: inproc (native batch in this process), shm (aifm-server "
        "processes over shared memory) or ray (Ray actors; pip install 'aifm[ray]')",
    )
    t.add_argument("--timesteps", type=_pos_int, default=None, help="override n_timesteps")
    t.add_argument("--seed", type=_nonneg_int, default=None, help="seed (default: entry or 0)")
    t.add_argument(
        "--out", default=None, metavar="DIR", help="run folder (default runs/<algo>/<env>_<n>)"
    )
    t.add_argument("--force", action="store_true", help="replace an earlier run folder at --out")
    t.add_argument(
        "--hyperparams",
        nargs="+",
        default=None,
        metavar="KEY=VALUE",
        help="override entries (YAML values; dotted keys for nesting, e.g. "
        "env_kwargs.max_episode_steps=200)",
    )
    t.add_argument(
        "--eval-freq",
        type=_nonneg_int,
        default=50_000,
        help="env steps between evaluations (0: none; default 50000)",
    )
    t.add_argument(
        "--eval-episodes",
        type=_nonneg_int,
        default=20,
        help="episodes per evaluation, on fixed validation seeds (default 20)",
    )
    t.add_argument(
        "--checkpoint-freq",
        type=_nonneg_int,
        default=250_000,
        help="env steps between checkpoints (0: none; default 250000)",
    )
    t.add_argument(
        "--num-threads",
        type=_nonneg_int,
        default=0,
        help="env workers: threads (inproc), server processes (shm) or actors (ray); 0: one "
        "per core (inproc: one per 32 envs, 128 tethered, at most one per core)",
    )
    t.add_argument(
        "--torch-threads",
        type=_nonneg_int,
        default=1,
        help="torch CPU threads (default 1; 0 leaves torch's default)",
    )
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("-v", "--verbose", type=int, default=1, choices=(0, 1, 2))

    e = sub.add_parser(
        "evaluate",
        help="evaluate a run or the baseline on fixed seeds",
        description="Deterministic rollouts on seeds SEED..SEED+EPISODES-1; "
        "writes evaluation.json, evaluation.md, plots and a GIF.",
    )
    e.add_argument(
        "run_dir", nargs="?", default=None, metavar="RUN_DIR", help="run folder made by aifm train"
    )
    e.add_argument(
        "--controller",
        default=None,
        metavar="NAME",
        help="evaluate a classical controller instead of a run: pid",
    )
    e.add_argument(
        "--onnx",
        default=None,
        metavar="FILE",
        help="evaluate a policy exported by aifm export --format onnx (onnxruntime; "
        "pip install 'aifm[export]')",
    )
    e.add_argument("--env", default=None, help=f"env id (needed with --controller; {envs})")
    e.add_argument(
        "--compare",
        nargs="+",
        default=[],
        metavar="CTRL",
        help="also evaluate these on the same seeds: pid or other run folders",
    )
    e.add_argument("--episodes", type=_pos_int, default=100, help="episodes (default 100)")
    e.add_argument(
        "--setting",
        default="default",
        choices=SETTINGS,
        help="evaluation setting: default, or robust (turbulence at least moderate, worst-case "
        "sensors within their datasheet ranges, domain randomisation on; every id has it)",
    )
    e.add_argument(
        "--seed",
        type=_nonneg_int,
        default=TEST_SEED,
        help=f"first seed (default {TEST_SEED}, held out from training)",
    )
    e.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="report folder (default RUN_DIR/eval or runs/eval/<ctrl>_<env>)",
    )
    e.add_argument(
        "--model",
        default="best",
        help="best (default), final, or a model .zip inside the run folder",
    )
    e.add_argument(
        "--trace-episode",
        type=_nonneg_int,
        default=0,
        help="index of the episode plotted and rendered (default 0)",
    )
    e.add_argument(
        "--frame-stride",
        type=_pos_int,
        default=4,
        help="render every N-th control step into the GIF (default 4)",
    )
    e.add_argument("--no-plots", action="store_true", help="no PNG plots")
    e.add_argument("--no-video", action="store_true", help="no GIF")
    e.add_argument(
        "--num-threads",
        type=_nonneg_int,
        default=0,
        help="env worker threads of a local evaluation (0: one per 32 envs, 128 tethered, at "
        "most one per core); not with --ray (each actor steps on one thread; --ray-actors sets "
        "how many)",
    )
    e.add_argument(
        "--ray",
        nargs="?",
        const="local",
        default=None,
        metavar="ADDRESS",
        help="run the episodes on Ray actors (pip install 'aifm[ray]'): without ADDRESS the "
        "cluster of RAY_ADDRESS or a new local instance; else e.g. auto or ray://host:10001. "
        "Same numbers as the local evaluation",
    )
    e.add_argument(
        "--ray-actors", type=_pos_int, default=None, help="Ray actors (default: one per CPU)"
    )

    b = sub.add_parser(
        "benchmark",
        help="train on several seeds, evaluate the runs and the baseline in both settings",
        description="Train ALGO with its shipped config once per seed, evaluate every run and "
        "the PID baseline on the same held-out seeds in the default and robust settings; "
        "writes results.json, results.md and learning_curve.png into --out "
        "(docs/training.md).",
    )
    b.add_argument("--env", required=True, help=f"env id ({envs})")
    b.add_argument("--algo", default="ppo", help=f"algorithm ({', '.join(ALGOS)}; default ppo)")
    b.add_argument(
        "--seeds", default="0,1,2", metavar="S,S,...", help="training seeds (default 0,1,2)"
    )
    b.add_argument("--out", required=True, metavar="DIR", help="benchmark folder (new or empty)")
    b.add_argument(
        "--setting",
        default=None,
        help=f"evaluate in this setting only ({', '.join(SETTINGS)}; default both)",
    )
    b.add_argument("--timesteps", type=_pos_int, default=None, help="override n_timesteps")
    b.add_argument(
        "--episodes",
        type=_pos_int,
        default=100,
        help=f"held-out episodes per controller and setting (seeds {TEST_SEED}..; default 100)",
    )
    b.add_argument(
        "--eval-freq",
        type=_pos_int,
        default=50_000,
        help="env steps between the runs' periodic evaluations (the learning curve; default 50000)",
    )
    b.add_argument(
        "--eval-episodes",
        type=_pos_int,
        default=20,
        help="episodes per periodic evaluation, on the validation seeds (default 20)",
    )
    b.add_argument(
        "--hyperparams",
        nargs="+",
        default=None,
        metavar="KEY=VALUE",
        help="override entries of the shipped config (as aifm train; recorded in results.json)",
    )
    b.add_argument(
        "--num-threads", type=_nonneg_int, default=0, help="env workers of each training"
    )
    b.add_argument("--no-progress", action="store_true", help="no progress bars")

    x = sub.add_parser(
        "export",
        help="export a run's deterministic policy (ONNX, or flat weights for the Rust core)",
        description="Write the run's deterministic actor with its observation normalisation "
        "and action clipping folded in (docs/training.md; pip install 'aifm[export]').",
    )
    x.add_argument("run_dir", metavar="RUN_DIR", help="run folder made by aifm train")
    x.add_argument(
        "--format",
        default="onnx",
        choices=("onnx", "flat"),
        help="onnx (onnxruntime and any ONNX runtime) or flat (safetensors weights for "
        "aifm_core::rl::policy); default onnx",
    )
    x.add_argument("--out", required=True, metavar="FILE", help="file to write")
    x.add_argument(
        "--model", default="best", help="best (default), final, or a model .zip in the run"
    )

    from .datasets import add_record_arguments

    rec = sub.add_parser(
        "record",
        help="record episodes of a controller as a Minari dataset (pip install 'aifm[export]')",
        description="Fly a controller on seeds SEED..SEED+EPISODES-1 and write a Minari "
        "dataset with the env spec (minari.load_dataset(ID).recover_environment()).",
    )
    add_record_arguments(rec, envs)

    r = sub.add_parser(
        "rllib",
        help="train RLlib PPO (new API stack) on Ray (pip install 'aifm[ray]')",
        description="Train RLlib PPO with training_configs/rllib_ppo.yml; writes a run folder "
        "(config.yml, progress.csv, checkpoint/, evaluation against the PID on held-out seeds).",
    )
    r.add_argument("--env", default="AIFM/Heading-v0", help=f"env id ({envs})")
    r.add_argument(
        "--config", default=None, metavar="FILE", help="RLlib config YAML (default rllib_ppo.yml)"
    )
    r.add_argument("--timesteps", type=_pos_int, default=None, help="override stop.timesteps")
    r.add_argument("--iterations", type=_pos_int, default=None, help="stop after N iterations")
    r.add_argument("--seed", type=_nonneg_int, default=None, help="seed (default: entry or 0)")
    r.add_argument(
        "--out", default=None, metavar="DIR", help="run folder (default runs/rllib_ppo/<env>)"
    )
    r.add_argument("--force", action="store_true", help="replace an earlier run folder at --out")
    r.add_argument(
        "--eval-episodes",
        type=_nonneg_int,
        default=100,
        help="held-out episodes evaluated at the end (0: none; default 100)",
    )
    r.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS",
        help="Ray cluster to join (default RAY_ADDRESS or a new local instance)",
    )
    r.add_argument("--no-progress", action="store_true", help="no progress bar")

    sv = sub.add_parser(
        "serve",
        help="host envs in aifm-server processes for shared-memory clients",
        description="Start and supervise the shared-memory servers of a run until Ctrl-C; "
        "clients attach with aifm.shm.ShmVectorEnv(run_id=...) (docs/shm_protocol.md).",
    )
    add_serve_arguments(sv)

    s = sub.add_parser("sim", help="the core's test beds")
    ss = s.add_subparsers(dest="bed", required=True, metavar="BED")
    th = ss.add_parser(
        "tethered",
        help="tethered study: the seed paper's Figure 7",
        description="Body held fixed in a uniform airflow; writes figure7.png, "
        "means.json and per-offset CSV samples over the crank angle.",
    )
    d = STUDY_DEFAULTS  # the core's TetheredStudy::default (the seed paper's study)
    th.add_argument(
        "--offsets",
        type=_floats,
        default=None,
        metavar="C,C,...",
        help="gearbox offsets [mm] (default "
        + ",".join(f"{c:g}" for c in d["offsets_mm"])
        + ": the paper's column order); write --offsets=-5,0,5 for negative first values",
    )
    th.add_argument(
        "--speed", type=float, default=None, help=f"airflow speed U [m/s] (default {d['speed']:g})"
    )
    th.add_argument(
        "--theta-a",
        type=float,
        default=None,
        help=f"flapping-axis pitch [deg] (default {d['theta_a_deg']:g})",
    )
    drive = th.add_mutually_exclusive_group()
    drive.add_argument(
        "--frequency",
        type=float,
        default=None,
        help=f"constant crank frequency [Hz] (default {d['drive'].get('frequency', 0.0):g})",
    )
    drive.add_argument("--throttle", type=float, default=None, help="motor throttle in [0, 1]")
    th.add_argument(
        "--cycles",
        type=_pos_int,
        default=None,
        help=f"crank cycles after settling (default {d['cycles']})",
    )
    th.add_argument(
        "--settle", type=float, default=None, help=f"settling time [s] (default {d['settle']:g})"
    )
    th.add_argument(
        "--params", default=None, metavar="FILE", help="vehicle parameter overrides (TOML or JSON)"
    )
    th.add_argument("--out", default="runs/tethered", metavar="DIR", help="output folder")

    lc = sub.add_parser("lint-configs", help="check training config files")
    lc.add_argument("files", nargs="*", help="YAML files (default training_configs/*.yml)")
    lc.add_argument(
        "--algo",
        choices=ALGOS,
        help="the algorithm of the files (default: from each file's name, ppo_mine.yml: ppo)",
    )
    return p


def add_serve_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``aifm serve`` and ``python -m aifm.shm serve``."""
    parser.add_argument(
        "--env", default="AIFM/Heading-v0", help="env id or task name (default AIFM/Heading-v0)"
    )
    parser.add_argument("--num-envs", type=int, required=True, help="envs of the run")
    parser.add_argument("--workers", type=int, default=1, help="server processes (default 1)")
    parser.add_argument(
        "--shards-per-worker", type=int, default=1, help="shards each server hosts (default 1)"
    )
    parser.add_argument("--threads", type=int, default=1, help="threads per shard (default 1)")
    parser.add_argument("--run-id", default=None, help="run id (default: a fresh one)")
    parser.add_argument(
        "--config",
        default="{}",
        help="env config overrides: inline JSON ('{\"wind\": {...}}') or a JSON file",
    )
    parser.add_argument(
        "--autoreset",
        default="next_step",
        choices=["next_step", "same_step", "disabled"],
        help="autoreset mode at start (default next_step; a client's MAKE may change it)",
    )
    parser.add_argument(
        "--wait",
        default="hybrid",
        choices=["hybrid", "event", "poll"],
        help="how servers wait for actions: spin up to --spin-us, then block (hybrid, "
        "default); block at once (event); spin (poll, for pinned cores only)",
    )
    parser.add_argument(
        "--spin-us", type=int, default=100, help="server spin budget [µs] (default 100)"
    )
    parser.add_argument(
        "--restart", action="store_true", help="restart workers that die (clients must reset)"
    )


def _cmd_serve(a: argparse.Namespace) -> int:
    return serve(
        env=a.env,
        num_envs=a.num_envs,
        workers=a.workers,
        shards_per_worker=a.shards_per_worker,
        threads=a.threads,
        run_id=a.run_id,
        config=read_config_arg(a.config),
        autoreset=a.autoreset,
        wait=a.wait,
        spin_us=a.spin_us,
        restart=a.restart,
    )


def shm_main(argv: Sequence[str] | None = None) -> int:
    """``python -m aifm.shm {serve,worker,cleanup,info}`` (the fallback server command of
    :func:`aifm.shm.server_command` is ``worker``)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["worker"]:
        # the server loop in this process (when there is no aifm-server binary)
        _core.shm_serve(args[1:])
        return 0
    parser = argparse.ArgumentParser(
        prog="python -m aifm.shm", description="aifm's shared-memory servers"
    )
    sub = parser.add_subparsers(dest="cmd", required=True)
    add_serve_arguments(sub.add_parser("serve", help="start and supervise the servers of a run"))
    sub.add_parser("cleanup", help="remove the shm resources of dead processes")
    sub.add_parser("info", help="protocol version, layout and shm domain")
    sub.add_parser("worker", help="run one server in this process (aifm-server options)")
    a = parser.parse_args(args)
    if a.cmd == "serve":
        return _cmd_serve(a)
    if a.cmd == "cleanup":
        print(f"cleaned {_core.shm_cleanup()} dead node(s)")
        return 0
    print(json.dumps(domain(), indent=2))
    return 0


def _cmd_train(a: argparse.Namespace, argv: Sequence[str]) -> int:
    # the training back end: stable-baselines3 and torch
    require_extra("train", "aifm train")  # before parse_overrides, which needs PyYAML
    from .training.hyperparams import parse_overrides
    from .training.train import train

    res = train(
        algo=a.algo,
        env_id=a.env,
        config_file=a.config,
        n_envs=a.n_envs,
        transport=a.transport,
        timesteps=a.timesteps,
        seed=a.seed,
        out=a.out,
        hyperparams=parse_overrides(a.hyperparams),
        eval_freq=a.eval_freq,
        eval_episodes=a.eval_episodes,
        checkpoint_freq=a.checkpoint_freq,
        num_threads=a.num_threads,
        torch_threads=a.torch_threads,
        progress_bar=not a.no_progress,
        force=a.force,
        verbose=a.verbose,
        command=shlex.join(["aifm", *argv]),
    )
    return 130 if res.status == "interrupted" else 0


def _cmd_evaluate(a: argparse.Namespace) -> int:
    check_ray_options(
        a.ray, a.ray_actors, a.num_threads, ("--ray", "--ray-actors", "--num-threads")
    )
    if a.onnx is not None and (a.run_dir is not None or a.controller is not None):
        raise AifmError("give one of RUN_DIR, --controller and --onnx")
    if a.onnx is not None:
        require_extra("export", "aifm evaluate --onnx")  # onnxruntime
    settings = EvalSettings(
        run_dir=a.run_dir,
        controller=a.onnx if a.onnx is not None else a.controller,
        env_id=a.env,
        episodes=a.episodes,
        setting=a.setting,
        seed=a.seed,
        compare=a.compare,
        out=a.out,
        model=a.model,
        plots=not a.no_plots,
        video=not a.no_video,
        trace_episode=a.trace_episode,
        frame_stride=a.frame_stride,
        num_threads=a.num_threads,
        quiet=False,
        ray_address=a.ray,
        ray_actors=a.ray_actors,
    )
    evaluate(settings)
    return 0


def _cmd_benchmark(a: argparse.Namespace) -> int:
    require_extra("train", "aifm benchmark")  # SB3, torch, PyYAML, tqdm
    from .training.benchmark import BenchmarkSettings, benchmark
    from .training.hyperparams import parse_overrides

    res = benchmark(
        BenchmarkSettings(
            env_id=a.env,
            out=a.out,
            algo=a.algo,
            seeds=a.seeds,
            settings=SETTINGS if a.setting is None else (a.setting,),
            timesteps=a.timesteps,
            episodes=a.episodes,
            eval_freq=a.eval_freq,
            eval_episodes=a.eval_episodes,
            hyperparams=parse_overrides(a.hyperparams),
            num_threads=a.num_threads,
            progress=not a.no_progress,
        )
    )
    print(Path(res["files"][1]).read_text())
    for f in res["files"]:
        print(f)
    return 0


def _cmd_export(a: argparse.Namespace) -> int:
    require_extra("export", "aifm export")
    from .export import export

    print(export(a.run_dir, a.out, a.format, a.model))
    return 0


def _cmd_rllib(a: argparse.Namespace) -> int:
    require_extra("ray", "aifm rllib")
    try:  # the RLlib back end: Ray
        from .training.rllib import train
    except ImportError as e:
        raise AifmError(str(e)) from e
    res = train(
        env_id=a.env,
        config_file=a.config,
        out=a.out,
        timesteps=a.timesteps,
        iterations=a.iterations,
        seed=a.seed,
        eval_episodes=a.eval_episodes,
        address=a.ray,
        progress=not a.no_progress,
        force=a.force,
    )
    print(
        f"{res['iterations']} iterations, {res['timesteps']} env steps in "
        f"{res['wall_time_s']:.0f} s; checkpoint {res['checkpoint']}"
    )
    for name, s in res.get("evaluation", {}).items():
        print(f"{name}: success {100 * s['success_rate']:.1f} % on {s['episodes']} held-out seeds")
    return 0


def _cmd_sim(a: argparse.Namespace) -> int:
    files = tethered_figure7(
        out=a.out,
        offsets_mm=a.offsets,
        speed=a.speed,
        theta_a_deg=a.theta_a,
        frequency=a.frequency,
        throttle=a.throttle,
        cycles=a.cycles,
        settle=a.settle,
        params_file=a.params,
    )
    for f in files:
        print(f)
    return 0


def _cmd_lint(a: argparse.Namespace) -> int:
    require_extra("train", "aifm lint-configs")
    from .training.hyperparams import config_dir, lint_file  # SB3: checks its keywords

    files = [Path(f) for f in a.files] or sorted(config_dir().glob("*.yml"))
    if not files:
        raise AifmError(f"no training configs found in {config_dir()}")
    for f in files:
        if not a.files and f.stem.startswith("rllib_") and importlib.util.find_spec("ray") is None:
            print(f"{f}: skipped (an RLlib config; needs Ray: pip install 'aifm[ray]')")
            continue
        keys = _lint_rllib(f) if a.algo is None and f.stem.startswith("rllib_") else None
        if keys is None:
            keys = lint_file(f, a.algo)
        print(f"{f}: ok ({', '.join(keys)})")
    return 0


def _lint_rllib(path: Path) -> list[str]:
    """Lint an RLlib config (``rllib_*.yml``): needs the ray extra."""
    try:
        from .training.rllib import lint_file
    except ImportError as e:
        raise AifmError(f"{path}: an RLlib config; {e}") from e
    return lint_file(path)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    args = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    a = parser.parse_args(args)
    try:
        if a.command == "train":
            return _cmd_train(a, args)
        if a.command == "evaluate":
            return _cmd_evaluate(a)
        if a.command == "serve":
            return _cmd_serve(a)
        if a.command == "export":
            return _cmd_export(a)
        if a.command == "benchmark":
            return _cmd_benchmark(a)
        if a.command == "record":
            require_extra("export", "aifm record")
            from .datasets import record_from_args

            return record_from_args(a)
        if a.command == "rllib":
            return _cmd_rllib(a)
        if a.command == "sim":
            return _cmd_sim(a)
        if a.command == "lint-configs":
            return _cmd_lint(a)
    except AifmError as e:
        print(f"aifm: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("aifm: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `aifm evaluate ... | head`
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as e:  # an --out that cannot be written, a file that cannot be read
        where = f": {e.filename}" if e.filename else ""
        print(f"aifm: error: {e.strerror or e}{where}", file=sys.stderr)
        return 2
    parser.error(f"unknown command {a.command!r}")
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
