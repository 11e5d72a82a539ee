//! What a shard tells about its envs: the metadata JSON (spaces, names, configuration, trim;
//! part of every info reply) and the true state of one env (`STATE`, the keys of
//! `aifm._core.Env.state()`).

use aifm_core::rl::env::Env;
use aifm_core::rl::obs_fields::{self, FieldValue};
use aifm_core::rl::state::{self, StateValue};
use serde_json::{json, Map, Value};

use crate::protocol::{target_key, ACT_DIM};

/// The observation layout: the entries of [`aifm_core::rl::obs_fields`], the one table of
/// the keys of `aifm._core.Env.obs_fields()`.
pub(crate) fn obs_fields_json(env: &Env) -> Value {
    Value::Array(
        env.obs_fields()
            .iter()
            .map(|f| {
                let d: Map<String, Value> = obs_fields::entries(f)
                    .into_iter()
                    .map(|(key, value)| {
                        let v = match value {
                            FieldValue::Text(t) => json!(t),
                            FieldValue::Number(x) => json!(x),
                        };
                        (key.into(), v)
                    })
                    .collect();
                Value::Object(d)
            })
            .collect(),
    )
}

pub(crate) fn meta_of(env: &Env) -> Value {
    json!({
        "task": env.config().task.name(),
        "obs_dim": env.obs_dim(),
        "action_dim": ACT_DIM,
        "obs_fields": obs_fields_json(env),
        "term_names": env.term_names(),
        "metric_names": env.metric_names(),
        "target_names": env.targets().iter().map(|(n, _, u)| target_key(n, u)).collect::<Vec<_>>(),
        "config": serde_json::to_value(env.config()).unwrap_or(Value::Null),
        "trim": env.trim().and_then(|t| serde_json::to_value(t).ok()),
        "control_dt": env.control_dt(),
        "max_episode_steps": env.config().max_episode_steps,
    })
}

/// The true state of `env` (`STATE`): the entries of [`aifm_core::rl::state`], the one table
/// of the keys of `aifm._core.Env.state()`.
pub(crate) fn state_json(env: &Env) -> Value {
    let s = env.snapshot();
    let mut d = Map::new();
    for (key, value) in state::entries(s) {
        let v = match value {
            StateValue::Scalar(x) => json!(x),
            StateValue::Vector(v) => json!(v),
        };
        d.insert(key.into(), v);
    }
    let mean: Map<String, Value> =
        state::cycle_mean_entries(s).into_iter().map(|(k, x)| (k.into(), json!(x))).collect();
    d.insert(state::CYCLE_MEAN_KEY.into(), Value::Object(mean));
    for (key, x) in state::stroke_entries(env) {
        d.insert(key.into(), json!(x));
    }
    for (key, x) in state::target_entries(env) {
        d.insert(key, json!(x));
    }
    Value::Object(d)
}
