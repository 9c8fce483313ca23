//! Any text as a scenario file: a scenario or an error naming the field, never a panic
//! (the parser, the line finder and every validation check).
#![no_main]

use common::scenario::Scenario;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Err(e) = Scenario::from_str(text, "fuzz.toml", &[]) {
        assert!(!e.to_string().is_empty());
    }
});
