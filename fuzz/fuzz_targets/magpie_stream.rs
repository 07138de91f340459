//! One MagPIE stream file's text -> `magcore::io::magpie::parse_stream` for every
//! [`StreamKind`], then the whole trial builder with the same text as all four streams.
#![no_main]
use std::path::Path;

use libfuzzer_sys::fuzz_target;
use magcore::io::magpie::{StreamKind, parse_stream, parse_trial_str};
use magcore::io::{ReadOptions, ReadReport};

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let mut report = ReadReport::default();
    for kind in [
        StreamKind::Accel,
        StreamKind::Gyro,
        StreamKind::Mag,
        StreamKind::Gt,
    ] {
        if let Ok(s) = parse_stream(&text, Path::new("Output_x1.txt"), kind, &mut report) {
            assert!(
                s.t.windows(2).all(|w| w[0] < w[1]),
                "timestamps not increasing"
            );
            assert_eq!(s.values.len(), s.t.len() * s.width);
        }
    }
    // The first byte picks how the input is split into the four streams, so the trial
    // builder (unit detection, overlap, resampling) sees different streams too.
    let parts: Vec<&str> = if data.first().is_some_and(|b| b & 1 == 1) {
        text.splitn(4, '\u{1}').collect()
    } else {
        vec![&text; 4]
    };
    if let [a, g, m, t] = parts[..] {
        if let Ok(ds) = parse_trial_str(
            Path::new("csl/handheld"),
            1,
            [a, g, m, t],
            &ReadOptions::default(),
        ) {
            for t in &ds.traces {
                assert!(t.validate().is_ok(), "reader returned an invalid trace");
            }
        }
    }
});
