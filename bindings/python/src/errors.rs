//! The exception tree of aifm, declared once: [`TABLE`] lists every class with its parent and
//! the builtin classes it also derives from, in the style of polars' `create_exception!` table
//! (`crates/polars-python/src/exceptions.rs`), extended to several bases because
//! `ConfigError` is also a `ValueError`, `ResetNeeded` a `RuntimeError`, `ResetMaskTypeError`
//! a `TypeError` and an `AssertionError` (pyo3's macro takes one base).
//!
//! The classes are created once per interpreter at module init (with `type(name, bases,
//! namespace)`), added to `aifm._core` and re-exported by `aifm.errors` (their
//! `__module__`, so they pickle by reference, e.g. across Ray actors). The binding raises them
//! by [`Kind`], a closed enum, so a misspelt class is a compile error, not a silent fallback.
//! To add a class: a [`Kind`] variant, its row in [`TABLE`] (after its parent), its line in
//! `aifm/errors.py` and `aifm/_core.pyi`.

use pyo3::exceptions::{
    PyAssertionError, PyException, PyImportError, PyRuntimeError, PyTypeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

/// One exception class of the tree; the discriminant is its row in [`TABLE`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    /// `AifmError(Exception)`.
    Aifm,
    /// `ConfigError(AifmError, ValueError)`.
    Config,
    /// `TrimError(ConfigError)`.
    Trim,
    /// `ActionError(AifmError, ValueError)`.
    Action,
    /// `ActionTypeError(ActionError, TypeError)`.
    ActionType,
    /// `ResetMaskError(ConfigError, AssertionError)`.
    ResetMask,
    /// `ResetMaskTypeError(ConfigError, TypeError, AssertionError)`.
    ResetMaskType,
    /// `ResetNeeded(AifmError, RuntimeError)`.
    ResetNeeded,
    /// `ShmError(AifmError)`.
    Shm,
    /// `ServerGone(ShmError)`.
    ServerGone,
    /// `ShmTimeout(ShmError)`.
    ShmTimeout,
    /// `ProtocolMismatch(ShmError)`.
    ProtocolMismatch,
    /// `ShardBusy(ShmError)`.
    ShardBusy,
    /// `ActorLost(AifmError)` (raised by `aifm.ray`).
    ActorLost,
    /// `MissingDependency(AifmError, ImportError)` (raised by `aifm.export`, `aifm.datasets`).
    MissingDependency,
    /// `AsyncOrderError(AifmError, RuntimeError)` (the async batch's protocol).
    AsyncOrder,
}

/// The builtin class a class derives from besides its parent in the tree.
#[derive(Debug, Clone, Copy)]
enum Builtin {
    /// `Exception` (the root only).
    Exception,
    /// `ValueError`.
    Value,
    /// `RuntimeError`.
    Runtime,
    /// `TypeError`.
    Type,
    /// `ImportError`.
    Import,
    /// `AssertionError` (Gymnasium 1.2 asserted where 1.3 raises).
    Assertion,
}

/// One row of [`TABLE`].
struct Class {
    kind: Kind,
    name: &'static str,
    /// The class in the tree it derives from (None: the root).
    parent: Option<Kind>,
    /// Builtin bases after the parent (the root: `Exception` only).
    builtins: &'static [Builtin],
    doc: &'static str,
}

