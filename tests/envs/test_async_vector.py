"""The EnvPool-style async vector env: every env gets the bits the sync vector env gives it for
the same actions, whatever the arrival order; protocol errors are refused by name."""

from __future__ import annotations

import aifm
import numpy as np
import pytest
from aifm.envs import AifmAsyncVectorEnv, AifmVectorEnv


def _action(i: int, k: int) -> np.ndarray:
    """A fixed pseudo-random action for env i's k-th step."""
    return np.random.default_rng(1000 * i + k).uniform(-1, 1, 2).astype(np.float32)


@pytest.mark.parametrize("mode", ["next_step", "same_step"])
def test_async_results_equal_the_sync_vector_env_per_env(mode: str) -> None:
    n, steps = 5, 12
    sync = AifmVectorEnv("tethered", num_envs=n, autoreset_mode=mode, max_episode_steps=4)
    obs, _ = sync.reset(seed=7)
    ref: list[list[tuple[bytes, float, bool, bool]]] = [
        [(obs[i].tobytes(), 0.0, False, False)] for i in range(n)
    ]
    for k in range(steps):
        o, r, te, tr, _ = sync.step(np.stack([_action(i, k) for i in range(n)]))
        for i in range(n):
            ref[i].append((o[i].tobytes(), float(r[i]), bool(te[i]), bool(tr[i])))
    env = AifmAsyncVectorEnv(
        "tethered",
        num_envs=n,
        batch_size=2,
        num_threads=2,
        autoreset_mode=mode,
        max_episode_steps=4,
    )
    env.async_reset(seed=7)
    got: list[list[tuple[bytes, float, bool, bool]]] = [[] for _ in range(n)]
    held: list[int] = []
    orders = []
    while min(len(g) for g in got) <= steps:
        if env._batch.in_flight < env.batch_size:
            env.send(np.stack([_action(i, len(got[i]) - 1) for i in held]), np.array(held))
            held = []
        o, r, te, tr, info = env.recv()
        ids = [int(i) for i in info["env_id"]]
        orders.append(ids)
        for k, i in enumerate(ids):
            got[i].append((o[k].tobytes(), float(r[k]), bool(te[k]), bool(tr[k])))
        send = held + ids[:-1] if len(orders) % 2 else held + ids
        held = [] if len(orders) % 2 == 0 else ids[-1:]
        env.send(np.stack([_action(i, len(got[i]) - 1) for i in send]), np.array(send))
    for i in range(n):
        assert got[i][: steps + 1] == ref[i], f"env {i}"
    # the comparison crossed autoresets
    assert sum(t[2] or t[3] for g in ref for t in g) >= n
    env.close()


def test_protocol_errors_name_the_problem_and_change_nothing() -> None:
    env = AifmAsyncVectorEnv("tethered", num_envs=3, batch_size=2, num_threads=1)
    with pytest.raises(aifm.ResetNeeded):
        env.send(np.zeros((1, 2), np.float32), np.array([0]))
    with pytest.raises(aifm.AsyncOrderError, match="in flight"):
        env.recv()
    env.async_reset(seed=1)
    with pytest.raises(aifm.AsyncOrderError, match="in flight"):
        env.async_reset(seed=1)
    with pytest.raises(aifm.AsyncOrderError, match="env_id 0"):
        env.send(np.zeros((1, 2), np.float32), np.array([0]))
    _, _, _, _, a = env.recv()
    idle = [int(i) for i in a["env_id"]]
    with pytest.raises(aifm.ActionError, match="env_id 9 is not an env"):
        env.send(np.zeros((2, 2), np.float32), np.array([idle[0], 9]))
    with pytest.raises(aifm.ActionError, match="env_id -1"):
        env.send(np.zeros((1, 2), np.float32), np.array([-1]))
    with pytest.raises(aifm.ActionError, match="more than once"):
        env.send(np.zeros((2, 2), np.float32), np.array([idle[0], idle[0]]))
    with pytest.raises(aifm.ActionError, match="not finite"):
        env.send(np.array([[0.0, np.nan]], np.float32), np.array([idle[0]]))
    assert issubclass(aifm.AsyncOrderError, RuntimeError)
    assert env._batch.in_flight == 1
    env.send(np.zeros((2, 2), np.float32), np.array(idle))
    o, r, *_ = env.recv()  # the refused calls moved nothing: 3 in flight, 2 come back
    assert o.shape == (2, env.single_observation_space.shape[0]) and r.shape == (2,)
    env.close()
