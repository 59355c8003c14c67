//! The JSON Schema of scenario files (`macrpo scenario schema`), generated from the config
//! types with `schemars`: their doc comments are its descriptions, their defaults its
//! defaults, `deny_unknown_fields` its `additionalProperties: false`. `[env]` is a `oneOf` of
//! the registered kinds (`crate::envs::KINDS`, through [`crate::envs::EnvSection`]'s schema).
//! TOML language servers (Taplo, Even Better TOML) read it from a file's first line
//! `#:schema ./scenario.schema.json`; `scenarios/scenario.schema.json` is this output.

use crate::scenario::ScenarioFile;
use schemars::Schema;
use schemars::generate::SchemaSettings;
use schemars::transform::RecursiveTransform;
use serde_json::{Value, json};

/// The schema (draft 2020-12) as a value.
pub fn scenario_schema_value() -> Schema {
    SchemaSettings::draft2020_12()
        .with_transform(RecursiveTransform(for_toml))
        .into_generator()
        .into_root_schema_for::<ScenarioFile>()
}

/// The schema, pretty-printed with a final newline: what `macrpo scenario schema` prints and
/// `scenarios/scenario.schema.json` holds.
pub fn scenario_schema() -> String {
    let mut text = serde_json::to_string_pretty(&scenario_schema_value())
        .unwrap_or_else(|e| format!("\"the schema could not be serialised: {e}\"\n"));
    text.push('\n');
    text
}

/// Adapts one (sub)schema from schemars' JSON form to TOML files:
/// - TOML has no null, so an `Option` field is its value's schema, left out for `None`
///   (schemars writes "T or null" with a null default), and a `None` inside a default is left
///   out as TOML writes it;
/// - an `f32` default is written as the shortest number that reads back as it (`0.07`, not
///   the widened `0.07000000029802322`);
/// - an enum of strings whose values each have a description (schemars writes a `oneOf` of
///   `const`s) also lists them as `enum`, which every editor completes.
fn for_toml(schema: &mut Schema) {
    let Some(object) = schema.as_object_mut() else { return };
    match object.get_mut("default") {
        Some(Value::Null) => {
            object.remove("default");
        }
        Some(default) => drop_nulls(default),
        None => {}
    }
    if object.get("format").and_then(Value::as_str) == Some("float")
        && let Some(default) = object.get_mut("default")
        && let Some(shortest) = default.as_f64().and_then(|x| (x as f32).to_string().parse::<f64>().ok())
    {
        *default = json!(shortest);
    }
    if let Some(Value::Array(types)) = object.get_mut("type") {
        types.retain(|t| t != "null");
        if let [only] = types.as_slice() {
            let only = only.clone();
            object.insert("type".into(), only);
        }
    }
    if let Some(Value::Array(mut options)) = object.remove("anyOf") {
        options.retain(|o| o != &json!({ "type": "null" }));
        match options.pop() {
            Some(Value::Object(only)) if options.is_empty() => {
                for (k, v) in only {
                    object.entry(k).or_insert(v);
                }
            }
            last => {
                options.extend(last);
                object.insert("anyOf".into(), Value::Array(options));
            }
        }
    }
    if let Some(Value::Array(options)) = object.get("oneOf") {
        let values: Option<Vec<Value>> =
            options.iter().map(|o| o.get("const").filter(|c| c.is_string()).cloned()).collect();
        if let Some(values) = values.filter(|v| !v.is_empty()) {
            object.insert("type".into(), json!("string"));
            object.insert("enum".into(), Value::Array(values));
        }
    }
}

/// Removes the null members of the tables in `value`, at every depth.
fn drop_nulls(value: &mut Value) {
    match value {
        Value::Object(members) => {
            members.retain(|_, v| !v.is_null());
            members.values_mut().for_each(drop_nulls);
        }
        Value::Array(items) => items.iter_mut().for_each(drop_nulls),
        _ => {}
    }
}
