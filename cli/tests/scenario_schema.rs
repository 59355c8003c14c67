//! `macrpo scenario schema`: the JSON Schema of scenario files agrees with the parser on the
//! shipped scenarios and on mistakes, names every registered env kind, and the committed
//! `scenarios/scenario.schema.json` is what the command prints.
//!
//! The validator is [`validate`] below, for the keywords the generated schema uses (any other
//! keyword fails the tests, so it cannot pass a rule it does not check). The `jsonschema` crate
//! is not used: it takes minutes to build and turns on a serde_json feature, so that test
//! builds would no longer share candle and the rest with `cargo build`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of a test crate panic on failure by design

use macrpo::envs::KINDS;
use macrpo::schema::scenario_schema;
use serde_json::Value;
use std::path::{Path, PathBuf};

fn scenarios_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
}

fn schema() -> Value {
    serde_json::from_str(&scenario_schema()).expect("the schema is JSON")
}

/// What a validator ignores: annotations, and where definitions are kept.
const ANNOTATIONS: &[&str] = &["$schema", "$defs", "title", "description", "default", "format"];

/// Where `instance` breaks `schema` (a part of `root`, draft 2020-12), one line each, `at` the
/// instance's JSON pointer. Knows the keywords of [`ANNOTATIONS`] and those matched below;
/// panics on any other.
fn validate(root: &Value, schema: &Value, instance: &Value, at: &str, errors: &mut Vec<String>) {
    let object = match schema {
        Value::Bool(true) => return,
        Value::Bool(false) => return errors.push(format!("{at}: nothing is allowed here")),
        Value::Object(o) => o,
        other => panic!("{other} is not a schema"),
    };
    for (keyword, rule) in object {
        match keyword.as_str() {
            k if ANNOTATIONS.contains(&k) => {}
            "$ref" => validate(root, deref(root, schema), instance, at, errors),
            "type" => {
                let types: Vec<&str> = match rule {
                    Value::Array(a) => a.iter().filter_map(Value::as_str).collect(),
                    t => vec![t.as_str().unwrap()],
                };
                let is = |t: &str| match t {
                    "object" => instance.is_object(),
                    "array" => instance.is_array(),
                    "string" => instance.is_string(),
                    "boolean" => instance.is_boolean(),
                    "null" => instance.is_null(),
                    "number" => instance.is_number(),
                    "integer" => {
                        instance.is_i64() || instance.is_u64() || instance.as_f64().is_some_and(|x| x.fract() == 0.0)
                    }
                    other => panic!("unknown type {other}"),
                };
                if !types.iter().any(|t| is(t)) {
                    push(errors, at, format!("{instance} is not of type {rule}"));
                }
            }
            "enum" => {
                if !rule.as_array().unwrap().contains(instance) {
                    push(errors, at, format!("{instance} is not one of {rule}"));
                }
            }
            "const" => {
                if rule != instance {
                    push(errors, at, format!("{instance} is not {rule}"));
                }
            }
            "minimum" => {
                if instance.as_f64().is_some_and(|x| x < rule.as_f64().unwrap()) {
                    push(errors, at, format!("{instance} is less than {rule}"));
                }
            }
            "maximum" => {
                if instance.as_f64().is_some_and(|x| x > rule.as_f64().unwrap()) {
                    push(errors, at, format!("{instance} is more than {rule}"));
                }
            }
            "minItems" | "maxItems" => {
                if let Some(items) = instance.as_array() {
                    let n = rule.as_u64().unwrap() as usize;
                    if (keyword == "minItems" && items.len() < n) || (keyword == "maxItems" && items.len() > n) {
                        push(errors, at, format!("{instance} breaks {keyword} = {n}"));
                    }
                }
            }
            "items" => {
                for (k, item) in instance.as_array().into_iter().flatten().enumerate() {
                    validate(root, rule, item, &format!("{at}/{k}"), errors);
                }
            }
            "required" => {
                if let Some(members) = instance.as_object() {
                    for name in rule.as_array().unwrap().iter().filter_map(Value::as_str) {
                        if !members.contains_key(name) {
                            push(errors, at, format!("missing `{name}`"));
                        }
                    }
                }
            }
            "properties" => {
                for (name, member) in instance.as_object().into_iter().flatten() {
                    if let Some(property) = rule.get(name) {
                        validate(root, property, member, &format!("{at}/{name}"), errors);
                    }
                }
            }
            "additionalProperties" => {
                let declared = object.get("properties").and_then(Value::as_object);
                for (name, member) in instance.as_object().into_iter().flatten() {
                    if !declared.is_some_and(|d| d.contains_key(name)) {
                        if rule == &Value::Bool(false) {
                            errors.push(format!("{at}: unknown field `{name}`"));
                        } else {
                            validate(root, rule, member, &format!("{at}/{name}"), errors);
                        }
                    }
                }
            }
            "propertyNames" => {
                for name in instance.as_object().into_iter().flatten().map(|(k, _)| k) {
                    validate(root, rule, &Value::String(name.clone()), &format!("{at}/{name} (the key)"), errors);
                }
            }
            "oneOf" | "anyOf" => {
                let branches: Vec<Vec<String>> = rule
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|branch| {
                        let mut e = Vec::new();
                        validate(root, branch, instance, at, &mut e);
                        e
                    })
                    .collect();
                let passing = branches.iter().filter(|e| e.is_empty()).count();
                if passing == 0 || (keyword == "oneOf" && passing > 1) {
                    let why: Vec<String> = branches.concat();
                    errors.push(format!("{at}: {passing} of the {keyword} branches match ({})", why.join("; ")));
                }
            }
            other => panic!("the test's validator does not know the keyword `{other}`: teach it"),
        }
    }
}

