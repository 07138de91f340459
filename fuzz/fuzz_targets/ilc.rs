//! ILC 2.0 trace bytes -> `magcore::io::ilc::parse_bytes` must return Ok or Err, never panic.
#![no_main]
use std::path::Path;

use libfuzzer_sys::fuzz_target;
use magcore::io::{ReadOptions, ilc};

fuzz_target!(|data: &[u8]| {
    let path = Path::new("site/F1/path_data_files/fuzz.txt");
    if let Ok(ds) = ilc::parse_bytes(data, path, &ReadOptions::default()) {
        for t in &ds.traces {
            assert!(t.validate().is_ok(), "reader returned an invalid trace");
        }
    }
});
