//! Recording what a process sends: the publisher thread hands every put's exact bytes to
//! the recorder (log time = when it was sent, publish time = the message's stamp).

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
    logger(record, key, MessageSchema::NODE_STATE, |s: &Sample| {
        s.stamp_ns
    })
}

/// An observer for [`StartBeacon::spawn`](crate::transport::start::StartBeacon::spawn)
/// that records each start announcement put on channel `key`; `None` when not recording.
pub fn start_logger(record: Option<RecordHandle>, key: String) -> Option<AnnouncementObserver> {
    logger(
        record,
        key,
        MessageSchema::START_ANNOUNCEMENT,
        |a: &StartAnnouncement| a.stamp.as_ns(),
    )
}

/// What [`logger`] gives: the shape of [`SentObserver`] and [`AnnouncementObserver`].
type SentLog<T> = Box<dyn Fn(&T, &[u8]) + Send>;

/// Records each sent `T` (its bytes as put, `schema`) on channel `key`, publish time
/// `stamp_ns` of it (ns since the UNIX epoch); one shared topic string for all.
fn logger<T: 'static>(
    record: Option<RecordHandle>,
    key: String,
    schema: MessageSchema,
    stamp_ns: fn(&T) -> i64,
) -> Option<SentLog<T>> {
    let rec = record?;
    let key: Arc<str> = key.into();
    Some(Box::new(move |x: &T, bytes: &[u8]| {
        let now = wall_clock_ns().max(0) as u64;
        rec.message(
            Direction::Tx,
            Arc::clone(&key),
            schema,
            now,
            stamp_ns(x).max(0) as u64,
            bytes.to_vec(),
        );
    }))
}
