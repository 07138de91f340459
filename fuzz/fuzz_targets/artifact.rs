//! Model artifact files -> `magnet_model::artifact::load`. The input is split at the
//! separator `\n--8<--\n` into weights.bpk, config.json and meta.json (missing parts mean
//! missing files), written to a per-process temporary directory. When the input's meta part
//! is literally `auto`, a valid meta.json with the right checksum is written instead, so the
//! fuzzer reaches the config checks and burn's record loader.
#![no_main]
use std::path::PathBuf;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use magnet_model::artifact::{self, CONFIG_FILE, FORMAT_VERSION, META_FILE, WEIGHTS_FILE};

const SEP: &[u8] = b"\n--8<--\n";

fn dir() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = std::env::temp_dir().join(format!("magloc-fuzz-artifact-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("temp dir");
        d
    })
}

fn split(data: &[u8]) -> Vec<&[u8]> {
    let mut out = Vec::new();
    let mut rest = data;
    while let Some(i) = rest.windows(SEP.len()).position(|w| w == SEP) {
        out.push(&rest[..i]);
        rest = &rest[i + SEP.len()..];
    }
    out.push(rest);
    out
}

fuzz_target!(|data: &[u8]| {
    let d = dir();
    let parts = split(data);
    for (i, name) in [WEIGHTS_FILE, CONFIG_FILE, META_FILE]
        .into_iter()
        .enumerate()
    {
        let p = d.join(name);
        let _ = std::fs::remove_file(&p);
        let Some(bytes) = parts.get(i) else { continue };
        if name == META_FILE && *bytes == b"auto" {
            let meta = serde_json::json!({
                "format_version": FORMAT_VERSION,
                "sha256_weights": artifact::sha256_hex(parts[0]),
                "seed": 1,
                "magloc_version": "fuzz",
            });
            std::fs::write(&p, meta.to_string()).expect("write meta");
        } else {
            std::fs::write(&p, bytes).expect("write part");
        }
    }
    let _ = artifact::load(d);
});
