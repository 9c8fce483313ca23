//! Issue 9, property tests of the wire format: every valid state and start announcement
//! survives encode/decode unchanged, and the receive checks give an answer (a sample or a
//! reason), never a panic, for any bytes: arbitrary ones, and valid messages cut or with
//! a bit flipped anywhere.

use common::sample::{Sample, MAX_DIM, MAX_ORDER};
use common::wire::{check_state, NodeState, StartAnnouncement, StateReject, Time};
use proptest::prelude::*;

/// Any sample the senders can publish: shapes within the limits, finite values, stamps
/// the wire's `builtin_interfaces/Time` holds (it clamps others).
fn sample() -> impl Strategy<Value = Sample> {
    (
        1..=MAX_DIM,
        1..=MAX_ORDER,
        0..=20u32,
        any::<u64>(),
        Time::RANGE_NS.0..=Time::RANGE_NS.1,
        any::<u8>(),
    )
        .prop_flat_map(|(dim, orders, node, seq, stamp, hops)| {
            (
                Just((dim, orders, node, seq, stamp, hops)),
                proptest::collection::vec(-1e12..1e12f64, dim * orders),
                -1e6..1e6f64,
                0.0..1e6f64,
            )
        })
        .prop_map(|((dim, orders, node, seq, stamp, hops), x, t, q)| {
            let mut s = Sample::zeros(node, dim, orders);
            (s.seq, s.stamp_ns, s.t, s.q) = (seq, stamp, t, q);
            // Any u8 is a hops value (NO_LEADER_PATH = 255 is "none"); the leader's is 0.
            s.hops = if node == 0 { 0 } else { hops };
            for (i, v) in x.into_iter().enumerate() {
                s.x[i / dim][i % dim] = v;
            }
            s
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn a_state_survives_encode_and_decode(s in sample()) {
        let bytes = NodeState::from_sample(&s).encode();
        prop_assert_eq!(NodeState::decode_sample(&bytes), Ok(s));
        let shape = (s.dim as usize, s.orders as usize);
        prop_assert_eq!(check_state(&bytes, s.node, shape), Ok(s));
    }

    #[test]
    fn a_start_announcement_survives_encode_and_decode(
        stamp in Time::RANGE_NS.0..=Time::RANGE_NS.1,
        start in Time::RANGE_NS.0..=Time::RANGE_NS.1,
        name in "[a-z0-9_-]{1,40}",
        duration in 1e-3..1e6f64,
    ) {
        let a = StartAnnouncement::new(stamp, start, &name, duration);
        prop_assert_eq!(StartAnnouncement::decode(&a.encode()), Ok(a));
    }

    /// The CDR decoder stops at the message's end: bytes after it make the payload one no
    /// sender wrote, refused as malformed.
    #[test]
    fn a_state_with_bytes_after_it_is_malformed(
        s in sample(), tail in proptest::collection::vec(any::<u8>(), 1..64),
    ) {
        let mut bytes = NodeState::from_sample(&s).encode();
        bytes.extend_from_slice(&tail);
        let shape = (s.dim as usize, s.orders as usize);
        let got = check_state(&bytes, s.node, shape).map_err(|(reason, _)| reason);
        prop_assert_eq!(got, Err(StateReject::Malformed));
    }

    #[test]
    fn any_bytes_get_an_answer_never_a_panic(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
        let _ = check_state(&bytes, 3, (2, 3));
        let _ = StartAnnouncement::decode(&bytes);
    }

    #[test]
    fn a_cut_or_flipped_state_is_refused_or_still_valid(
        s in sample(), cut in any::<prop::sample::Index>(), bit in any::<prop::sample::Index>(),
    ) {
        let bytes = NodeState::from_sample(&s).encode();
        let shape = (s.dim as usize, s.orders as usize);
        let cut = &bytes[..cut.index(bytes.len())];
        prop_assert!(check_state(cut, s.node, shape).is_err(), "a strict prefix never decodes");
        let mut flipped = bytes.clone();
        let b = bit.index(bytes.len() * 8);
        flipped[b / 8] ^= 1 << (b % 8);
        match check_state(&flipped, s.node, shape) {
            // The flip hit a value (or a padding byte): a valid sample of the same shape.
            Ok(got) => prop_assert!(got.is_finite() && got.node == s.node),
            Err((reason, detail)) => prop_assert!(
                StateReject::ALL.contains(&reason) && !detail.is_empty()
            ),
        }
    }
}
