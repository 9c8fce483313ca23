//! Any bytes as the 16-byte attachment of a state put: refused unless 16 bytes long, and
//! then read back exactly.
#![no_main]

use common::wire::attachment::{Attachment, LEN};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    match Attachment::decode(data) {
        Ok(a) => assert_eq!(&a.encode()[..], data),
        Err(e) => assert_ne!(data.len(), LEN, "{e}"),
    }
});
