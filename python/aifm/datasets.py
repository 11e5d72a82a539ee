"""Minari datasets for offline RL: ``aifm record`` and :func:`record`.

A controller (``pid``, a run folder of ``aifm train`` or an ``.onnx`` file of ``aifm export``,
as for ``aifm evaluate``) flies one episode per seed ``seed, seed + 1, ...`` (default
:data:`RECORD_SEED`, apart from the training, validation and held-out evaluation seeds) in a
``gymnasium.make(env_id, **env_kwargs)`` env, written with ``minari.create_dataset_from_buffers``
(``minari.DataCollector`` would need jax for its step buffers). The dataset
holds, per episode, the observations (float32, one more than the steps), actions (float32),
rewards (float64), terminations and truncations as the env returned them, and the reset seed;
its metadata hold the env spec with the env kwargs, so ``minari.load_dataset(ID)
.recover_environment()`` makes the same aifm env (``import aifm`` is done by the spec's entry
point), and a replay of an episode's seed and actions reproduces it bit for bit.

Datasets are written where Minari keeps them: ``$MINARI_DATASETS_PATH`` or
``~/.minari/datasets``. Needs ``pip install 'aifm[export]'`` (minari with h5py).
"""

from __future__ import annotations

import argparse
import os
import warnings
from typing import Any

import numpy as np

from ._errors import ConfigError
from ._extras import require_extra

__all__ = ["RECORD_SEED", "SETTINGS", "add_record_arguments", "record", "record_from_args"]

RECORD_SEED = 3_000_000
"""First seed of ``aifm record`` (training, validation and ``aifm evaluate`` use others)."""

SETTINGS: dict[str, dict[str, Any]] = {"default": {}, "robust": {"setting": "robust"}}
"""Named env settings ``--setting`` accepts, each a set of env overrides on top of the
controller's env kwargs: the registry's evaluation settings (:data:`aifm.envs.registry.SETTINGS`,
as ``aifm evaluate --setting``). ``default``: the env as configured; ``robust``: the robust
evaluation setting (``docs/tasks.md``: turbulence at least moderate, worst-case sensors, domain
randomisation on)."""


def _minari() -> Any:
    require_extra("export", "aifm record", "minari", "h5py")
    import minari

    return minari


def record(
    controller: str,
    dataset_id: str,
    env_id: str | None = None,
    episodes: int = 10,
    seed: int = RECORD_SEED,
    setting: str = "default",
    model: str = "best",
    env_kwargs: dict[str, Any] | None = None,
    data_format: str = "hdf5",
    description: str | None = None,
    force: bool = False,
) -> Any:
    """Record ``episodes`` episodes of ``controller`` into the Minari dataset ``dataset_id``
    (``namespace/name-vN``, e.g. ``aifm/heading-pid-v0``) and return the
    ``minari.MinariDataset``. ``force`` replaces an existing dataset of that id."""
    from ._validate import SEED_MAX, check_int
    from .evaluation.controllers import make_controller

    minari = _minari()
    import gymnasium

    if setting not in SETTINGS:
        raise ConfigError(
            f"--setting {setting!r} does not exist: the settings are {', '.join(SETTINGS)}"
        )
    episodes = check_int("episodes", episodes, 1, 10**9)
    seed = check_int("seed", seed, 0, SEED_MAX - episodes + 1)
    try:
        minari.dataset.minari_dataset.parse_dataset_id(dataset_id)
    except ValueError as e:
        raise ConfigError(f"dataset id {dataset_id!r}: {e}") from e
    ctl, eid, kw, desc = make_controller(controller, env_id, env_kwargs, model)
    kw = {**kw, **SETTINGS[setting]}
    if dataset_id in minari.list_local_datasets():
        if not force:
            raise ConfigError(
                f"a Minari dataset {dataset_id!r} exists already: choose another id or pass "
                "--force to replace it"
            )
        minari.delete_dataset(dataset_id)
    from minari.data_collector import EpisodeBuffer

    from ._provenance import __version__

    env = gymnasium.make(eid, **kw)
    try:
        buffers = []
        for k in range(episodes):
            obs, _ = env.reset(seed=seed + k)
            ctl.start(1)
            ep: dict[str, list[Any]] = {"obs": [obs], "act": [], "rew": [], "term": [], "trunc": []}
            done = False
            while not done:
                action = np.asarray(ctl.act(obs[None]), dtype=np.float32)[0]
                obs, rew, term, trunc, _ = env.step(action)
                for key, v in zip(ep, (obs, action, rew, term, trunc), strict=True):
                    ep[key].append(v)
                done = term or trunc
            buffers.append(
                EpisodeBuffer(
                    id=k,
                    seed=seed + k,
                    observations=np.stack(ep["obs"]),
                    actions=np.stack(ep["act"]),
                    rewards=[float(r) for r in ep["rew"]],
                    terminations=[bool(t) for t in ep["term"]],
                    truncations=[bool(t) for t in ep["trunc"]],
                )
            )
        with warnings.catch_warnings():  # minari asks for authors, e-mails and links
            warnings.filterwarnings("ignore", message=r".*is set to None", category=UserWarning)
            return minari.create_dataset_from_buffers(
                dataset_id=dataset_id,
                buffer=buffers,
                env=env,
                algorithm_name=str(desc.get("controller", ctl.name)),
                description=description
                or (
                    f"{ctl.name} on {eid} ({setting}): {episodes} episodes, reset seeds "
                    f"{seed}..{seed + episodes - 1}; recorded by aifm {__version__}"
                ),
                data_format=data_format,
                requirements=[f"aifm=={__version__}"],
            )
    finally:
        env.close()  # type: ignore[no-untyped-call, unused-ignore]  # Gymnasium's close is untyped


def add_record_arguments(p: argparse.ArgumentParser, envs: str) -> None:
    """The options of ``aifm record``."""
    p.add_argument(
        "--controller",
        required=True,
        metavar="CTRL",
        help="pid, a run folder (aifm train) or an .onnx file (aifm export)",
    )
    p.add_argument("--env", default=None, help=f"env id (needed with pid; {envs})")
    p.add_argument("--episodes", type=int, default=10, help="episodes (default 10)")
    p.add_argument(
        "--out",
        required=True,
        metavar="DATASET_ID",
        help="Minari dataset id, namespace/name-vN (written under $MINARI_DATASETS_PATH or "
        "~/.minari/datasets)",
    )
    p.add_argument(
        "--seed", type=int, default=RECORD_SEED, help=f"first seed (default {RECORD_SEED})"
    )
    p.add_argument(
        "--setting",
        default="default",
        choices=tuple(SETTINGS),
        help="env setting: default (the env as configured) or robust (docs/tasks.md)",
    )
    p.add_argument("--model", default="best", help="best (default), final or a model .zip")
    p.add_argument(
        "--data-format", default="hdf5", choices=("hdf5", "arrow"), help="Minari storage"
    )
    p.add_argument("--force", action="store_true", help="replace a dataset of the same id")


def record_from_args(a: argparse.Namespace) -> int:
    """``aifm record``: record, then print the dataset id, its episodes and where it is."""
    ds = record(
        a.controller,
        a.out,
        env_id=a.env,
        episodes=a.episodes,
        seed=a.seed,
        setting=a.setting,
        model=a.model,
        data_format=a.data_format,
        force=a.force,
    )
    root = os.environ.get("MINARI_DATASETS_PATH") or "~/.minari/datasets"
    print(f"{a.out}: {ds.total_episodes} episodes, {ds.total_steps} steps (in {root})")
    return 0
