//! proto: the only crate that names MAVLink wire types (pinned `mavlink`, common dialect,
//! MAVLink 2). `sitl` and `offboard` see the domain types of [`types`].
//!
//! - [`wire`] (pure): datagram parsing with counted errors ([`FrameParser`], [`parse_datagram`]),
//!   vehicle-side translation ([`translate`] -> [`Inbound`] or [`Rejected`]), encoding
//!   ([`Encoder`], [`Outbound`]), offboard-side decoding ([`translate_telemetry`]).
//! - [`signing`] (pure): keys, [`Signer`], [`Verifier`] with replay protection.
//! - [`link`] (tokio): [`UdpLink`] answering every peer. [`tlog`]: [`TlogWriter`].
//! - [`fleet_link`] (pure): the fleet link's envelope (many vehicles' frames per datagram).
//! - [`net`]: batched datagram I/O ([`net::RecvBatch`], [`net::send_batch`]: `recvmmsg` /
//!   `sendmmsg` on Linux), socket buffer sizing and the kernel's drop count.
//! - [`clock`]: the calling thread's on-CPU time (the benchmarks' per-core figures).
//! - [`logging`]: the `tracing` subscriber both binaries install (`-v`/`-q`, `RUST_LOG`).
//! - [`ulog`] (pure): [`UlogEncoder`], PX4's ULog flight-log format.
//! - [`endpoint`] (pure but for name resolution): the one [`Endpoint`] grammar
//!   (`udpin:`/`udpout:`/`udp://`/`HOST:PORT`) and the sysid rule [`vehicle_sysid`].
//! - [`attitude`] (pure): Euler <-> quaternion and the Euler-rate matrix Gamma of the paper's (2).
//! - Typed outbound commands: [`Command`] encodes to COMMAND_LONG/INT ([`Outbound::command_long`]).
//!
//! ```
//! use proto::{Encoder, FrameParser, Outbound, VehicleHeartbeat, FlightMode, SystemStatus, translate, Inbound};
//! let mut enc = Encoder::new(1, 1);
//! let mut bytes = Vec::new();
//! enc.encode(&Outbound::Heartbeat(VehicleHeartbeat { mode: FlightMode::Offboard, armed: true,
//!     system_status: SystemStatus::Active }), &mut bytes);
//! let mut parser = FrameParser::new();
//! let mut frames = Vec::new();
//! parser.parse(&bytes, &mut frames);
//! match translate(&frames[0], 2) {
//!     Ok(Inbound::Heartbeat { custom_mode, base_mode, .. }) => {
//!         assert_eq!(custom_mode, 393216);
//!         assert_eq!(base_mode, 157);
//!     }
//!     other => panic!("{other:?}"),
//! }
//! ```

pub mod attitude;
pub mod clock;
pub mod endpoint;
pub mod fleet_link;
pub mod link;
pub mod logging;
pub mod net;
pub mod signing;
pub mod tlog;
pub mod types;
pub mod ulog;
pub mod wire;

pub use endpoint::{vehicle_sysid, Endpoint, EndpointError, EndpointSyntax};
pub use link::{UdpLink, PEER_TIMEOUT};
pub use signing::{signing_timestamp, KeyError, Signer, SigningKey, Verifier};
pub use tlog::TlogWriter;
pub use types::*;
pub use ulog::UlogEncoder;
pub use wire::*;