fn push(errors: &mut Vec<String>, at: &str, message: String) {
    errors.push(format!("{at}: {message}"));
}

/// Every subschema of `schema` (a part of `root`): its keywords are known to [`validate`] and
/// its `$ref`s resolve.
fn check_keywords(root: &Value, schema: &Value) {
    const KNOWN: &[&str] = &[
        "$ref",
        "type",
        "enum",
        "const",
        "minimum",
        "maximum",
        "minItems",
        "maxItems",
        "items",
        "required",
        "properties",
        "additionalProperties",
        "propertyNames",
        "oneOf",
        "anyOf",
    ];
    let Value::Object(object) = schema else { return };
    for (keyword, rule) in object {
        assert!(
            ANNOTATIONS.contains(&keyword.as_str()) || KNOWN.contains(&keyword.as_str()),
            "the test's validator does not know the keyword `{keyword}`: teach it"
        );
        match keyword.as_str() {
            "$ref" => {
                deref(root, schema);
            }
            "$defs" | "properties" => rule.as_object().unwrap().values().for_each(|s| check_keywords(root, s)),
            "oneOf" | "anyOf" => rule.as_array().unwrap().iter().for_each(|s| check_keywords(root, s)),
            "items" | "additionalProperties" | "propertyNames" => check_keywords(root, rule),
            _ => {}
        }
    }
}

/// A scenario's TOML as the JSON value the schema describes.
fn as_json(toml_text: &str) -> Value {
    let table: toml::Table = toml::from_str(toml_text).unwrap();
    serde_json::to_value(table).unwrap()
}

/// The schema's errors for `toml_text`, one line each with where in the document.
fn errors(toml_text: &str) -> Vec<String> {
    let schema = schema();
    let mut errors = Vec::new();
    validate(&schema, &schema, &as_json(toml_text), "", &mut errors);
    errors
}

/// The shipped scenario files, `scenarios/*.toml` and `scenarios/benchmark/*.toml`.
fn shipped() -> Vec<PathBuf> {
    let toml_in = |dir: PathBuf| -> Vec<PathBuf> {
        std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect()
    };
    let mut files = toml_in(scenarios_dir());
    let benchmark = toml_in(scenarios_dir().join("benchmark"));
    assert!(benchmark.len() >= 6, "the benchmark networks: {benchmark:?}");
    files.extend(benchmark);
    files.sort();
    files
}

