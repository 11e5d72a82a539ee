"""One shard split for every transport: contiguous shards whose sizes differ by at most one,
the larger ones last, the same for the shm servers and the Ray actors."""

from __future__ import annotations

from aifm.envs.shards import shard_sizes
from aifm.shm import plan_shards


def test_shards_are_contiguous_and_balanced_with_the_larger_ones_last() -> None:
    assert shard_sizes(7, 2) == [3, 4]
    assert shard_sizes(4, 4) == [1, 1, 1, 1]
    sizes = shard_sizes(257, 3)
    assert sum(sizes) == 257 and max(sizes) - min(sizes) <= 1 and sizes == sorted(sizes)


def test_shm_plan_uses_the_same_split() -> None:
    for n, workers, per in ((7, 2, 1), (257, 3, 2), (5, 5, 1), (10, 3, 1)):
        plan = plan_shards(n, workers, per)
        shards = [s for w in plan for s in w]
        parts = min(workers * per, n)
        assert [s[2] for s in shards] == shard_sizes(n, parts)
        assert [s[1] for s in shards] == [sum(shard_sizes(n, parts)[:j]) for j in range(parts)]
