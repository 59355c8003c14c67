//! The env kinds scenario files can name, and the `[env]` section that picks one.
//!
//! Adding a simulator: implement [`macrpo_env::EnvKind`] in its adapter crate and add one line
//! to [`KINDS`]. Nothing else in the CLI knows any kind; the scenario schema's `[env]` is built
//! from the same list ([`EnvSection`]'s `JsonSchema`).

use macrpo_env::{EnvFactory, EnvKind, EnvPlan, FieldError, PathUse, ThreadStart};
use schemars::{JsonSchema, Schema, SchemaGenerator};
use serde_json::{Map, Value, json};
use std::any::Any;
use std::borrow::Cow;
use std::path::{Path, PathBuf};

/// Every env kind, in the order error messages list them. One registration line per kind.
pub static KINDS: &[Kind] = &[
    Kind::of::<macrpo_native::NavigationKind>(),
    Kind::of::<macrpo_native::LeftTurnKind>(),
    Kind::of::<macrpo_python::PettingZooKind>(),
    Kind::of::<macrpo_sumo::SumoKind>(),
    Kind::of::<macrpo_highway::HighwayKind>(),
];

/// A registered env kind: its names, how to parse its table and its table's schema.
#[derive(Debug)]
pub struct Kind {
    /// `kind = "..."`.
    pub kind: &'static str,
    /// The table under `[env]`.
    pub table: &'static str,
    /// Its envs run in env worker processes ([`EnvKind::ENV_WORKERS`]).
    pub env_workers: bool,
    parse: fn(&str) -> Result<Box<dyn EnvConfig>, toml::de::Error>,
    default: fn() -> Box<dyn EnvConfig>,
    schema: fn(&mut SchemaGenerator) -> Schema,
}

impl Kind {
    /// The registration of kind `K`.
    pub const fn of<K: EnvKind>() -> Kind {
        Kind {
            kind: K::KIND,
            table: K::TABLE,
            env_workers: K::ENV_WORKERS,
            parse: parse_as::<K>,
            default: default_of::<K>,
            schema: schema_of::<K>,
        }
    }

    /// The kind named `name`, if one is registered.
    pub fn named(name: &str) -> Option<&'static Kind> {
        KINDS.iter().find(|k| k.kind == name)
    }

    /// The kind whose table is `table`, if one is registered.
    pub fn with_table(table: &str) -> Option<&'static Kind> {
        KINDS.iter().find(|k| k.table == table)
    }

    /// `navigation`, `left-turn`, ... as a list for messages.
    pub fn names() -> String {
        KINDS.iter().map(|k| format!("`{}`", k.kind)).collect::<Vec<_>>().join(", ")
    }

    /// Parses this kind's table, given as TOML text (the table's contents at top level).
    pub fn parse(&self, table_text: &str) -> Result<Box<dyn EnvConfig>, toml::de::Error> {
        (self.parse)(table_text)
    }

    /// This kind's default settings.
    pub fn default_config(&self) -> Box<dyn EnvConfig> {
        (self.default)()
    }

    /// The JSON Schema of an `[env]` section choosing this kind: an object with `kind` (this
    /// kind's name, required) and this kind's table (the schema of its config, which goes to
    /// `generator`'s definitions), nothing else.
    pub fn schema(&self, generator: &mut SchemaGenerator) -> Schema {
        (self.schema)(generator)
    }
}

fn schema_of<K: EnvKind>(generator: &mut SchemaGenerator) -> Schema {
    let mut properties = Map::new();
    properties.insert(
        "kind".into(),
        json!({ "const": K::KIND, "description": format!("This kind's name; its settings go in [env.{}].", K::TABLE) }),
    );
    properties.insert(K::TABLE.into(), generator.subschema_for::<K::Config>().to_value());
    let mut schema = Map::new();
    schema.insert("title".into(), json!(format!("kind = \"{}\"", K::KIND)));
    schema.insert("type".into(), json!("object"));
    schema.insert("properties".into(), Value::Object(properties));
    schema.insert("required".into(), json!(["kind"]));
    schema.insert("additionalProperties".into(), json!(false));
    Schema::from(schema)
}

fn parse_as<K: EnvKind>(text: &str) -> Result<Box<dyn EnvConfig>, toml::de::Error> {
    Ok(Box::new(Configured::<K>(toml::from_str(text)?)))
}

fn default_of<K: EnvKind>() -> Box<dyn EnvConfig> {
    Box::new(Configured::<K>(K::Config::default()))
}

