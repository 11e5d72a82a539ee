"""aifm on Ray, the execution back end: batched env actors, a vector-env facade over them and
distributed evaluation (``pip install 'aifm[ray]'``; only the Ray back ends import Ray).

* :class:`RayVectorEnv` — a Gymnasium ``VectorEnv`` whose ``num_envs`` envs live in
  ``num_actors`` Ray actors, each stepping its contiguous shard as one native Rust batch.
  Env ``i`` gets the same seed and gives the same bits as env ``i`` of
  :class:`aifm.envs.vector.AifmVectorEnv`, whatever the number of actors or where they run.
  :class:`RayVecEnv` is the stable-baselines3 ``VecEnv`` over the same actors.
* :func:`run_episodes` — :func:`aifm.evaluation.episodes.run_episodes` spread over actors in
  chunks of seeds; ``aifm evaluate ... --ray [ADDRESS]`` uses it. Episodes equal the local
  evaluation's bit for bit (each episode depends only on its seed: env and policy are
  batch-invariant).
* RLlib training (:mod:`aifm.training.rllib`, ``aifm rllib``) runs on the same cluster.

Fault tolerance: an actor that dies is replaced. A vector env replays the dead shard's
history (its resets and actions, kept on the driver up to ``replay_limit`` env steps) into
the new actor, which then holds the exact state the dead one had; an evaluation re-runs the
lost chunk of seeds. Either way the numbers do not change.

Cluster: with no Ray running, the first use starts a local instance (:func:`init`); pass
``address`` (``"auto"``, ``"ray://host:10001"``) to join a cluster whose nodes have aifm
installed.
"""

from __future__ import annotations

from .._extras import require_extra

require_extra("ray", "aifm.ray")

from .cluster import ActorLost, init, shutdown  # noqa: E402 - after the extra check
from .evaluate import DistributedEvaluator, run_episodes  # noqa: E402
from .vector import RayVectorEnv  # noqa: E402

__all__ = [
    "ActorLost",
    "DistributedEvaluator",
    "RayVecEnv",
    "RayVectorEnv",
    "init",
    "run_episodes",
    "shutdown",
]


def __getattr__(name: str) -> object:
    # RayVecEnv needs stable-baselines3 (another optional extra): its module loads on first use
    if name == "RayVecEnv":
        from .sb3 import RayVecEnv

        return RayVecEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
