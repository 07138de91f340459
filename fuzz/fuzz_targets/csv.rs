//! CSV trace text -> `magcore::io::csv::parse_str`; with and without a valid header line.
#![no_main]
use std::path::Path;

use libfuzzer_sys::fuzz_target;
use magcore::io::{ReadOptions, csv};

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let opts = ReadOptions::default();
    let with_header = format!("t,mx,my,mz,ax,ay,az,gx,gy,gz,x,y\n{text}");
    for t in [&text[..], &with_header[..]] {
        if let Ok(ds) = csv::parse_str(t, Path::new("fuzz.csv"), &opts) {
            for tr in &ds.traces {
                assert!(tr.validate().is_ok(), "reader returned an invalid trace");
            }
        }
    }
});
