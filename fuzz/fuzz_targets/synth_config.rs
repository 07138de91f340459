//! Synthetic-data TOML -> `SynthConfig::from_toml_str`; an accepted config must round-trip.
#![no_main]
use libfuzzer_sys::fuzz_target;
use magcore::synth::SynthConfig;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(cfg) = SynthConfig::from_toml_str(text, "fuzz.toml") {
        let back = SynthConfig::from_toml_str(&cfg.to_toml(), "again.toml").expect("round trip");
        assert_eq!(back.walks, cfg.walks);
    }
});
