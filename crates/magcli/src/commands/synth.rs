//! `magcli synth`: write a synthetic building in the MagPIE layout, with building.json, the
//! generator settings (synth.toml) and a PNG map of |B| with the walks drawn on it.
use anyhow::{Context, Result};
use magcore::synth::{self, FieldLevel, Preset, SynthConfig};

use crate::cli::SynthArgs;
use crate::exit::usage;

/// Runs `magcli synth`.
pub fn run(a: &SynthArgs) -> Result<()> {
    let preset = Preset::from_name(&a.preset).map_err(|e| usage(format!("--preset: {e}")))?;
    let mut cfg = match &a.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| usage(format!("--config {}: {e}", p.display())))?;
            SynthConfig::from_toml_over(&preset.config(), &text, p)?
        }
        None => preset.config(),
    };
    if let Some(name) = &a.field_level {
        FieldLevel::from_name(name)
            .map_err(|e| usage(format!("--field-level: {e}")))?
            .apply(&mut cfg);
    }
    let seed = a.seed.unwrap_or_else(|| preset.default_seed());
    let pb = crate::progress::spinner(&format!("generating {}", a.preset));
    let t = std::time::Instant::now();
    let data = synth::generate(&cfg, seed).with_context(|| format!("generating {}", a.preset))?;
    pb.finish_and_clear();
    let gen_s = t.elapsed().as_secs_f64();
    synth::write_magpie(&data, &a.out).with_context(|| format!("writing {}", a.out.display()))?;
    // The settings the data came from, so that a folder tells how to make it again.
    let settings = a.out.join("synth.toml");
    let header = format!(
        "# The generator settings of these data ({}, generator version {}); this writes them\n\
         # again: magcli synth --preset {} --config synth.toml --seed {seed} --out DIR\n",
        a.preset,
        synth::GENERATOR_VERSION,
        a.preset
    );
    magcore::durable::write_atomic(&settings, format!("{header}{}", cfg.to_toml()).as_bytes())?;
    let map = a.out.join("map.png");
    crate::plot::building_map(&data, &map).with_context(|| format!("drawing {}", map.display()))?;
    let minutes: f64 = data.traces.iter().map(|t| t.duration_s()).sum::<f64>() / 60.0;
    let metres: f64 = data.traces.iter().filter_map(|t| t.distance_m()).sum();
    println!(
        "{}: {} walks, {:.1} minutes, {:.0} m, seed {seed}, generated in {gen_s:.2} s -> {}",
        a.preset,
        data.traces.len(),
        minutes,
        metres,
        a.out.display()
    );
    if let Some(h) = synth::HoldStats::of(&data.traces) {
        println!("{}", h.describe());
    }
    Ok(())
}
