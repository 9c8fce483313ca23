//! A check of an MCAP record's length fields before the `mcap` crate parses it.
//!
//! The crate reserves a string's or byte array's declared length before reading it, so a
//! corrupted or forged length (u32 or u64, from the file) made it allocate gigabytes for a
//! record of a few bytes (found by `fuzz/run`, target `mcap`: a Metadata record asking
//! for 2.4 GB). Every variable-length field of a record lies inside the record, so a
//! length that runs past the record's end is corruption, refused here without allocating.
//! Layouts from the MCAP specification (<https://mcap.dev/spec>).

/// One field of a record layout.
#[derive(Clone, Copy)]
enum Field {
    /// `n` bytes of fixed-size fields.
    Fixed(usize),
    /// A string or byte array with a u32 length prefix (also a map of fixed-size entries
    /// by its u32 byte length).
    Len32,
    /// A byte array with a u64 length prefix.
    Len64,
    /// A map of string to string: u32 byte length, then strings (u32 length each).
    StrMap,
}

/// Whether every length-prefixed field of the record with opcode `op` and body `body` fits
/// inside it. Records without such fields (footer, message, summary offset, data end) and
/// opcodes this reader does not know always pass.
pub(super) fn fit(op: u8, body: &[u8]) -> bool {
    use Field::*;
    let layout: &[Field] = match op {
        0x01 => &[Len32, Len32],                   // header: profile, library
        0x03 => &[Fixed(2), Len32, Len32, Len32],  // schema
        0x04 => &[Fixed(4), Len32, Len32, StrMap], // channel
        0x06 => &[Fixed(28), Len32, Len64],        // chunk
        0x07 => &[Fixed(2), Len32],                // message index
        0x08 => &[Fixed(32), Len32, Fixed(8), Len32, Fixed(16)], // chunk index
        0x09 => &[Fixed(16), Len32, Len32, Len64, Fixed(4)], // attachment
        0x0A => &[Fixed(40), Len32, Len32],        // attachment index
        0x0B => &[Fixed(42), Len32],               // statistics
        0x0C => &[Len32, StrMap],                  // metadata
        0x0D => &[Fixed(16), Len32],               // metadata index
        _ => return true,
    };
    let mut rest = body;
    layout.iter().all(|f| match f {
        Fixed(n) => skip(&mut rest, *n),
        Len32 => len32(&mut rest).is_some_and(|n| skip(&mut rest, n)),
        Len64 => len64(&mut rest).is_some_and(|n| skip(&mut rest, n)),
        StrMap => len32(&mut rest).is_some_and(|n| {
            let Some((mut map, after)) = rest.split_at_checked(n) else {
                return false;
            };
            rest = after;
            while !map.is_empty() {
                if !len32(&mut map).is_some_and(|n| skip(&mut map, n)) {
                    return false;
                }
            }
            true
        }),
    })
}

/// Largest chunk (decompressed) and record this reader takes, bytes, unless the file is
/// larger: far above what a coop recorder's chunk (at most 1 s of a run) holds, a few MB,
/// and a bound on what a forged chunk or record length can make the reader allocate.
pub(super) const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// Drops `n` bytes from the front of `b`, if it has them.
fn skip(b: &mut &[u8], n: usize) -> bool {
    match b.split_at_checked(n) {
        Some((_, rest)) => {
            *b = rest;
            true
        }
        None => false,
    }
}

/// Reads a little-endian u32 length.
fn len32(b: &mut &[u8]) -> Option<usize> {
    let (head, rest) = b.split_first_chunk::<4>()?;
    *b = rest;
    usize::try_from(u32::from_le_bytes(*head)).ok()
}

/// Reads a little-endian u64 length.
fn len64(b: &mut &[u8]) -> Option<usize> {
    let (head, rest) = b.split_first_chunk::<8>()?;
    *b = rest;
    usize::try_from(u64::from_le_bytes(*head)).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn string(s: &str) -> Vec<u8> {
        let mut b = (s.len() as u32).to_le_bytes().to_vec();
        b.extend_from_slice(s.as_bytes());
        b
    }

    #[test]
    fn lengths_inside_the_record_pass_and_one_past_it_fails() {
        let mut map = string("k");
        map.extend(string("v"));
        let mut metadata = string("run");
        metadata.extend((map.len() as u32).to_le_bytes());
        metadata.extend(&map);
        assert!(fit(0x0C, &metadata));
        // The value's length one past the map, then far past the record.
        for forged in [2u32, 0x8f00_0000] {
            let mut bad = metadata.clone();
            let at = bad.len() - 5;
            bad[at..at + 4].copy_from_slice(&forged.to_le_bytes());
            assert!(!fit(0x0C, &bad), "{forged}");
        }
        assert!(!fit(0x0C, &metadata[..metadata.len() - 1]));
        let mut header = string("ros2");
        header.extend(string("coop"));
        assert!(fit(0x01, &header));
        assert!(!fit(0x01, &header[..3]));
        // Fixed layouts and unknown opcodes are left to the parser.
        assert!(fit(0x05, &[0; 3]) && fit(0x80, &[]));
    }
}
