//! `builtin_interfaces/Time`, the ROS 2 timestamp.

use serde::{Deserialize, Serialize};

/// Wall-clock instant as ROS 2 writes it: seconds and nanoseconds since the UNIX epoch.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds since the UNIX epoch.
    pub sec: i32,
    /// Nanoseconds within the second, 0..1e9.
    pub nanosec: u32,
}

impl Time {
    /// `ros2msg` definition of this type.
    pub const SCHEMA: &'static str = "int32 sec\nuint32 nanosec\n";

    /// The earliest and latest instants the type holds, ns since the UNIX epoch (its
    /// `int32` seconds span 1901-12-13 to 2038-01-19).
    pub const RANGE_NS: (i64, i64) = (
        i32::MIN as i64 * 1_000_000_000,
        i32::MAX as i64 * 1_000_000_000 + 999_999_999,
    );

    /// From nanoseconds since the UNIX epoch; an instant outside [`Time::RANGE_NS`] is
    /// clamped to its nearest end (not wrapped around).
    pub fn from_ns(ns: i64) -> Self {
        let ns = ns.clamp(Self::RANGE_NS.0, Self::RANGE_NS.1);
        Time {
            sec: ns.div_euclid(1_000_000_000) as i32,
            nanosec: ns.rem_euclid(1_000_000_000) as u32,
        }
    }

    /// Nanoseconds since the UNIX epoch.
    pub fn as_ns(&self) -> i64 {
        self.sec as i64 * 1_000_000_000 + self.nanosec as i64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instants_round_trip_inside_the_range_and_clamp_outside() {
        for ns in [
            0,
            1,
            -1,
            1_700_000_000_123_456_789,
            Time::RANGE_NS.0,
            Time::RANGE_NS.1,
        ] {
            assert_eq!(Time::from_ns(ns).as_ns(), ns);
        }
        assert_eq!(Time::from_ns(i64::MAX).as_ns(), Time::RANGE_NS.1);
        assert_eq!(Time::from_ns(i64::MIN).as_ns(), Time::RANGE_NS.0);
    }
}
