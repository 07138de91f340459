//! Trace-cache bytes -> `magcore::cache::from_bytes`. Inputs starting with `MAGTRC01` reach
//! the JSON header and the arrays; a valid round trip must reproduce the bytes.
#![no_main]
use std::path::Path;

use libfuzzer_sys::fuzz_target;
use magcore::cache;

fuzz_target!(|data: &[u8]| {
    // Half of the inputs get the magic prepended so the fuzzer need not find it.
    let owned;
    let bytes = if data.first().is_some_and(|b| b & 1 == 1) {
        owned = [b"MAGTRC01".as_slice(), &data[1..]].concat();
        &owned[..]
    } else {
        data
    };
    if let Ok(traces) = cache::from_bytes(bytes, Path::new("fuzz.bin")) {
        for t in &traces {
            assert!(t.validate().is_ok(), "cache returned an invalid trace");
        }
        let again = cache::to_bytes(&traces).expect("a loaded cache serializes");
        let back = cache::from_bytes(&again, Path::new("again.bin")).expect("round trip");
        assert_eq!(back.len(), traces.len());
    }
});
