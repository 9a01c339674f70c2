//! How to reach a vehicle: the one endpoint grammar of the workspace (sitl's `--api-base` /
//! `--gcs`, the fleet link, a scenario's `[[deployment.agents]]` vehicle/listen/forward) and the
//! sysid rule of a multi-vehicle `sitl`.
//!
//! Grammar (MAVSDK / mavlink-router style):
//!
//! | text                          | meaning                                            |
//! |-------------------------------|----------------------------------------------------|
//! | `udpin:HOST:PORT`, `udpin://HOST:PORT` | bind HOST:PORT, answer whoever sends to it |
//! | `udp://HOST:PORT`, `udp://:PORT` | as `udpin` (MAVSDK's listen form)               |
//! | `HOST:PORT`                   | as `udpin` where a bind is meant ([`Endpoint`]), a remote address where one is sent to ([`parse_remote`]) |
//! | `udpout:HOST:PORT`, `udpout://HOST:PORT` | send to HOST:PORT from an ephemeral port |
//!
//! An empty HOST (`udp://:14540`, `udpin::14540`) binds every interface; `udpout` needs a host.
//! HOST is an IPv4 address or a name; names resolve to their first IPv4 address.
//!
//! ```
//! use proto::endpoint::{Endpoint, vehicle_sysid};
//! let e: Endpoint = "udp://:14540".parse().unwrap();
//! assert_eq!(e.to_string(), "udpin:0.0.0.0:14540");
//! assert_eq!(e.bind_addr().port(), 14540);
//! assert_eq!(e.remote(), None);
//! let c: Endpoint = "udpout:127.0.0.1:14550".parse().unwrap();
//! assert_eq!(c.remote().unwrap().port(), 14550);
//! assert_eq!(vehicle_sysid(0), 1);
//! assert_eq!(vehicle_sysid(254), 1);
//! ```

use std::fmt;
use std::net::{SocketAddr, ToSocketAddrs};
use std::str::FromStr;

/// MAVLink system id of vehicle `index` (0-based) of a multi-vehicle `sitl`: `index % 254 + 1`,
/// so ids stay in 1..=254 (0 is broadcast, 255 the conventional GCS id) and repeat every 254
/// vehicles; a fleet larger than that tells vehicles apart by port, not by sysid.
pub fn vehicle_sysid(index: usize) -> u8 {
    // index % 254 < 254, so the sum fits u8.
    (index % 254) as u8 + 1
}

/// How to reach one vehicle (or peer).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Endpoint {
    /// Bind this address and answer whoever sends to it ("udpin"; PX4 SITL API link 14540+i).
    Listen(SocketAddr),
    /// Bind an ephemeral port and send to this address first ("udpout").
    Connect(SocketAddr),
}

/// The syntax of an endpoint text, checked without resolving the host: what a validator (a
/// scenario file) needs to compare endpoints and report bad ones before anything binds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EndpointSyntax<'a> {
    /// `udpin:`, `udp://` or no prefix (true); `udpout:` (false).
    pub listen: bool,
    /// Whether the text carried a prefix (`udpin:`, `udp://`, `udpout:`), false for `HOST:PORT`.
    pub prefixed: bool,
    /// The host as written: empty for "every interface".
    pub host: &'a str,
    /// The port (0 is accepted here: an ephemeral bind; [`check`] refuses it).
    pub port: u16,
}

/// A malformed or unresolvable endpoint text: the input and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EndpointError {
    /// The text as given.
    pub input: String,
    /// Why it is refused.
    pub reason: &'static str,
}

impl fmt::Display for EndpointError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "endpoint {:?}: {} (expected udpin:HOST:PORT, udpout:HOST:PORT, udp://:PORT or \
             HOST:PORT)",
            self.input, self.reason
        )
    }
}

impl std::error::Error for EndpointError {}