/// A kind's settings with the kind's operations, whatever the kind.
pub trait EnvConfig: std::fmt::Debug + Send + Sync {
    /// [`EnvKind::validate`].
    fn validate(&self) -> Result<(), FieldError>;
    /// [`EnvKind::warnings`].
    fn warnings(&self) -> Vec<FieldError>;
    /// [`EnvKind::visit_paths`].
    fn visit_paths(
        &mut self,
        visit: &mut dyn FnMut(&str, PathUse, &mut PathBuf) -> Result<(), FieldError>,
    ) -> Result<(), FieldError>;
    /// [`EnvKind::factory`].
    fn factory(&self, plan: EnvPlan) -> macrpo_env::Result<EnvFactory>;
    /// [`EnvKind::thread_start`].
    fn thread_start(&self) -> Option<ThreadStart>;
    /// [`EnvKind::baselines`].
    fn baselines(&self) -> &'static [&'static str];
    /// [`EnvKind::with_baseline`].
    fn with_baseline(&self, name: &str) -> Option<Box<dyn EnvConfig>>;
    /// The settings as a TOML table (every default written out).
    fn to_toml(&self) -> Result<toml::Table, toml::ser::Error>;
    /// A copy.
    fn clone_box(&self) -> Box<dyn EnvConfig>;
    /// For [`EnvSection::config`].
    fn as_any(&self) -> &dyn Any;
    /// For [`EnvSection::config_mut`].
    fn as_any_mut(&mut self) -> &mut dyn Any;
}

/// The config of kind `K`.
struct Configured<K: EnvKind>(K::Config);

impl<K: EnvKind> std::fmt::Debug for Configured<K> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_tuple(K::KIND).field(&self.0).finish()
    }
}

impl<K: EnvKind> EnvConfig for Configured<K> {
    fn validate(&self) -> Result<(), FieldError> {
        K::validate(&self.0)
    }

    fn warnings(&self) -> Vec<FieldError> {
        K::warnings(&self.0)
    }

    fn visit_paths(
        &mut self,
        visit: &mut dyn FnMut(&str, PathUse, &mut PathBuf) -> Result<(), FieldError>,
    ) -> Result<(), FieldError> {
        K::visit_paths(&mut self.0, visit)
    }

    fn factory(&self, plan: EnvPlan) -> macrpo_env::Result<EnvFactory> {
        K::factory(&self.0, plan)
    }

    fn thread_start(&self) -> Option<ThreadStart> {
        K::thread_start(&self.0)
    }

    fn baselines(&self) -> &'static [&'static str] {
        K::baselines()
    }

    fn with_baseline(&self, name: &str) -> Option<Box<dyn EnvConfig>> {
        K::with_baseline(&self.0, name).map(|c| Box::new(Configured::<K>(c)) as Box<dyn EnvConfig>)
    }

    fn to_toml(&self) -> Result<toml::Table, toml::ser::Error> {
        toml::Table::try_from(&self.0)
    }

    fn clone_box(&self) -> Box<dyn EnvConfig> {
        Box::new(Configured::<K>(self.0.clone()))
    }

    fn as_any(&self) -> &dyn Any {
        self
    }

    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }
}

/// The `[env]` section: `kind` and the settings of that kind (its one table).
#[derive(Debug)]
pub struct EnvSection {
    kind: &'static Kind,
    config: Box<dyn EnvConfig>,
}

impl EnvSection {
    /// `kind` with `config`.
    pub fn new(kind: &'static Kind, config: Box<dyn EnvConfig>) -> Self {
        EnvSection { kind, config }
    }

