//! `coop_msgs/msg/ControlStep`: one control step of one node, from [`StepTelemetry`].

use super::{decode, encode_into, DecodeError, RECORD_VERSION};
use common::sample::MAX_DIM;
use common::telemetry::{StepTelemetry, MAX_STATE};
use serde::{Deserialize, Serialize};

/// One control step as recorded: the [`StepTelemetry`] fields, with the arrays cut to the
/// node's dimension so that plots show only meaningful components.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ControlStep {
    /// Layout version, [`RECORD_VERSION`].
    pub version: u16,
    /// Node id (1..=N).
    pub node: u32,
    /// Scenario time at the start of the step, s.
    pub t: f64,
    /// Control input applied over the step (`dim` values).
    pub u: Vec<f64>,
    /// Position part of the local synchronisation error, Eq. (5.3) / (3.5).
    pub e: Vec<f64>,
    /// Sliding error (3.8) or IP-filtered error (4.17).
    pub r: Vec<f64>,
    /// Position part of `x_i - o_i - x_0`, `o_i` the formation offset (0 outside a
    /// formation); NaN where the leader is unknown.
    pub tracking: Vec<f64>,
    /// Frobenius norms of the NN weight matrices.
    pub nn_norms: [f64; 2],
    /// Chapter-3 indicator `I_i` of Eq. (3.26); NaN for other controllers.
    pub indicator: f64,
    /// The node's live path from the leader, in links; 255: none (the warning).
    pub leader_hops: u8,
    /// Plant state at the start of the step (model coordinates).
    pub state: Vec<f64>,
}

impl ControlStep {
    /// Schema name in MCAP and Foxglove.
    pub const SCHEMA_NAME: &'static str = "coop_msgs/msg/ControlStep";

    /// `ros2msg` schema text.
    pub const SCHEMA: &'static str = "\
# One control step of one node (coop StepTelemetry); arrays hold dim (or state_len) values.
uint16 version
uint32 node
float64 t          # scenario time at the start of the step, s
float64[] u        # control input applied over the step
float64[] e        # position part of the local synchronisation error
float64[] r        # sliding / IP-filtered error
float64[] tracking # position part of x_i - x_0, NaN when the leader is unknown
float64[2] nn_norms
float64 indicator  # chapter-3 indicator I_i, NaN for other controllers
uint8 leader_hops  # live path from the leader, in links; 255: none (the warning)
float64[] state    # plant state at the start of the step
";

    /// Overwrites `self` with `s`, reusing the vectors' storage (no allocation once they
    /// have grown to the node's dimension): the writer thread keeps one instance.
    pub fn fill_from(&mut self, s: &StepTelemetry) {
        let dim = (s.dim as usize).min(MAX_DIM);
        let state_len = (s.state_len as usize).min(MAX_STATE);
        self.version = RECORD_VERSION;
        self.node = s.node;
        self.t = s.t;
        for (v, src) in [
            (&mut self.u, &s.u),
            (&mut self.e, &s.e),
            (&mut self.r, &s.r),
            (&mut self.tracking, &s.tracking),
        ] {
            v.clear();
            v.extend_from_slice(&src[..dim]);
        }
        self.nn_norms = s.nn_norms;
        self.indicator = s.indicator;
        self.leader_hops = s.leader_hops;
        self.state.clear();
        self.state.extend_from_slice(&s.state[..state_len]);
    }

    /// The recorded form of `s`.
    pub fn from_telemetry(s: &StepTelemetry) -> Self {
        let mut m = ControlStep::default();
        m.fill_from(s);
        m
    }

    /// CDR bytes of this message into `buf` (replacing its content).
    pub fn encode_into(&self, buf: &mut Vec<u8>) -> Result<(), cdr::Error> {
        encode_into(self, buf)
    }