/// Why a port is refused (shared by [`syntax`] and [`check`], so both say the same).
const BAD_PORT: &str = "the port is not a number in 1..65535";

/// The pure grammar: prefix, host and port, no name resolution.
///
/// # Errors
/// The reason: no `:PORT`, a port that is not a u16, `udpout` without a host, or a host with
/// whitespace, `/` or `:` in it.
pub fn syntax(s: &str) -> Result<EndpointSyntax<'_>, &'static str> {
    let (listen, prefixed, rest) = if let Some(r) = s
        .strip_prefix("udpout://")
        .or_else(|| s.strip_prefix("udpout:"))
    {
        (false, true, r)
    } else if let Some(r) = s
        .strip_prefix("udpin://")
        .or_else(|| s.strip_prefix("udpin:"))
        .or_else(|| s.strip_prefix("udp://"))
    {
        (true, true, r)
    } else {
        (true, false, s)
    };
    let (host, port) = rest.rsplit_once(':').ok_or("not HOST:PORT")?;
    let port: u16 = port.parse().map_err(|_| BAD_PORT)?;
    if host.is_empty() && !listen {
        return Err("udpout needs a host");
    }
    if host.contains(|c: char| c.is_whitespace() || c == '/' || c == ':') {
        return Err("not a host name or IPv4 address");
    }
    Ok(EndpointSyntax {
        listen,
        prefixed,
        host,
        port,
    })
}

/// [`syntax`] for a configured endpoint (a scenario's vehicle/listen/forward): port 0 (an
/// ephemeral port nobody can address) is refused too.
///
/// # Errors
/// As [`syntax`], and the port reason for port 0.
pub fn check(s: &str) -> Result<EndpointSyntax<'_>, &'static str> {
    let e = syntax(s)?;
    if e.port == 0 {
        return Err(BAD_PORT);
    }
    Ok(e)
}

/// `host:port` to its first IPv4 address (empty host: 0.0.0.0).
fn resolve_ipv4(input: &str, host: &str, port: u16) -> Result<SocketAddr, EndpointError> {
    let err = |reason| EndpointError {
        input: input.to_string(),
        reason,
    };
    let host = if host.is_empty() { "0.0.0.0" } else { host };
    (host, port)
        .to_socket_addrs()
        .map_err(|_| err("not a HOST:PORT address (the host does not resolve)"))?
        .find(SocketAddr::is_ipv4)
        .ok_or_else(|| err("no IPv4 address"))
}

impl FromStr for Endpoint {
    type Err = EndpointError;

    /// Any form of the module's grammar; a bare `HOST:PORT` listens.
    fn from_str(s: &str) -> Result<Endpoint, EndpointError> {
        let e = syntax(s).map_err(|reason| EndpointError {
            input: s.to_string(),
            reason,
        })?;
        let addr = resolve_ipv4(s, e.host, e.port)?;
        Ok(if e.listen {
            Endpoint::Listen(addr)
        } else {
            Endpoint::Connect(addr)
        })
    }
}

/// A remote address that is sent to (sitl's `--gcs` / `--api-base`, an agent's forward list):
/// `udpout:HOST:PORT` or `HOST:PORT`, resolved to its first IPv4 address.
///
/// # Errors
/// The grammar's reasons; a listen prefix (`udpin:`, `udp://`) or an empty host, which name no
/// address to send to; a host that does not resolve.
pub fn parse_remote(s: &str) -> Result<SocketAddr, EndpointError> {
    let err = |reason| EndpointError {
        input: s.to_string(),
        reason,
    };
    let e = syntax(s).map_err(err)?;
    if e.listen && e.prefixed {
        return Err(err(
            "a remote address is sent to: write udpout:HOST:PORT or HOST:PORT",
        ));
    }
    if e.host.is_empty() {
        return Err(err("a remote address needs a host"));
    }
    resolve_ipv4(s, e.host, e.port)
}

