//! Any bytes as a recording given to `coop analyze`: read as far as it goes, every message
//! decoded by its schema; an error or a partial result, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use runtime::record::Recording;

fuzz_target!(|data: &[u8]| {
    // The reader takes a file, as `coop analyze` does: one per fuzzing process.
    let path = std::env::temp_dir().join(format!("coop-fuzz-{}.mcap", std::process::id()));
    std::fs::write(&path, data).expect("write the input");
    if let Ok(rec) = Recording::read(&path) {
        let _ = rec.is_complete();
        for topic in rec.counts_by_topic().keys() {
            for m in rec.messages_on(topic) {
                let _ = m.decode();
            }
        }
    }
});
