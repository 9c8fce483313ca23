//! `coop_msgs/StartAnnouncement`: the leader's word on when scenario time 0 is.

use super::{decode, encode, Time, WireError, WIRE_VERSION};
use serde::{Deserialize, Serialize};

/// Published by the leader until the run starts, so that every process maps wall-clock
/// time to the same scenario time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StartAnnouncement {
    /// Layout version, [`WIRE_VERSION`].
    pub version: u16,
    /// Leader's wall clock when it sent this.
    pub stamp: Time,
    /// Wall-clock instant of scenario time t = 0.
    pub start: Time,
    /// Scenario name, so that processes of different runs do not mix.
    pub scenario: String,
    /// Run duration, s.
    pub duration_s: f64,
}

impl StartAnnouncement {
    /// Schema name in MCAP and Foxglove.
    pub const SCHEMA_NAME: &'static str = "coop_msgs/msg/StartAnnouncement";

    /// `ros2msg` schema text.
    pub fn schema() -> String {
        format!(
            "# The leader's announcement of a run's start, repeated until the run ends.\n\
             uint16 version\n\
             builtin_interfaces/Time stamp  # leader's wall clock at this put\n\
             builtin_interfaces/Time start  # wall clock of t = 0\n\
             string scenario                # scenario name\n\
             float64 duration_s             # run length, s\n\
             ================================================================================\n\
             MSG: builtin_interfaces/Time\n{}",
            Time::SCHEMA
        )
    }

    /// A current-version announcement.
    pub fn new(stamp_ns: i64, start_ns: i64, scenario: &str, duration_s: f64) -> Self {
        StartAnnouncement {
            version: WIRE_VERSION,
            stamp: Time::from_ns(stamp_ns),
            start: Time::from_ns(start_ns),
            scenario: scenario.to_owned(),
            duration_s,
        }
    }

    /// CDR bytes of this message.
    pub fn encode(&self) -> Vec<u8> {
        encode(self)
    }

    /// Decodes and checks the version. The scenario name's declared length is checked
    /// against the payload first: the `cdr` crate allocates (and zeroes) a string's bytes
    /// before it reads them, so a forged length would cost up to 4 GiB per message.
    pub fn decode(bytes: &[u8]) -> Result<Self, WireError> {
        const WHAT: &str = "StartAnnouncement";
        // `version` (u16 padded to 4), `stamp` and `start` (8 bytes each), then the name.
        super::cdr_strings_fit(bytes, 20, 1).map_err(|reason| WireError::Malformed {
            what: WHAT,
            len: bytes.len(),
            reason: format!("scenario name: {reason}"),
        })?;
        let m: StartAnnouncement = decode(WHAT, bytes)?;
        if m.version != WIRE_VERSION {
            return Err(WireError::Version {
                what: WHAT,
                got: m.version,
            });
        }
        if !m.duration_s.is_finite() || m.duration_s <= 0.0 {
            return Err(WireError::Invalid {
                what: WHAT,
                reason: format!("duration {} s", m.duration_s),
            });
        }
        Ok(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let a = StartAnnouncement::new(5, 1_000_000_007, "ch5", 40.0);
        assert_eq!(StartAnnouncement::decode(&a.encode()).unwrap(), a);
        assert!(StartAnnouncement::decode(&[0, 1, 0, 0, 1]).is_err());
    }

    #[test]
    fn a_forged_name_length_is_refused_before_any_allocation() {
        let mut bytes = StartAnnouncement::new(5, 7, "ch5", 40.0).encode();
        bytes[24..28].copy_from_slice(&u32::MAX.to_le_bytes());
        let t = std::time::Instant::now();
        let e = StartAnnouncement::decode(&bytes).unwrap_err();
        assert!(
            e.to_string()
                .contains("scenario name: string 0 claims 4294967295 bytes"),
            "{e}"
        );
        assert!(
            t.elapsed() < std::time::Duration::from_millis(100),
            "{:?}",
            t.elapsed()
        );
    }
}
