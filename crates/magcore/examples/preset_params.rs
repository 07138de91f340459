//! Every parameter in force in the built-in synthetic buildings, as markdown tables: the
//! random-route buildings side by side, then each survey preset's differences from its
//! random-route twin. docs/synthetic-buildings.md ("Parameters in force") is this output:
//!
//! ```sh
//! cargo run --release -p magcore --example preset_params
//! ```
//!
//! The tables are read from `Preset::config()` serialized, so they cannot drift from the code.
use std::collections::BTreeMap;

use magcore::synth::Preset;
use serde_json::Value;

/// The leaves of `v` under dotted keys (`walk.hand_held.pitch_walk_sd_deg`); arrays of numbers
/// stay one leaf, written compactly.
fn leaves(prefix: &str, v: &Value, out: &mut BTreeMap<String, String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                leaves(&key, x, out);
            }
        }
        other => {
            out.insert(prefix.to_string(), other.to_string());
        }
    }
}

fn params(p: Preset) -> BTreeMap<String, String> {
    let v = serde_json::to_value(p.config()).expect("a preset's config serializes");
    let mut out = BTreeMap::new();
    leaves("", &v, &mut out);
    out
}

fn main() {
    let routes: Vec<Preset> = Preset::ALL
        .into_iter()
        .filter(|p| p.random_route_twin() == *p)
        .collect();
    let surveys: Vec<Preset> = Preset::ALL
        .into_iter()
        .filter(|p| p.random_route_twin() != *p)
        .collect();
    let tables: Vec<_> = routes.iter().map(|p| params(*p)).collect();

    println!("| parameter | {} |", join(&routes));
    println!("|---|{}", "---|".repeat(routes.len()));
    for key in tables[0].keys() {
        let cells: Vec<&str> = tables
            .iter()
            .map(|t| t.get(key).map_or("-", String::as_str))
            .collect();
        println!("| `{key}` | {} |", cells.join(" | "));
    }

    println!();
    println!("| survey preset | parameter | value (its random-route twin's) |");
    println!("|---|---|---|");
    for p in surveys {
        let (mine, twin) = (params(p), params(p.random_route_twin()));
        let mut keys: Vec<&String> = mine.keys().chain(twin.keys()).collect();
        keys.sort();
        keys.dedup();
        for key in keys {
            let (a, b) = (mine.get(key), twin.get(key));
            if a != b {
                println!(
                    "| `{p}` | `{key}` | {} ({}) |",
                    a.map_or("-", String::as_str),
                    b.map_or("-", String::as_str)
                );
            }
        }
    }
}

fn join(ps: &[Preset]) -> String {
    ps.iter()
        .map(|p| format!("`{p}`"))
        .collect::<Vec<_>>()
        .join(" | ")
}
