//! Issue 9, property tests of the wire format: every valid state and start announcement
//! survives encode/decode unchanged, and the receive checks give an answer (a sample or a
//! reason), never a panic, for any bytes: arbitrary ones, and valid messages cut or with
//! a bit flipped anywhere.

use common::sample::{Sample, MAX_DIM, MAX_ORDER};
use common::wire::{
    check_state, check_state_reason, NodeState, StartAnnouncement, StateReject, Time, WIRE_VERSION,
};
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

/// The verdict of the receive checks as they were written on the `cdr` crate's
/// deserialiser (before the heap-free reader, stop 29): the oracle the reader is held to.
fn cdr_verdict(
    bytes: &[u8],
    source: u32,
    (dim, orders): (usize, usize),
) -> Result<Sample, StateReject> {
    if let [0, 1, 0, 0, v0, v1, ..] = *bytes {
        if u16::from_le_bytes([v0, v1]) != WIRE_VERSION {
            return Err(StateReject::Version);
        }
    }
    if bytes.len() > NodeState::MAX_ENCODED_LEN {
        return Err(StateReject::Malformed);
    }
    let m: NodeState = cdr::deserialize(bytes).map_err(|_| StateReject::Malformed)?;
    if bytes.len() != NodeState::encoded_len(m.x.len()) {
        return Err(StateReject::Malformed);
    }
    if m.version != WIRE_VERSION {
        return Err(StateReject::Version);
    }
    let non_finite = !m.t.is_finite() || !m.q.is_finite() || m.x.iter().any(|v| !v.is_finite());
    let invalid = if non_finite {
        StateReject::NonFinite
    } else {
        StateReject::Shape
    };
    let d = m.dim as usize;
    if d == 0 || d > MAX_DIM {
        return Err(invalid);
    }
    if !m.x.len().is_multiple_of(d) || m.x.len() / d > MAX_ORDER || m.x.is_empty() {
        return Err(invalid);
    }
    if non_finite {
        return Err(invalid);
    }
    let mut s = Sample::zeros(m.node, d, m.x.len() / d);
    (s.seq, s.hops, s.q, s.t, s.stamp_ns) = (m.seq, m.hops, m.q, m.t, m.stamp.as_ns());
    for (i, v) in m.x.iter().enumerate() {
        s.x[i / d][i % d] = *v;
    }
    if s.node != source {
        return Err(StateReject::NodeMismatch);
    }
    if (d, s.orders as usize) != (dim, orders) {
        return Err(StateReject::Shape);
    }
    if s.q < 0.0 {
        return Err(StateReject::Implausible);
    }
    Ok(s)
}

/// The heap-free reader's verdict, as the subscriber (`check_state`) and the loop's
/// inbox (`check_state_reason`) give it.
fn verdicts(bytes: &[u8], source: u32, shape: (usize, usize)) -> [Result<Sample, StateReject>; 2] {
    [
        check_state(bytes, source, shape).map_err(|(reason, _)| reason),
        check_state_reason(bytes, source, shape),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Every single-bit flip of a valid state, at every bit of it (what netem corruption
    /// does), is judged as the `cdr` crate's decoder judged it, sample and reason alike;
    /// and the stack encoding the inbox flips is the wire's own, byte for byte.
    #[test]
    fn every_bit_flip_gets_the_cdr_decoders_verdict(s in sample(), other_edge in any::<bool>()) {
        let bytes = NodeState::from_sample(&s).encode();
        // A buffer holding anything before (the padding is not left to chance).
        let mut wire = [0xa5; NodeState::MAX_ENCODED_LEN];
        let len = NodeState::encode_sample_into(&s, &mut wire);
        prop_assert_eq!(&wire[..len], &bytes[..]);
        // The edge's own shape, or another (the flip then must also fail the shape check).
        let shape = if other_edge {
            ((s.dim as usize % MAX_DIM) + 1, s.orders as usize)
        } else {
            (s.dim as usize, s.orders as usize)
        };
        for b in 0..bytes.len() * 8 {
            let mut flipped = bytes.clone();
            flipped[b / 8] ^= 1 << (b % 8);
            let want = cdr_verdict(&flipped, s.node, shape);
            for got in verdicts(&flipped, s.node, shape) {
                prop_assert_eq!(&got, &want, "bit {} of {} bytes", b, bytes.len());
            }
        }
    }

    /// Arbitrary bytes, with or without a CDR header of either byte order in front, cut
    /// valid states, big-endian and parameter-list encodings and states with a tail: the
    /// same verdict as the `cdr` crate's decoder.
    #[test]
    fn any_payload_gets_the_cdr_decoders_verdict(
        s in sample(),
        noise in proptest::collection::vec(any::<u8>(), 0..260),
        header in 0..4u8,
        cut in any::<prop::sample::Index>(),
    ) {
        let shape = (s.dim as usize, s.orders as usize);
        let bytes = NodeState::from_sample(&s).encode();
        let be = cdr::serialize::<_, _, cdr::CdrBe>(&NodeState::from_sample(&s), cdr::Infinite).unwrap();
        let mut headed = vec![0, header, 0, 0];
        headed.extend_from_slice(&noise);
        let mut tailed = bytes.clone();
        tailed.extend_from_slice(&noise);
        // The parameter-list kinds (2: big-endian, 3: little-endian) of the same bytes,
        // which the `cdr` crate reads as plain CDR.
        let (mut pl_be, mut pl_le) = (be.clone(), bytes.clone());
        (pl_be[1], pl_le[1]) = (2, 3);
        let payloads = [
            noise.clone(),
            headed,
            bytes[..cut.index(bytes.len())].to_vec(),
            be,
            pl_be,
            pl_le,
            tailed,
        ];
        for p in &payloads {
            let want = cdr_verdict(p, s.node, shape);
            for got in verdicts(p, s.node, shape) {
                prop_assert_eq!(&got, &want, "{:?}", p);
            }
        }
    }
}

/// A value of any kind a corrupted or forged field can hold.
fn any_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        -10.0..10.0f64,
        any::<f64>(),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(-f64::INFINITY),
        Just(-1.0),
    ]
}

