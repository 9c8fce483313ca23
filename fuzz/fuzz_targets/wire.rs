//! Any bytes as a state or start message, as a receiver sees them: `check_state` for the
//! shapes of the shipped scenarios, and `StartAnnouncement::decode`. Never a panic; a
//! state that passes re-encodes, on the heap or on the stack (what the loop's inbox
//! flips for netem corruption) alike, to a payload that passes to the same sample.
#![no_main]

use common::wire::{check_state, NodeState, StartAnnouncement};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // On the key of the node it claims to be, so that a valid state gets past the id check.
    let source = NodeState::decode_sample(data).map_or(1, |s| s.node);
    for shape in [(1, 1), (1, 2), (2, 2), (2, 3), (6, 2)] {
        if let Ok(s) = check_state(data, source, shape) {
            let bytes = NodeState::from_sample(&s).encode();
            let mut wire = [0xa5; NodeState::MAX_ENCODED_LEN];
            let len = NodeState::encode_sample_into(&s, &mut wire);
            assert_eq!(&wire[..len], &bytes[..]);
            let again = check_state(&bytes, source, shape)
                .expect("a re-encoded valid state is valid");
            assert_eq!(
                again.flat().collect::<Vec<_>>(),
                s.flat().collect::<Vec<_>>()
            );
            assert_eq!((again.seq, again.t, again.hops), (s.seq, s.t, s.hops));
        }
    }
    if let Ok(a) = StartAnnouncement::decode(data) {
        let again = StartAnnouncement::decode(&a.encode()).expect("re-encoded start decodes");
        assert_eq!(again.encode(), a.encode());
    }
});