/// `schema` (a part of `root`), or what its `$ref`s lead to.
fn deref<'a>(root: &'a Value, mut schema: &'a Value) -> &'a Value {
    while let Some(r) = schema.get("$ref").and_then(Value::as_str) {
        schema = root.pointer(r.trim_start_matches('#')).unwrap_or_else(|| panic!("dangling $ref {r}"));
    }
    schema
}

/// The schema at `pointer` (a JSON pointer from the root), its `$ref`s followed.
fn at<'a>(root: &'a Value, pointer: &str) -> &'a Value {
    deref(root, root.pointer(pointer).unwrap_or_else(|| panic!("no {pointer} in the schema")))
}

/// Property `name` of object schema `schema` (a part of `root`), its `$ref`s followed.
fn property<'a>(root: &'a Value, schema: &'a Value, name: &str) -> &'a Value {
    let p = schema["properties"].get(name).unwrap_or_else(|| panic!("no property `{name}` in {schema}"));
    deref(root, p)
}

/// The branch of `env`'s `oneOf` for kind `kind`.
fn env_branch<'a>(root: &'a Value, kind: &str) -> &'a Value {
    let env = at(root, "/properties/env");
    env["oneOf"]
        .as_array()
        .unwrap()
        .iter()
        .find(|b| b["properties"]["kind"]["const"] == kind)
        .unwrap_or_else(|| panic!("no oneOf branch for kind `{kind}`"))
}

#[test]
fn the_schema_is_a_draft_2020_12_json_schema() {
    let s = schema();
    assert_eq!(s["$schema"], "https://json-schema.org/draft/2020-12/schema");
    check_keywords(&s, &s);
    assert_eq!(s["additionalProperties"], false);
    assert_eq!(s["required"], serde_json::json!(["env"]));
    // Doc comments are descriptions, defaults are defaults.
    let beta = at(&s, "/$defs/AlgorithmConfig/properties/beta");
    assert!(beta["description"].as_str().unwrap().contains("in [0, 1]"), "{beta}");
    assert_eq!(beta["default"], 1.0);
    assert_eq!(at(&s, "/$defs/NavigationConfig/properties/agent_radius")["default"], 0.07);
}

#[test]
fn every_shipped_scenario_validates() {
    for file in shipped() {
        let text = std::fs::read_to_string(&file).unwrap();
        let schema_line =
            if file.parent() == Some(&scenarios_dir()) { "./scenario.schema.json" } else { "../scenario.schema.json" };
        assert!(
            text.starts_with(&format!("#:schema {schema_line}\n")),
            "{}: the first line names the schema for editors",
            file.display()
        );
        macrpo::scenario::parse(&file, &text).unwrap_or_else(|e| panic!("{e}"));
        let errors = errors(&text);
        assert!(errors.is_empty(), "{}:\n{}", file.display(), errors.join("\n"));
    }
}

