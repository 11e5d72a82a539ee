"""The exception tree is declared once (the binding's table) and found under every import path."""

from __future__ import annotations

import pickle

import aifm
import aifm._core as core
import aifm._errors
import aifm.errors
import aifm.shm
import numpy as np
import pytest

#: The tree users rely on: class name -> names of its direct bases.
TREE = {
    "AifmError": ("Exception",),
    "ConfigError": ("AifmError", "ValueError"),
    "TrimError": ("ConfigError",),
    "ActionError": ("AifmError", "ValueError"),
    "ActionTypeError": ("ActionError", "TypeError"),
    "ResetMaskError": ("ConfigError", "AssertionError"),
    "ResetMaskTypeError": ("ConfigError", "TypeError", "AssertionError"),
    "ResetNeeded": ("AifmError", "RuntimeError"),
    "ShmError": ("AifmError",),
    "ServerGone": ("ShmError",),
    "ShmTimeout": ("ShmError",),
    "ProtocolMismatch": ("ShmError",),
    "ShardBusy": ("ShmError",),
    "ActorLost": ("AifmError",),
    "MissingDependency": ("AifmError", "ImportError"),
    "AsyncOrderError": ("AifmError", "RuntimeError"),
}


def test_every_class_of_the_table_has_its_bases_and_lives_in_aifm_errors() -> None:
    classes = core.error_classes()
    assert {c.__name__: tuple(b.__name__ for b in c.__bases__) for c in classes} == TREE
    assert sorted(aifm.errors.__all__) == sorted(TREE)
    for cls in classes:
        assert cls.__module__ == "aifm.errors"
        assert getattr(aifm.errors, cls.__name__) is cls
        assert getattr(core, cls.__name__) is cls
        assert cls.__doc__, cls.__name__


def test_old_import_paths_name_the_same_classes() -> None:
    core_tree = ("AifmError", "ConfigError", "TrimError", "ActionError", "ActionTypeError")
    core_tree += ("ResetMaskError", "ResetMaskTypeError", "ResetNeeded")
    for name in (*core_tree, "ShmError"):
        assert getattr(aifm, name) is getattr(aifm.errors, name)
    for name in core_tree:
        assert getattr(aifm._errors, name) is getattr(aifm.errors, name)
    for name in ("ShmError", "ServerGone", "ShmTimeout", "ProtocolMismatch", "ShardBusy"):
        assert getattr(aifm.shm, name) is getattr(aifm.errors, name)


@pytest.mark.ray
def test_actor_lost_is_the_table_class_under_aifm_ray() -> None:
    pytest.importorskip("ray")
    import aifm.ray

    assert aifm.ray.ActorLost is aifm.errors.ActorLost


@pytest.mark.parametrize("name", sorted(TREE))
def test_every_class_pickles_to_itself(name: str) -> None:
    cls = getattr(aifm.errors, name)
    back = pickle.loads(pickle.dumps(cls("message")))
    assert type(back) is cls and back.args == ("message",)


def test_the_binding_raises_the_table_classes() -> None:
    with pytest.raises(aifm.errors.ConfigError, match="unknown task"):
        core.Env("nope")
    env = core.Env("tethered")
    with pytest.raises(aifm.errors.ResetNeeded):
        env.step(0.0, 0.0)
    env.reset(0)
    with pytest.raises(aifm.errors.ActionError):
        env.step(float("nan"), 0.0)
    with pytest.raises(aifm.errors.ActionError):
        core.BatchEnv("tethered", 2).step(np.zeros((3, 2), dtype=np.float32))
