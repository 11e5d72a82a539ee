"""Every exception class of aifm, in one place; all derive from :class:`AifmError`.

The classes are declared once, in the compiled extension's error table
(``bindings/python/src/errors.rs``), which the Rust core's errors are mapped through; this
module is their Python home (their ``__module__``), so ``except aifm.errors.ShmError`` catches
what the binding raises and pickles resolve here.

Tree (in parentheses: the builtin class it also derives from)::

    AifmError(Exception)
    ├── ConfigError(ValueError)          invalid configuration or parameter
    │   ├── TrimError                    no steady level flight for the configuration
    │   ├── ResetMaskError(AssertionError)              a reset mask of the wrong shape
    │   └── ResetMaskTypeError(TypeError, AssertionError)  a reset mask that is no bool array
    ├── ActionError(ValueError)          invalid action; the env is unchanged
    │   └── ActionTypeError(TypeError)   actions that are no array at all
    ├── ResetNeeded(RuntimeError)        step before reset or after the episode ended
    ├── ShmError                         shared-memory transport
    │   ├── ServerGone                   the server died or is not running
    │   ├── ShmTimeout                   a living server did not answer in time
    │   ├── ProtocolMismatch             another protocol version or message layout
    │   └── ShardBusy                    the shard is used by another learner
    ├── ActorLost                        a Ray actor died and could not be replaced
    ├── MissingDependency(ImportError)   an optional package is missing (names the extra)
    └── AsyncOrderError(RuntimeError)    send/recv out of order on the async vector env
"""

from __future__ import annotations

from ._core import (
    ActionError,
    ActionTypeError,
    ActorLost,
    AifmError,
    AsyncOrderError,
    ConfigError,
    MissingDependency,
    ProtocolMismatch,
    ResetMaskError,
    ResetMaskTypeError,
    ResetNeeded,
    ServerGone,
    ShardBusy,
    ShmError,
    ShmTimeout,
    TrimError,
)

__all__ = [
    "ActionError",
    "ActionTypeError",
    "ActorLost",
    "AifmError",
    "AsyncOrderError",
    "ConfigError",
    "MissingDependency",
    "ProtocolMismatch",
    "ResetMaskError",
    "ResetMaskTypeError",
    "ResetNeeded",
    "ServerGone",
    "ShardBusy",
    "ShmError",
    "ShmTimeout",
    "TrimError",
]