    /// Decodes a payload and checks version and shapes.
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        const WHAT: &str = "ControlStep";
        let m: ControlStep = decode(WHAT, bytes, |m: &ControlStep| m.version)?;
        let dim = m.u.len();
        if dim > MAX_DIM || [m.e.len(), m.r.len(), m.tracking.len()] != [dim; 3] {
            return Err(DecodeError::Invalid {
                what: WHAT,
                reason: format!(
                    "u, e, r, tracking have {}, {}, {}, {} values (must be equal and <= {MAX_DIM})",
                    dim,
                    m.e.len(),
                    m.r.len(),
                    m.tracking.len()
                ),
            });
        }
        if m.state.len() > MAX_STATE {
            return Err(DecodeError::Invalid {
                what: WHAT,
                reason: format!("{} state values (<= {MAX_STATE})", m.state.len()),
            });
        }
        // The step's time places it on the run's grid: a NaN one would sort after every
        // other and end the analysed horizon at 0.
        if !m.t.is_finite() {
            return Err(DecodeError::Invalid {
                what: WHAT,
                reason: format!("t = {} s is not finite", m.t),
            });
        }
        Ok(m)
    }

    /// Back to the fixed-size record (shapes were checked by [`ControlStep::decode`]).
    pub fn to_telemetry(&self) -> StepTelemetry {
        let dim = self.u.len().min(MAX_DIM);
        let state_len = self.state.len().min(MAX_STATE);
        let mut s = StepTelemetry::new(self.node, dim, state_len);
        s.t = self.t;
        s.u[..dim].copy_from_slice(&self.u[..dim]);
        s.e[..dim].copy_from_slice(&self.e[..dim]);
        s.r[..dim].copy_from_slice(&self.r[..dim]);
        s.tracking[..dim].copy_from_slice(&self.tracking[..dim]);
        s.nn_norms = self.nn_norms;
        s.indicator = self.indicator;
        s.leader_hops = self.leader_hops;
        s.state[..state_len].copy_from_slice(&self.state[..state_len]);
        s
    }
}

#[cfg(test)]
mod tests {
    use super::super::schema_check;
    use super::*;

    fn telemetry() -> StepTelemetry {
        let mut s = StepTelemetry::new(2, 2, 4);
        s.t = 0.125;
        s.u[..2].copy_from_slice(&[1.0, -1.0]);
        s.e[..2].copy_from_slice(&[0.5, 0.25]);
        s.r[..2].copy_from_slice(&[0.1, 0.2]);
        s.tracking[0] = 0.01;
        s.nn_norms = [3.0, 0.0];
        s.indicator = 1.0;
        s.leader_hops = 3;
        s.state[..4].copy_from_slice(&[1.0, 2.0, 3.0, 4.0]);
        s
    }

    #[test]
    fn schema_matches_struct_and_bytes() {
        let schema = schema_check::parse(ControlStep::SCHEMA_NAME, ControlStep::SCHEMA);
        schema_check::assert_fields::<ControlStep>(&schema, ControlStep::SCHEMA_NAME);
        let mut buf = Vec::new();
        ControlStep::from_telemetry(&telemetry())
            .encode_into(&mut buf)
            .unwrap();
        assert_eq!(schema_check::walk(&schema, &buf), buf.len());
    }

    #[test]
    fn round_trip_keeps_the_telemetry() {
        let s = telemetry();
        let mut buf = Vec::new();
        ControlStep::from_telemetry(&s)
            .encode_into(&mut buf)
            .unwrap();
        let back = ControlStep::decode(&buf).unwrap().to_telemetry();
        // NaN != NaN, so compare the bit patterns.
        assert_eq!(format!("{back:?}"), format!("{s:?}"));
    }

    #[test]
    fn bad_shapes_times_and_versions_are_errors() {
        let mut m = ControlStep::from_telemetry(&telemetry());
        m.e.push(1.0);
        let mut buf = Vec::new();
        m.encode_into(&mut buf).unwrap();
        assert!(matches!(
            ControlStep::decode(&buf),
            Err(DecodeError::Invalid { .. })
        ));
        let mut m = ControlStep::from_telemetry(&telemetry());
        m.t = f64::NAN;
        m.encode_into(&mut buf).unwrap();
        assert!(matches!(
            ControlStep::decode(&buf),
            Err(DecodeError::Invalid { reason, .. }) if reason.contains("not finite")
        ));
        let mut m = ControlStep::from_telemetry(&telemetry());
        m.version = 7;
        m.encode_into(&mut buf).unwrap();
        assert_eq!(
            ControlStep::decode(&buf),
            Err(DecodeError::Version {
                what: "ControlStep",
                got: 7
            })
        );
        assert!(ControlStep::decode(&buf[..10]).is_err());
    }
}
