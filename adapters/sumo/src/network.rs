//! `[env.sumo.network]`: where the road network comes from (a file, a SUMO configuration, or
//! SUMO's `netgenerate` or `netconvert` when the env starts).

use macrpo_env::FieldError;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Where the network comes from: exactly one of `net_file`, `sumocfg`, `netgenerate`, or
/// `nodes` with `edges`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Network {
    /// A SUMO network (`.net.xml`), relative to the scenario file.
    pub net_file: PathBuf,
    /// A SUMO configuration (`.sumocfg`) as you bring it: its network, route files and other
    /// options are used (the files it names are relative to it; `demand` adds to its routes).
    pub sumocfg: PathBuf,
    /// Options of SUMO's `netgenerate`, which makes the network when the env starts, e.g.
    /// `["--grid", "--grid.number=2", "--grid.length=200", "--grid.attach-length=200", "--tls.guess"]`.
    pub netgenerate: Vec<String>,
    /// Plain nodes (`.nod.xml`) for `netconvert`, with `edges`.
    pub nodes: PathBuf,
    /// Plain edges (`.edg.xml`) for `netconvert`, with `nodes`.
    pub edges: PathBuf,
    /// Plain connections (`.con.xml`) for `netconvert` (optional).
    pub connections: PathBuf,
    /// Further `netconvert` options with `nodes` and `edges`, e.g. `["--tls.guess"]`.
    pub netconvert: Vec<String>,
}

impl Network {
    /// Range checks; the field is relative to `[env.sumo.network]` (empty: the table itself).
    pub(crate) fn validate(&self) -> Result<(), FieldError> {
        let n = self;
        let given: Vec<&str> = [
            ("net_file", !n.net_file.as_os_str().is_empty()),
            ("sumocfg", !n.sumocfg.as_os_str().is_empty()),
            ("netgenerate", !n.netgenerate.is_empty()),
            ("nodes", !n.nodes.as_os_str().is_empty() || !n.edges.as_os_str().is_empty()),
        ]
        .into_iter()
        .filter_map(|(name, set)| set.then_some(name))
        .collect();
        match given.as_slice() {
            [] => {
                return Err(FieldError::new(
                    "",
                    "names no network: give `net_file`, `sumocfg`, `netgenerate` options, or `nodes` and `edges`",
                ));
            }
            [_] => {}
            many => {
                return Err(FieldError::new(
                    "",
                    format!("gives {} networks ({}); give exactly one", many.len(), many.join(", ")),
                ));
            }
        }
        if given[0] == "nodes" {
            for (field, p) in [("nodes", &n.nodes), ("edges", &n.edges)] {
                if p.as_os_str().is_empty() {
                    return Err(FieldError::new(field, "is needed with `nodes` and `edges` (netconvert reads both)"));
                }
            }
        } else if !n.connections.as_os_str().is_empty() || !n.netconvert.is_empty() {
            return Err(FieldError::new(
                if n.netconvert.is_empty() { "connections" } else { "netconvert" },
                "applies only to a network made from `nodes` and `edges`",
            ));
        }
        for (field, path, ext) in [
            ("net_file", &n.net_file, ".net.xml"),
            ("sumocfg", &n.sumocfg, ".sumocfg"),
            ("nodes", &n.nodes, ".nod.xml"),
        ] {
            let s = path.to_string_lossy();
            if !s.is_empty() && !s.ends_with(ext) && !s.ends_with(&format!("{ext}.gz")) {
                return Err(FieldError::new(field, format!("`{s}` is not a {ext} file")));
            }
        }
        Ok(())
    }
}