#[test]
fn mistakes_the_parser_rejects_fail_validation() {
    let nav = "[env]\nkind = \"navigation\"\n";
    assert_eq!(errors(nav), Vec::<String>::new());
    let sumo = "[env]\nkind = \"sumo\"\n[env.sumo.network]\nnetgenerate = [\"--grid\"]\n\
                [[env.sumo.demand.flows]]\nid = \"a\"\nfrom = \"x\"\nto = \"y\"\nvehicles_per_hour = \"rate\"\n\
                [env.sumo.parameters.rate]\nrange = [100.0, 300.0]\n\
                [env.sumo.signals]\nobservation = [\"phase\", \"queue\"]\nreward = { pressure = 0.5, queue = 1 }\n";
    assert_eq!(errors(sumo), Vec::<String>::new());
    for bad in [
        format!("{nav}[algorithm]\nbetta = 1\n"),
        format!("{nav}[algorithm]\nvariant = \"lstm\"\n"),
        format!("{nav}[run]\nenvs = \"many\"\n"),
        format!("{nav}[env.navigation]\nagentz = 2\n"),
        format!("{nav}[env.left_turn]\ntimeout_s = 60.0\n"),
        format!("{nav}[output]\ndir = \"runs\"\nkeep = 3\n"),
        format!("{nav}[[curriculum]]\nname = \"a\"\npromote = {{ after = 3 }}\n"),
        "[env]\nkind = \"navigationn\"\n".to_string(),
        "[algorithm]\nbeta = 1.0\n".to_string(),
        "stray = 1\n[env]\nkind = \"navigation\"\n".to_string(),
        sumo.replace("\"queue\"]", "\"queues\"]"),
        sumo.replace("pressure = 0.5", "presure = 0.5"),
        sumo.replace("[env.sumo.signals]", "[env.sumo.signals]\nyellow = 3"),
    ] {
        assert!(!errors(&bad).is_empty(), "the schema accepts\n{bad}");
        assert!(macrpo::scenario::parse(Path::new("bad.toml"), &bad).is_err(), "the parser accepts\n{bad}");
    }
    let unknown = errors(&format!("{nav}[algorithm]\nbetta = 1\n"));
    assert_eq!(unknown, ["/algorithm: unknown field `betta`"]);
}

#[test]
fn env_is_one_of_the_registered_kinds() {
    let s = schema();
    let env = at(&s, "/properties/env");
    assert_eq!(env["oneOf"].as_array().unwrap().len(), KINDS.len());
    for kind in KINDS {
        let branch = env_branch(&s, kind.kind);
        assert_eq!(branch["additionalProperties"], false, "kind {}", kind.kind);
        assert_eq!(branch["required"], serde_json::json!(["kind"]));
        let properties: Vec<&String> = branch["properties"].as_object().unwrap().keys().collect();
        assert_eq!(properties.len(), 2, "kind {}: {properties:?}", kind.kind);
        let table = property(&s, branch, kind.table);
        assert_eq!(table["type"], "object", "kind {}", kind.kind);
        assert_eq!(table["additionalProperties"], false, "kind {}: deny_unknown_fields", kind.kind);
    }
}

#[test]
fn sumo_observation_terms_and_reward_terms_are_listed() {
    let s = schema();
    let sumo = property(&s, env_branch(&s, "sumo"), "sumo");
    let signals = property(&s, sumo, "signals");
    let observation = property(&s, signals, "observation");
    assert_eq!(observation["type"], "array");
    let item = deref(&s, &observation["items"]);
    let terms: Vec<&str> = item["enum"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert_eq!(terms, ["phase", "min_green", "time_in_phase", "density", "queue", "approaching", "waiting_time"]);
    // Each value keeps its own description beside the enum.
    assert_eq!(item["oneOf"].as_array().unwrap().len(), terms.len());
    let reward = property(&s, signals, "reward");
    for term in ["diff_waiting_time", "queue", "pressure", "average_speed", "throughput", "emergency_stops"] {
        assert_eq!(reward["properties"][term]["type"], "number", "reward term {term}");
    }
    // `Number` is a number or a parameter's name.
    let number = property(&s, property(&s, sumo, "demand"), "scale");
    let types: Vec<&Value> = number["anyOf"].as_array().unwrap().iter().map(|o| &o["type"]).collect();
    assert_eq!(types, ["number", "string"]);
}

#[test]
fn the_committed_schema_is_current() {
    let path = scenarios_dir().join("scenario.schema.json");
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == scenario_schema(),
        "{} is not what `macrpo scenario schema` prints (a config type changed?); regenerate it with\n    \
         cargo run -p macrpo -- scenario schema --out scenarios/scenario.schema.json",
        path.display()
    );
}

#[test]
fn the_command_prints_or_writes_the_schema() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_macrpo")).args(["scenario", "schema"]).output().unwrap();
    assert!(out.status.success());
    assert_eq!(String::from_utf8(out.stdout).unwrap(), scenario_schema());
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("s.json");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_macrpo"))
        .args(["scenario", "schema", "--out", file.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(std::fs::read_to_string(&file).unwrap(), scenario_schema());
}
