"""How a batch of envs is split into contiguous shards for worker processes or actors (one
rule for the shm servers and the Ray actors).

Env ``i`` keeps its global index (and so its seed ``s + i`` and its bits) whatever the split;
the split only decides which worker steps it.
"""

from __future__ import annotations

__all__ = ["shard_sizes"]


def shard_sizes(num_envs: int, parts: int) -> list[int]:
    """``num_envs`` envs in ``parts`` contiguous shards whose sizes differ by at most one, the
    larger ones last (shard ``j`` holds envs ``num_envs * j // parts`` up to
    ``num_envs * (j + 1) // parts``); ``parts`` must be in ``1..=num_envs``."""
    bounds = [num_envs * j // parts for j in range(parts + 1)]
    return [bounds[j + 1] - bounds[j] for j in range(parts)]