impl Endpoint {
    /// The local address to bind: the listen address, or 0.0.0.0:0 (ephemeral) for a connect.
    pub fn bind_addr(&self) -> SocketAddr {
        match self {
            Endpoint::Listen(a) => *a,
            Endpoint::Connect(_) => SocketAddr::from(([0, 0, 0, 0], 0)),
        }
    }

    /// The address to send to first: `Some` for a connect, `None` for a listen (it answers
    /// whoever it hears).
    pub fn remote(&self) -> Option<SocketAddr> {
        match self {
            Endpoint::Listen(_) => None,
            Endpoint::Connect(a) => Some(*a),
        }
    }

    /// The socket address either way.
    pub fn addr(&self) -> SocketAddr {
        match self {
            Endpoint::Listen(a) | Endpoint::Connect(a) => *a,
        }
    }
}

impl fmt::Display for Endpoint {
    /// `udpin:IP:PORT` or `udpout:IP:PORT`: text [`Endpoint::from_str`] reads back to the same
    /// value.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Endpoint::Listen(a) => write!(f, "udpin:{a}"),
            Endpoint::Connect(a) => write!(f, "udpout:{a}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sa(s: &str) -> SocketAddr {
        s.parse().unwrap()
    }

    #[test]
    fn sysid_rule_wraps_at_254() {
        assert_eq!(vehicle_sysid(0), 1);
        assert_eq!(vehicle_sysid(1), 2);
        assert_eq!(vehicle_sysid(253), 254);
        assert_eq!(vehicle_sysid(254), 1);
        assert_eq!(vehicle_sysid(507), 254);
        assert_eq!(vehicle_sysid(508), 1);
        assert_eq!(vehicle_sysid(usize::MAX), (usize::MAX % 254) as u8 + 1);
        assert!((0..10_000).all(|i| (1..=254).contains(&vehicle_sysid(i))));
    }

    #[test]
    fn every_accepted_form_parses() {
        let l = |s| Endpoint::Listen(sa(s));
        let c = |s| Endpoint::Connect(sa(s));
        for (text, want) in [
            ("udpin:0.0.0.0:14540", l("0.0.0.0:14540")),
            ("udpin://127.0.0.1:14541", l("127.0.0.1:14541")),
            ("udpin::14540", l("0.0.0.0:14540")),
            ("udp://:14540", l("0.0.0.0:14540")),
            ("udp://127.0.0.1:14540", l("127.0.0.1:14540")),
            ("127.0.0.1:14540", l("127.0.0.1:14540")),
            (":14540", l("0.0.0.0:14540")),
            ("udpin:0.0.0.0:0", l("0.0.0.0:0")),
            ("localhost:14540", l("127.0.0.1:14540")),
            ("udpout:127.0.0.1:14550", c("127.0.0.1:14550")),
            ("udpout://10.1.2.3:65535", c("10.1.2.3:65535")),
            ("udpout:localhost:14550", c("127.0.0.1:14550")),
        ] {
            assert_eq!(text.parse::<Endpoint>(), Ok(want), "{text}");
        }
    }

    #[test]
    fn every_rejected_form_says_why() {
        for (text, reason) in [
            ("14540", "not HOST:PORT"),
            ("udpin:", "not HOST:PORT"),
            ("udpout:127.0.0.1", "not HOST:PORT"),
            ("127.0.0.1:", BAD_PORT),
            ("127.0.0.1:x", BAD_PORT),
            ("127.0.0.1:65536", BAD_PORT),
            ("127.0.0.1:-1", BAD_PORT),
            ("udpout::14550", "udpout needs a host"),
            ("udpout://:14550", "udpout needs a host"),
            ("tcp://1.2.3.4:5", "not a host name or IPv4 address"),
            ("bad host:5", "not a host name or IPv4 address"),
            ("[::1]:14540", "not a host name or IPv4 address"),
            (
                "no-such-host.invalid:14540",
                "not a HOST:PORT address (the host does not resolve)",
            ),
        ] {
            let e = text.parse::<Endpoint>().unwrap_err();
            assert_eq!(e.reason, reason, "{text}");
            assert_eq!(e.input, text);
            let shown = e.to_string();
            assert!(
                shown.contains(&format!("{text:?}")) && shown.contains(reason),
                "{shown}"
            );
            assert!(shown.contains("udpin:HOST:PORT"), "{shown}");
        }
    }

