"""Property tests (hypothesis) of the Python API's inputs: any action, seed, reset option or
configuration (a top-level keyword or a junk value at any depth of a config dict), of one env
and of a batch, either works or raises a clear aifm exception, and a refused call changes
nothing (the env then steps exactly like a twin that never saw it). The shm server's own
inputs are fuzzed in Rust (bindings/shm/tests/fuzz.rs)."""

from __future__ import annotations

import json
from typing import Any

import aifm
import numpy as np
import pytest
from aifm import _core
from aifm.envs.vector import AifmVectorEnv
from aifm.sb3 import AifmVecEnv
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

SETTINGS = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)

#: Anything a user might pass where a value is expected.
junk = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=5),
    st.lists(st.floats(allow_nan=True), max_size=5),
    st.dictionaries(st.text(max_size=4), st.integers(), max_size=3),
)

CLEAR = (aifm.AifmError, TypeError, ValueError)


@pytest.fixture(scope="module")
def pair() -> tuple[AifmVectorEnv, AifmVectorEnv]:
    a, b = AifmVectorEnv("heading", num_envs=2), AifmVectorEnv("heading", num_envs=2)
    a.reset(seed=3)
    b.reset(seed=3)
    return a, b


def _same(a: AifmVectorEnv, b: AifmVectorEnv) -> None:
    act = np.full((2, 2), 0.1, dtype=np.float32)
    ra, rb = a.step(act), b.step(act)
    assert ra[0].tobytes() == rb[0].tobytes() and ra[1].tobytes() == rb[1].tobytes()


def _refused_or_fine(fn: Any) -> bool:
    try:
        fn()
    except CLEAR as e:
        assert str(e), "an error must say what is wrong"
        assert not isinstance(e, (KeyError, IndexError, AttributeError))
        return False
    return True


@SETTINGS
@given(
    actions=st.one_of(
        junk,
        st.lists(st.lists(st.floats(width=64), min_size=0, max_size=3), max_size=3),
        st.builds(
            lambda v, shape: np.full(shape, v),
            st.floats(allow_nan=True, allow_infinity=True),
            st.sampled_from([(2, 2), (2,), (1, 2), (2, 3), (), (2, 2, 1)]),
        ),
    )
)
def test_any_actions_step_or_raise_clearly_and_a_refusal_changes_nothing(
    pair: tuple[AifmVectorEnv, AifmVectorEnv], actions: Any
) -> None:
    a, b = pair
    if _refused_or_fine(lambda: a.step(actions)):
        b.step(actions)  # accepted: keep the twin in step
    _same(a, b)


@SETTINGS
@given(
    seed=junk,
    options=st.one_of(
        junk,
        st.dictionaries(
            st.sampled_from(["reset_mask", "target_heading", "initial_heading", "x"]),
            junk,
            max_size=2,
        ),
    ),
)
def test_any_seed_and_options_reset_or_raise_clearly(
    pair: tuple[AifmVectorEnv, AifmVectorEnv], seed: Any, options: Any
) -> None:
    a, b = pair
    if _refused_or_fine(lambda: a.reset(seed=seed, options=options)):
        b.reset(seed=seed, options=options)
        if seed is None:  # unseeded: streams continue from equal states, so still equal
            pass
    _same(a, b)


@SETTINGS
@given(
    key=st.sampled_from(
        [
            "max_episode_steps",
            "control_rate_hz",
            "wind",
            "sensors",
            "actuator_delay_steps",
            "start_altitude",
            "nope",
        ]
    ),
    value=junk,
)
def test_any_config_value_builds_or_raises_a_config_error(key: str, value: Any) -> None:
    try:
        aifm.AifmEnv("tethered", **{key: value})
    except aifm.ConfigError as e:
        assert key in str(e) or "configuration" in str(e)


@SETTINGS
@given(seed=junk, options=st.one_of(junk, st.lists(junk, max_size=3)))
def test_sb3_seed_and_set_options_take_or_refuse_clearly(seed: Any, options: Any) -> None:
    venv = AifmVecEnv("AIFM/Tethered-v0", n_envs=2)
    before = (list(venv._seeds), list(venv._options))
    if not _refused_or_fine(lambda: venv.seed(seed)):
        assert list(venv._seeds) == before[0]
    if not _refused_or_fine(lambda: venv.set_options(options)):
        assert list(venv._options) == before[1]


def _paths(tree: dict[str, Any], prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    out = []
    for k, v in tree.items():
        out.append((*prefix, k))
        if isinstance(v, dict):
            out.extend(_paths(v, (*prefix, k)))
    return out


#: Every key path of the resolved configuration (params, wind, sensors, task sections...),
#: and two that do not exist.
CONFIG_PATHS = [
    *sorted(_paths(json.loads(_core.default_config_json("tethered")))),
    ("nope",),
    ("wind", "nope"),
]


@SETTINGS
@given(path=st.sampled_from(CONFIG_PATHS), value=junk, nested=st.booleans())
def test_any_config_dict_builds_or_raises_a_config_error_naming_the_key(
    path: tuple[str, ...], value: Any, nested: bool
) -> None:
    # a junk value (or a dict of junk) at any depth of a config dict, for one env and a batch
    config: dict[str, Any] = {}
    node = config
    for k in path[:-1]:
        node = node.setdefault(k, {})
    node[path[-1]] = {"x": value} if nested else value
    for make in (
        lambda: aifm.AifmEnv("tethered", config=config),
        lambda: AifmVectorEnv("tethered", num_envs=2, config=config),
    ):
        try:
            make()
        except aifm.ConfigError as e:
            assert any(k in str(e) for k in (*path, "x")) or "configuration" in str(e), str(e)


@pytest.fixture(scope="module")
def single_pair() -> tuple[aifm.AifmEnv, aifm.AifmEnv]:
    a, b = aifm.AifmEnv("tethered"), aifm.AifmEnv("tethered")
    a.reset(seed=5)
    b.reset(seed=5)
    return a, b


@SETTINGS
@given(
    step=st.booleans(),
    actions=st.one_of(
        junk,
        st.builds(
            lambda v, shape: np.full(shape, v),
            st.floats(allow_nan=True, allow_infinity=True),
            st.sampled_from([(2,), (1,), (3,), (), (1, 2), (2, 1)]),
        ),
    ),
    seed=junk,
    options=st.one_of(
        junk,
        st.dictionaries(st.sampled_from(["target_heading", "initial_heading", "x"]), junk),
    ),
)
def test_single_env_any_input_steps_resets_or_raises_clearly_and_a_refusal_changes_nothing(
    single_pair: tuple[aifm.AifmEnv, aifm.AifmEnv],
    step: bool,
    actions: Any,
    seed: Any,
    options: Any,
) -> None:
    a, b = single_pair
    if step:
        if _refused_or_fine(lambda: a.step(actions)):
            b.step(actions)
    elif _refused_or_fine(lambda: a.reset(seed=seed, options=options)):
        b.reset(seed=seed, options=options)
    act = np.full(2, 0.1, dtype=np.float32)
    ra, rb = a.step(act), b.step(act)
    assert ra[0].tobytes() == rb[0].tobytes() and ra[1] == rb[1]
    if ra[2] or ra[3]:  # an episode ended: start both again alike
        a.reset(seed=5)
        b.reset(seed=5)