/// Every class, parents before children; row `i` is the class of the [`Kind`] with
/// discriminant `i` (checked at compile time below).
const TABLE: [Class; 16] = [
    Class {
        kind: Kind::Aifm,
        name: "AifmError",
        parent: None,
        builtins: &[Builtin::Exception],
        doc: "Base class of all aifm errors.",
    },
    Class {
        kind: Kind::Config,
        name: "ConfigError",
        parent: Some(Kind::Aifm),
        builtins: &[Builtin::Value],
        doc: "An invalid configuration or parameter: the message names the key and the valid \
              range.",
    },
    Class {
        kind: Kind::Trim,
        name: "TrimError",
        parent: Some(Kind::Config),
        builtins: &[],
        doc: "The free-flight trim found no steady level flight for the requested \
              configuration.",
    },
    Class {
        kind: Kind::Action,
        name: "ActionError",
        parent: Some(Kind::Aifm),
        builtins: &[Builtin::Value],
        doc: "An invalid action (wrong shape or dtype, non-finite value); the env is unchanged.",
    },
    Class {
        kind: Kind::ActionType,
        name: "ActionTypeError",
        parent: Some(Kind::Action),
        builtins: &[Builtin::Type],
        doc: "The actions are not an array at all (e.g. ``step(0)`` on a vector env): a \
              ``TypeError`` as in Gymnasium's vector envs, and still an :class:`ActionError` \
              (``ValueError``).",
    },
    Class {
        kind: Kind::ResetMask,
        name: "ResetMaskError",
        parent: Some(Kind::Config),
        builtins: &[Builtin::Assertion],
        doc: "``reset(options={\"reset_mask\": m})`` with ``m`` of the wrong shape or without \
              any True entry: a ``ValueError`` as in Gymnasium >= 1.3, and an \
              ``AssertionError`` as in Gymnasium 1.2 (which asserted); the envs are unchanged.",
    },
    Class {
        kind: Kind::ResetMaskType,
        name: "ResetMaskTypeError",
        parent: Some(Kind::Config),
        builtins: &[Builtin::Type, Builtin::Assertion],
        doc: "``reset_mask`` that is not a numpy bool array: a ``TypeError`` as in Gymnasium \
              >= 1.3 (``AssertionError`` in 1.2); the envs are unchanged.",
    },
    Class {
        kind: Kind::ResetNeeded,
        name: "ResetNeeded",
        parent: Some(Kind::Aifm),
        builtins: &[Builtin::Runtime],
        doc: "``step`` was called before ``reset`` or after the episode ended.",
    },
    Class {
        kind: Kind::Shm,
        name: "ShmError",
        parent: Some(Kind::Aifm),
        builtins: &[],
        doc: "A shared-memory transport error (protocol, connection, server-side failure).",
    },
    Class {
        kind: Kind::ServerGone,
        name: "ServerGone",
        parent: Some(Kind::Shm),
        builtins: &[],
        doc: "The server died or is not running; ``reset()`` reconnects (after a restart).",
    },
    Class {
        kind: Kind::ShmTimeout,
        name: "ShmTimeout",
        parent: Some(Kind::Shm),
        builtins: &[],
        doc: "A living server did not answer in time.",
    },
    Class {
        kind: Kind::ProtocolMismatch,
        name: "ProtocolMismatch",
        parent: Some(Kind::Shm),
        builtins: &[],
        doc: "The server speaks another protocol version or message layout.",
    },
    Class {
        kind: Kind::ShardBusy,
        name: "ShardBusy",
        parent: Some(Kind::Shm),
        builtins: &[],
        doc: "The shard is used by another learner.",
    },
    Class {
        kind: Kind::ActorLost,
        name: "ActorLost",
        parent: Some(Kind::Aifm),
        builtins: &[],
        doc: "A Ray actor died and could not be replaced (replacements exhausted, or the history \
              to replay into a new actor was dropped: longer than ``replay_limit``, or a call \
              interrupted by Ctrl-C), or died while starting, or could not be placed in \
              ``start_timeout``.",
    },
    Class {
        kind: Kind::MissingDependency,
        name: "MissingDependency",
        parent: Some(Kind::Aifm),
        builtins: &[Builtin::Import],
        doc: "An optional package a feature needs is not installed; the message names the extra \
              (``pip install 'aifm[export]'``).",
    },
    Class {
        kind: Kind::AsyncOrder,
        name: "AsyncOrderError",
        parent: Some(Kind::Aifm),
        builtins: &[Builtin::Runtime],
        doc: "The asynchronous vector env's protocol was not followed: ``send`` to an env whose \
              last result ``recv`` has not returned yet, ``recv`` with fewer than \
              ``batch_size`` envs in flight (it would wait forever), or ``async_reset`` with \
              envs in flight; nothing changed.",
    },
];

// Row i is Kind i, and every parent comes before its child (so creation in order works).
const _: () = {
    let mut i = 0;
    while i < TABLE.len() {
        assert!(TABLE[i].kind as usize == i, "TABLE row out of Kind order");
        if let Some(p) = TABLE[i].parent {
            assert!((p as usize) < i, "a parent must precede its child in TABLE");
        }
        assert!(TABLE[i].parent.is_some() || !TABLE[i].builtins.is_empty(), "a class needs a base");
        i += 1;
    }
};

/// The module every class says it belongs to (its Python home).
const MODULE: &str = "aifm.errors";

static TYPES: PyOnceLock<Vec<Py<PyType>>> = PyOnceLock::new();

fn create(py: Python<'_>) -> PyResult<Vec<Py<PyType>>> {
    let mut out: Vec<Py<PyType>> = Vec::with_capacity(TABLE.len());
    for c in &TABLE {
        let mut bases: Vec<Bound<'_, PyType>> = Vec::with_capacity(3);
        if let Some(p) = c.parent {
            bases.push(out[p as usize].bind(py).clone());
        }
        for b in c.builtins {
            bases.push(match b {
                Builtin::Exception => py.get_type::<PyException>(),
                Builtin::Value => py.get_type::<PyValueError>(),
                Builtin::Runtime => py.get_type::<PyRuntimeError>(),
                Builtin::Type => py.get_type::<PyTypeError>(),
                Builtin::Import => py.get_type::<PyImportError>(),
                Builtin::Assertion => py.get_type::<PyAssertionError>(),
            });
        }
        let ns = PyDict::new(py);
        ns.set_item("__module__", MODULE)?;
        ns.set_item("__doc__", c.doc)?;
        let cls = py.get_type::<PyType>().call1((c.name, PyTuple::new(py, bases)?, ns))?;
        out.push(cls.cast_into::<PyType>()?.unbind());
    }
    Ok(out)
}

fn types(py: Python<'_>) -> PyResult<&Vec<Py<PyType>>> {
    TYPES.get_or_try_init(py, || create(py))
}

/// The Python exception of `kind` with `msg`.
pub(crate) fn raise(py: Python<'_>, kind: Kind, msg: impl Into<String>) -> PyErr {
    match types(py) {
        Ok(t) => PyErr::from_type(t[kind as usize].bind(py).clone(), msg.into()),
        // creating a class failed (out of memory): report that failure itself
        Err(e) => e,
    }
}

/// Add every class to the module (`aifm._core.ConfigError`, ...) and `error_classes()`.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    for (c, t) in TABLE.iter().zip(types(py)?) {
        m.add(c.name, t.bind(py))?;
    }
    m.add_function(wrap_pyfunction!(error_classes, m)?)?;
    Ok(())
}

/// Every exception class of the binding's table, parents first.
#[pyfunction]
fn error_classes(py: Python<'_>) -> PyResult<Vec<Py<PyType>>> {
    Ok(types(py)?.iter().map(|t| t.clone_ref(py)).collect())
}