/// Any `NodeState` a sender could put on the wire, genuine or not: any version (mostly
/// this one), any stamp, `dim` and number of values (0 to 30, past the longest), NaN,
/// infinite and negative values, in any of the four encapsulations the `cdr` crate reads.
fn any_node_state() -> impl Strategy<Value = Vec<u8>> {
    (
        prop_oneof![3 => Just(WIRE_VERSION), 1 => any::<u16>()],
        (
            any::<i32>(),
            any::<u32>(),
            0..8u32,
            any::<u64>(),
            any::<u8>(),
        ),
        (any_value(), any_value(), 0..9u32),
        proptest::collection::vec(any_value(), 0..30),
        0..4u8,
    )
        .prop_map(
            |(version, (sec, nanosec, node, seq, hops), (q, t, dim), x, kind)| {
                let m = NodeState {
                    version,
                    stamp: Time { sec, nanosec },
                    node,
                    seq,
                    hops,
                    q,
                    t,
                    dim,
                    x,
                };
                let mut bytes = if kind % 2 == 1 {
                    cdr::serialize::<_, _, cdr::CdrLe>(&m, cdr::Infinite)
                } else {
                    cdr::serialize::<_, _, cdr::CdrBe>(&m, cdr::Infinite)
                }
                .unwrap();
                bytes[1] = kind;
                bytes
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]

    /// Whatever a `NodeState` holds (a version, shape, count or value that is refused, in
    /// either byte order), whole or with one bit flipped, judged from its own node's key
    /// on an edge of its own shape or of another: the `cdr` crate's decoder's verdict.
    #[test]
    fn any_node_state_gets_the_cdr_decoders_verdict(
        bytes in any_node_state(),
        flip in proptest::option::of(any::<prop::sample::Index>()),
        edge in prop_oneof![Just(None), (1..=MAX_DIM, 1..=MAX_ORDER).prop_map(Some)],
        other_key in any::<bool>(),
    ) {
        let mut bytes = bytes;
        if let Some(bit) = flip {
            let b = bit.index(bytes.len() * 8);
            bytes[b / 8] ^= 1 << (b % 8);
        }
        let claimed = cdr::deserialize::<NodeState>(&bytes).map_or(1, |m| m.node);
        let source = claimed + u32::from(other_key);
        let own = cdr::deserialize::<NodeState>(&bytes)
            .map(|m| (m.dim.max(1) as usize, m.x.len() / m.dim.max(1) as usize))
            .unwrap_or((2, 3));
        let shape = edge.unwrap_or(own);
        let want = cdr_verdict(&bytes, source, shape);
        for got in verdicts(&bytes, source, shape) {
            prop_assert_eq!(&got, &want);
        }
    }
}
