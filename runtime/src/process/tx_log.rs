//! Recording what a process sends: the publisher thread hands every put's exact bytes to
//! the recorder (log time = when it was sent, publish time = the sample's stamp).

use crate::record::{Direction, MessageSchema, RecordHandle};
use crate::transport::publisher::SentObserver;
use crate::transport::start::AnnouncementObserver;
use crate::transport::wall_clock_ns;
use common::sample::Sample;
use common::wire::StartAnnouncement;
use std::sync::Arc;

/// An observer for [`StatePublisher::spawn`](crate::transport::publisher::StatePublisher::spawn)
/// that records each sent `NodeState` on channel `key`; `None` when not recording.
pub fn tx_logger(record: Option<RecordHandle>, key: String) -> Option<SentObserver> {
    let rec = record?;
    let key: Arc<str> = key.into();
    Some(Box::new(move |s: &Sample, bytes: &[u8]| {
        let now = wall_clock_ns().max(0) as u64;
        rec.message(
            Direction::Tx,
            Arc::clone(&key),
            MessageSchema::NODE_STATE,
            now,
            s.stamp_ns.max(0) as u64,
            bytes.to_vec(),
        );
    }))
}

/// An observer for [`StartBeacon::spawn`](crate::transport::start::StartBeacon::spawn)
/// that records each start announcement put on channel `key` (log time = when it was
/// sent, publish time = its stamp); `None` when not recording.
pub fn start_logger(record: Option<RecordHandle>, key: String) -> Option<AnnouncementObserver> {
    let rec = record?;
    let key: Arc<str> = key.into();
    Some(Box::new(move |a: &StartAnnouncement, bytes: &[u8]| {
        let now = wall_clock_ns().max(0) as u64;
        rec.message(
            Direction::Tx,
            Arc::clone(&key),
            MessageSchema::START_ANNOUNCEMENT,
            now,
            a.stamp.as_ns().max(0) as u64,
            bytes.to_vec(),
        );
    }))
}