    #[test]
    fn syntax_is_pure_and_check_refuses_port_zero() {
        let s = syntax("udp://:14540").unwrap();
        assert_eq!(
            s,
            EndpointSyntax {
                listen: true,
                prefixed: true,
                host: "",
                port: 14540
            }
        );
        let s = syntax("no-such-host.invalid:7").unwrap();
        assert!(s.listen && !s.prefixed && s.host == "no-such-host.invalid" && s.port == 7);
        let s = syntax("udpout://gcs.local:14550").unwrap();
        assert!(!s.listen && s.prefixed && s.host == "gcs.local");
        assert_eq!(syntax("udpin:0.0.0.0:0").unwrap().port, 0);
        assert_eq!(check("udpin:0.0.0.0:0"), Err(BAD_PORT));
        assert_eq!(check("udpout::1"), Err("udpout needs a host"));
        assert!(check("udpin:0.0.0.0:1").is_ok());
    }

    #[test]
    fn display_round_trips() {
        for text in [
            "udpin:0.0.0.0:14540",
            "udp://:14541",
            "127.0.0.1:9",
            "udpout:127.0.0.1:14550",
            "udpout://10.0.0.7:1",
        ] {
            let e: Endpoint = text.parse().unwrap();
            let shown = e.to_string();
            assert!(shown.starts_with(if e.remote().is_some() {
                "udpout:"
            } else {
                "udpin:"
            }));
            assert_eq!(shown.parse::<Endpoint>(), Ok(e), "{text} -> {shown}");
        }
    }

    #[test]
    fn bind_and_remote() {
        let l: Endpoint = "udpin:127.0.0.1:14540".parse().unwrap();
        assert_eq!(l.bind_addr(), sa("127.0.0.1:14540"));
        assert_eq!(l.remote(), None);
        assert_eq!(l.addr(), sa("127.0.0.1:14540"));
        let c: Endpoint = "udpout:127.0.0.1:14550".parse().unwrap();
        assert_eq!(c.bind_addr(), sa("0.0.0.0:0"));
        assert_eq!(c.remote(), Some(sa("127.0.0.1:14550")));
        assert_eq!(c.addr(), sa("127.0.0.1:14550"));
    }

    #[test]
    fn remote_addresses() {
        assert_eq!(parse_remote("127.0.0.1:14550"), Ok(sa("127.0.0.1:14550")));
        assert_eq!(parse_remote("udpout:127.0.0.1:1"), Ok(sa("127.0.0.1:1")));
        assert_eq!(parse_remote("udpout://localhost:2"), Ok(sa("127.0.0.1:2")));
        assert_eq!(parse_remote("0.0.0.0:14550"), Ok(sa("0.0.0.0:14550")));
        for (text, reason) in [
            (
                "udpin:127.0.0.1:1",
                "a remote address is sent to: write udpout:HOST:PORT or HOST:PORT",
            ),
            (
                "udp://127.0.0.1:1",
                "a remote address is sent to: write udpout:HOST:PORT or HOST:PORT",
            ),
            (":14550", "a remote address needs a host"),
            ("udpout::1", "udpout needs a host"),
            ("127.0.0.1", "not HOST:PORT"),
            ("127.0.0.1:99999", BAD_PORT),
            ("x y:1", "not a host name or IPv4 address"),
        ] {
            assert_eq!(parse_remote(text).unwrap_err().reason, reason, "{text}");
        }
    }
}
