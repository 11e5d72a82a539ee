"""The run folder: what training writes and evaluation reads (one description of the layout).

A run of ``aifm train`` (stable-baselines3) holds:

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

A run of ``aifm rllib`` has ``config.yml`` with ``framework: rllib``, ``progress.csv``,
``checkpoint/`` (the policy's ``RLModule`` under :data:`RLLIB_MODULE_DIR`), ``obs_stats.npz``
(with ``normalize: true``) and ``summary.json``.

YAML needs PyYAML (``pip install 'aifm[train]'``); loading a model needs stable-baselines3.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

from ._errors import ConfigError
from ._extras import require_extra
from ._jsonutil import plain

__all__ = [
    "ALGOS",
    "RLLIB_MODULE_DIR",
    "algo_class",
    "is_rllib_run",
    "load_run",
    "read_yaml",
    "rllib_run_files",
    "run_files",
    "run_folder_name",
    "vecnormalize_name",
    "write_yaml",
]

ALGOS = ("ppo", "sac", "td3", "a2c")
"""Algorithms the trainer knows (stable-baselines3 classes of the same name)."""

RLLIB_MODULE_DIR = Path("checkpoint", "learner_group", "learner", "rl_module", "default_policy")
"""Where the policy's ``RLModule`` is inside the run folder of an ``aifm rllib`` run."""


def algo_class(algo: str) -> type[Any]:
    """The stable-baselines3 class of ``algo`` (``ppo``, ``sac``, ``td3``, ``a2c``)."""
    name = str(algo).lower()
    if name not in ALGOS:
        raise ConfigError(f"unknown algorithm {algo!r}: expected one of {', '.join(ALGOS)}")
    require_extra("sb3", f"{name} models", "stable_baselines3")
    import stable_baselines3 as sb3

    cls: type[Any] = getattr(sb3, name.upper())
    return cls


def run_folder_name(env_id: str) -> str:
    """``AIFM/Heading-v0`` → ``AIFM-Heading-v0``."""
    return env_id.replace("aifm:", "").replace("/", "-")


def read_yaml(path: str | Path) -> dict[str, Any]:
    """Parse a YAML file into a mapping, raising :class:`ConfigError` naming the problem."""
    require_extra("train", "reading a training config")
    import yaml

    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise ConfigError(f"cannot read {p}: {e.strerror or e}") from e
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ConfigError(f"{p}: invalid YAML: {e}") from e
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(
            f"{p}: expected a mapping of env ids to entries, got {type(data).__name__}"
        )
    return data


def write_yaml(data: Any, path: Path) -> None:
    """Write ``data`` (numpy numbers and paths accepted) as sorted block YAML."""
    import yaml

    with open(path, "w") as f:
        yaml.safe_dump(plain(data, finite=False), f, sort_keys=True, default_flow_style=False)


def is_rllib_run(run_dir: str | Path) -> bool:
    """Whether ``run_dir`` was written by ``aifm rllib`` (its config says framework rllib)."""
    cfg = Path(run_dir) / "config.yml"
    return cfg.is_file() and read_yaml(cfg).get("framework") == "rllib"


def vecnormalize_name(model_name: str) -> str:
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
        norm_path = model_path.parent / vecnormalize_name(model_path.name)
        if not norm_path.exists():
            raise ConfigError(
                f"{rd}: the run normalised observations but {norm_path.name} is missing"
            )
    return cfg, model_path, norm_path


def rllib_run_files(run_dir: str | Path) -> list[Path]:
    """The files (relative to ``run_dir``) an RLlib run's controller is made of."""
    rd = Path(run_dir)
    mdir = rd / RLLIB_MODULE_DIR
    if not mdir.is_dir():
        raise ConfigError(
            f"{rd} has no policy checkpoint ({RLLIB_MODULE_DIR}): did aifm rllib finish?"
        )
    files = [Path("config.yml")]
    if (rd / "obs_stats.npz").is_file():
        files.append(Path("obs_stats.npz"))
    files += sorted(f.relative_to(rd) for f in mdir.rglob("*") if f.is_file())
    return files


def load_run(run_dir: str | Path, which: str = "best") -> tuple[dict[str, Any], Any, Any]:
    """Read a run folder (files as for :func:`run_files`): its configuration, the model and
    its ``VecNormalize`` statistics (None if the run did not normalise)."""
    cfg, model_path, norm_path = run_files(run_dir, which)
    model = algo_class(cfg["algo"]).load(str(model_path), device="cpu")
    vecnorm = None
    if norm_path is not None:
        with open(norm_path, "rb") as f:
            vecnorm = pickle.load(f)
    cfg["_model_path"] = str(model_path)
    return cfg, model, vecnorm
