//! One entry of an observation layout ([`ObsField`]) as named values: the one table of the
//! keys of `aifm._core.Env.obs_fields()` and of the `obs_fields` of the shm server's metadata
//! (`aifm_shm`), walked by both so that the two cannot drift (as [`super::state`] is for the
//! true state). Bounds are the space's `f32` values widened to `f64` exactly.

use super::task::ObsField;

/// One value of an observation-layout entry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FieldValue {
    /// A name, unit or description.
    Text(&'static str),
    /// A bound or the nominal noise σ (in the entry's unit).
    Number(f64),
}

/// The entries of `f`, in order: `name`, `unit`, `low`, `high`, `sigma`, `description`.
pub fn entries(f: &ObsField) -> [(&'static str, FieldValue); 6] {
    use FieldValue::{Number as N, Text as T};
    [
        ("name", T(f.name)),
        ("unit", T(f.unit)),
        ("low", N(f64::from(f.low))),
        ("high", N(f64::from(f.high))),
        ("sigma", N(f.sigma)),
        ("description", T(f.description)),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rl::env::{Env, EnvConfig};
    use crate::rl::task::TaskKind;

    #[test]
    fn the_table_names_every_field_of_an_obs_entry_once() {
        // the serialised struct has exactly the table's keys: a field added to ObsField
        // without a key here (or a key renamed) fails
        let env = Env::new(EnvConfig::for_task(TaskKind::Heading)).expect("valid configuration");
        let f = env.obs_fields()[0];
        let serialised = serde_json::to_value(f).expect("serialisable");
        let mut fields: Vec<&str> =
            serialised.as_object().expect("an object").keys().map(String::as_str).collect();
        let mut keys: Vec<&str> = entries(&f).iter().map(|(k, _)| *k).collect();
        fields.sort_unstable();
        keys.sort_unstable();
        assert_eq!(keys, fields);
        assert_eq!(entries(&f)[2].1, FieldValue::Number(f64::from(f.low)));
    }
}