    /// The chosen kind.
    pub fn kind(&self) -> &'static Kind {
        self.kind
    }

    /// The chosen kind's name, e.g. `left-turn`.
    pub fn name(&self) -> &'static str {
        self.kind.kind
    }

    /// The settings, when the chosen kind is `K`.
    pub fn config<K: EnvKind>(&self) -> Option<&K::Config> {
        self.config.as_any().downcast_ref::<Configured<K>>().map(|c| &c.0)
    }

    /// The settings, mutably, when the chosen kind is `K`.
    pub fn config_mut<K: EnvKind>(&mut self) -> Option<&mut K::Config> {
        self.config.as_any_mut().downcast_mut::<Configured<K>>().map(|c| &mut c.0)
    }

    /// The kind's range checks; the field is relative to `[env.<table>]`.
    pub fn validate(&self) -> Result<(), FieldError> {
        self.config.validate()
    }

    /// [`EnvKind::warnings`], the fields seen from the scenario (`env.<table>.…`).
    pub fn warnings(&self) -> Vec<FieldError> {
        let table = format!("env.{}", self.kind.table);
        self.config.warnings().into_iter().map(|w| w.within(&table)).collect()
    }

    /// Calls `visit` with every path the settings name.
    pub fn visit_paths(
        &mut self,
        visit: &mut dyn FnMut(&str, PathUse, &mut PathBuf) -> Result<(), FieldError>,
    ) -> Result<(), FieldError> {
        self.config.visit_paths(visit)
    }

    /// The maker of a run's envs, with relative paths resolved against `base` (the directory of
    /// the scenario file).
    pub fn factory(&self, base: &Path, plan: EnvPlan) -> macrpo_env::Result<EnvFactory> {
        let mut resolved = self.config.clone_box();
        resolved
            .visit_paths(&mut |_, _, p| {
                if p.is_relative() {
                    *p = base.join(&*p);
                }
                Ok(())
            })
            .map_err(|e| macrpo_env::EnvError::Config { env: self.kind.kind.into(), detail: e.to_string() })?;
        resolved.factory(plan)
    }

    /// What every env-stepping thread runs as it starts.
    pub fn thread_start(&self) -> Option<ThreadStart> {
        self.config.thread_start()
    }

    /// The same env driven by baseline `name` instead of the agents (`macrpo eval
    /// --baseline`); `a+b` applies both (SUMO's `fixed-time+sumo-driver`: signals and vehicles
    /// each by their baseline). The error lists the kind's baselines.
    pub fn with_baseline(&self, name: &str) -> Result<EnvSection, String> {
        if let Some((first, rest)) = name.split_once('+') {
            return self.with_baseline(first)?.with_baseline(rest);
        }
        match self.config.with_baseline(name) {
            Some(config) => Ok(EnvSection { kind: self.kind, config }),
            None => {
                let known = self.config.baselines();
                Err(if known.is_empty() {
                    format!("env kind `{}` has no baseline controllers", self.kind.kind)
                } else if known.contains(&name) {
                    format!(
                        "`{name}` does not apply to this scenario: it drives agents the scenario does not have (e.g. \
                         signals that do not learn)"
                    )
                } else {
                    format!(
                        "`{name}` is not a baseline of env kind `{}` (it has: {})",
                        self.kind.kind,
                        known.join(", ")
                    )
                })
            }
        }
    }

    /// The section as TOML: `kind` and the kind's table, every default written out.
    pub fn to_toml(&self) -> Result<toml::Table, toml::ser::Error> {
        let mut t = toml::Table::new();
        t.insert("kind".into(), toml::Value::String(self.kind.kind.into()));
        t.insert(self.kind.table.into(), toml::Value::Table(self.config.to_toml()?));
        Ok(t)
    }
}

impl Default for EnvSection {
    /// The navigation env with its defaults (the paper's).
    fn default() -> Self {
        let kind = &KINDS[0];
        EnvSection { kind, config: kind.default_config() }
    }
}

impl Clone for EnvSection {
    fn clone(&self) -> Self {
        EnvSection { kind: self.kind, config: self.config.clone_box() }
    }
}

impl PartialEq for EnvSection {
    fn eq(&self, other: &Self) -> bool {
        self.kind.kind == other.kind.kind && self.config.to_toml().ok() == other.config.to_toml().ok()
    }
}

/// The `[env]` section as scenario files write it: one of the registered kinds ([`KINDS`]),
/// each `{ kind = "<kind>", <table> = <the kind's config> }` and nothing else.
impl JsonSchema for EnvSection {
    fn schema_name() -> Cow<'static, str> {
        "EnvSection".into()
    }

    fn json_schema(generator: &mut SchemaGenerator) -> Schema {
        let one_of: Vec<Value> = KINDS.iter().map(|k| k.schema(generator).to_value()).collect();
        let names: Vec<&str> = KINDS.iter().map(|k| k.kind).collect();
        let mut schema = Map::new();
        schema.insert(
            "description".into(),
            json!("The simulator: `kind` names one, and its settings go in that kind's one table (a table of another kind is an error)."),
        );
        schema.insert("type".into(), json!("object"));
        // Beside the oneOf (which alone decides): `kind`'s choices in one place, for editors'
        // completion.
        schema.insert("properties".into(), json!({ "kind": { "description": "The simulator.", "enum": names } }));
        schema.insert("required".into(), json!(["kind"]));
        schema.insert("oneOf".into(), Value::Array(one_of));
        Schema::from(schema)
    }
}

impl serde::Serialize for EnvSection {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.to_toml().map_err(serde::ser::Error::custom)?.serialize(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_have_distinct_names_and_tables() {
        for (i, a) in KINDS.iter().enumerate() {
            for b in &KINDS[i + 1..] {
                assert_ne!(a.kind, b.kind);
                assert_ne!(a.table, b.table);
            }
        }
    }

    #[test]
    fn typed_access_only_for_the_chosen_kind() {
        let s = EnvSection::default();
        assert_eq!(s.config::<macrpo_native::NavigationKind>().map(|c| c.agents), Some(3));
        assert!(s.config::<macrpo_native::LeftTurnKind>().is_none());
        let toml = s.to_toml().unwrap();
        assert_eq!(toml.keys().collect::<Vec<_>>(), ["kind", "navigation"]);
    }
}
