//! `magcli info`: what a data set holds.
use anyhow::Result;
use magcore::io::summary::summarize;
use magcore::synth::HoldStats;

use crate::cli::InfoArgs;
use crate::data;

/// Runs `magcli info`.
pub fn run(a: &InfoArgs) -> Result<()> {
    let loaded = data::load(&a.source)?;
    let s = summarize(&loaded.traces);
    // How the phone was held, where the data carry true attitudes (synthetic buildings).
    let hold = HoldStats::of(&loaded.traces);
    if a.json {
        let mut v = serde_json::to_value(&s)?;
        if let Some(o) = v.as_object_mut() {
            o.insert("dataset".into(), serde_json::to_value(loaded.dataset)?);
            o.insert("fingerprint".into(), loaded.fingerprint.clone().into());
            o.insert(
                "warnings".into(),
                serde_json::to_value(&loaded.report.warnings)?,
            );
            o.insert(
                "repairs".into(),
                serde_json::to_value(&loaded.report.repairs)?,
            );
            o.insert("hold".into(), serde_json::to_value(&hold)?);
        }
        println!("{}", serde_json::to_string(&v)?);
        return Ok(());
    }
    println!(
        "{} ({}), fingerprint {}",
        loaded.label,
        loaded.dataset.map_or("no traces", |d| d.name()),
        &loaded.fingerprint[..12]
    );
    print!("{}", s.to_table());
    for g in &s.groups {
        println!(
            "units {}/{}: {}",
            g.building,
            g.floor.as_deref().unwrap_or("-"),
            g.units
        );
    }
    if let Some(h) = &hold {
        println!("{}", h.describe());
    }
    for w in &loaded.report.warnings {
        println!("warning: {w}");
    }
    for (k, v) in &loaded.report.repairs {
        println!("repaired: {k} = {v}");
    }
    Ok(())
}
