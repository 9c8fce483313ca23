//! The process runtime shared by the `agent` and `leader` binaries (and by `coop sim` for
//! recording): the fixed-step real-time loop ([`rt`]), the Zenoh transport ([`transport`])
//! and the MCAP recorder ([`record`]). Nothing here knows control theory: that is `common`.

#[cfg(feature = "transport")]
pub mod process;
pub mod record;
pub mod replay;
pub mod rt;
#[cfg(feature = "transport")]
pub mod transport;
