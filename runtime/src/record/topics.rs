//! Names of the channels a recorder creates for the process's own records.
//!
//! Sent and received wire messages are recorded on channels named after their Zenoh key
//! expressions (built by `crate::transport`); the records a process makes about itself
//! follow the same `coop/<scenario>/<node>/...` shape so that one topic prefix selects
//! everything about one node, across files.

/// `coop/<scenario>/<node>/control`: [`super::ControlStep`] of node `node`, one per step.
/// The simulator writes one such channel per node into its single file.
pub fn control(scenario: &str, node: u32) -> String {
    format!("coop/{scenario}/{node}/control")
}

/// `coop/<scenario>/<node>/rx_events`: [`super::RxEvent`] for every message node `node`
/// received (the receiving node names the channel, the sender is in the message).
pub fn rx_events(scenario: &str, node: u32) -> String {
    format!("coop/{scenario}/{node}/rx_events")
}

/// `coop/<scenario>/<node>/refused`: [`super::RefusedPayload`] for every message node
/// `node` received and refused on arrival, bytes as received.
pub fn refused(scenario: &str, node: u32) -> String {
    format!("coop/{scenario}/{node}/refused")
}

/// `coop/<scenario>/<node>/inputs`: [`super::LoopInput`] of node `node`'s loop, what
/// `coop replay` feeds back.
pub fn inputs(scenario: &str, node: u32) -> String {
    format!("coop/{scenario}/{node}/inputs")
}

/// `coop/<scenario>/<node>/loop_stats`: [`super::LoopStats`] of node `node`'s loop.
pub fn loop_stats(scenario: &str, node: u32) -> String {
    format!("coop/{scenario}/{node}/loop_stats")
}

/// `coop/<scenario>/<process>/recorder_stats`: [`super::RecorderStats`] of this file's
/// recorder; `process` is the node id, or `sim` for the simulator (see
/// [`super::RecorderMeta::process_segment`]).
pub fn recorder_stats(scenario: &str, process: &str) -> String {
    format!("coop/{scenario}/{process}/recorder_stats")
}

#[cfg(test)]
mod tests {
    #[test]
    fn shapes() {
        assert_eq!(super::control("ch5", 3), "coop/ch5/3/control");
        assert_eq!(super::rx_events("ch5", 0), "coop/ch5/0/rx_events");
        assert_eq!(super::loop_stats("x", 2), "coop/x/2/loop_stats");
        assert_eq!(super::inputs("x", 2), "coop/x/2/inputs");
        assert_eq!(super::refused("x", 4), "coop/x/4/refused");
        assert_eq!(
            super::recorder_stats("x", "sim"),
            "coop/x/sim/recorder_stats"
        );
    }
}
