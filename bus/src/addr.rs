//! Bus addresses: `socketcan:IFACE` (a SocketCAN interface such as `vcan0`
//! or `can0`) and `mem:NAME` (the in-process [`MemBus`] called `NAME`).
//!
//! ```
//! use srx_bus::addr::BusAddr;
//! assert_eq!(BusAddr::parse("socketcan:vcan0").unwrap(), BusAddr::SocketCan("vcan0".into()));
//! assert_eq!(BusAddr::parse("mem:demo").unwrap(), BusAddr::Mem("demo".into()));
//! assert!(BusAddr::parse("vcan0").is_err());
//! ```
//!
//! [`BusAddr::open`] opens the bus an address names: SocketCAN interfaces are
//! stamped by the kernel (the clock argument is not used for them), memory
//! buses by the given clock, and the same `mem:NAME` opened twice in one
//! process is the same bus ([`MemBus::named`]).

use super::mem::MemBus;
use super::socketcan::SocketCanBus;
pub use super::socketcan::{MAX_IFACE_LEN, check_iface};
use super::{AddressError, Bus, BusError, Clock};
use std::fmt;
use std::str::FromStr;
use std::sync::Arc;

/// Where a bus is.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum BusAddr {
    /// A SocketCAN interface by name (`vcan0`, `can0`).
    SocketCan(String),
    /// An in-process memory bus by name.
    Mem(String),
}

impl BusAddr {
    /// Parse `socketcan:IFACE` or `mem:NAME`.
    ///
    /// Interface names follow the kernel's rules: 1 to 15 bytes, no `/`, no
    /// whitespace, not `.` or `..`. Memory bus names are 1 to 64 printable
    /// characters without whitespace, `=` or `,` (the separators of `--map FROM=TO` and of
    /// lists, so `mem:x=y` or `mem:a,b` is a mistyped option, not a bus).
    pub fn parse(s: &str) -> Result<BusAddr, BusError> {
        let bad = |why: AddressError| BusError::BadAddress {
            addr: s.to_owned(),
            why,
        };
        let (scheme, rest) = s.split_once(':').ok_or_else(|| bad(AddressError::NoScheme))?;
        match scheme {
            "socketcan" => {
                check_iface(rest).map_err(bad)?;
                Ok(BusAddr::SocketCan(rest.to_owned()))
            }
            "mem" => {
                check_mem_name(rest).map_err(bad)?;
                Ok(BusAddr::Mem(rest.to_owned()))
            }
            other => Err(bad(AddressError::UnknownScheme(other.to_owned()))),
        }
    }

    /// Open the bus this address names. `clock` stamps frames on a memory
    /// bus (when this call creates it); SocketCAN frames carry kernel
    /// receive timestamps instead.
    pub fn open(&self, clock: Arc<dyn Clock>) -> Result<Box<dyn Bus>, BusError> {
        match self {
            BusAddr::SocketCan(iface) => Ok(Box::new(SocketCanBus::open(iface)?)),
            BusAddr::Mem(name) => Ok(Box::new(MemBus::named(name, clock).endpoint())),
        }
    }
}

impl fmt::Display for BusAddr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BusAddr::SocketCan(i) => write!(f, "socketcan:{i}"),
            BusAddr::Mem(n) => write!(f, "mem:{n}"),
        }
    }
}

impl FromStr for BusAddr {
    type Err = BusError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        BusAddr::parse(s)
    }
}

/// Characters a memory bus name may not hold: the separators of `--map FROM=TO` and of lists.
const MEM_RESERVED: [char; 2] = ['=', ','];

fn check_mem_name(name: &str) -> Result<(), AddressError> {
    if name.is_empty() {
        return Err(AddressError::EmptyMem);
    }
    if name.chars().count() > 64 {
        return Err(AddressError::MemTooLong);
    }
    if let Some(c) = name
        .chars()
        .find(|c| c.is_whitespace() || c.is_control() || MEM_RESERVED.contains(c))
    {
        return Err(AddressError::MemChar {
            name: name.to_owned(),
            c,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ManualClock;
    use srx_protocol::frame::Frame;
    use std::time::Duration;

    fn why(s: &str) -> String {
        match BusAddr::parse(s) {
            Err(BusError::BadAddress { addr, why }) => {
                assert_eq!(addr, s);
                why.to_string()
            }
            other => panic!("{s:?} parsed as {other:?}"),
        }
    }

    #[test]
    fn parses_both_schemes_and_prints_them_back() {
        for s in [
            "socketcan:vcan0",
            "socketcan:can0",
            "socketcan:a23456789012345",
            "mem:demo",
            "mem:x-1.2",
        ] {
            let a = BusAddr::parse(s).unwrap();
            assert_eq!(a.to_string(), s);
            assert_eq!(s.parse::<BusAddr>().unwrap(), a);
        }
    }

    #[test]
    fn bad_addresses_say_what_is_wrong() {
        assert!(why("vcan0").contains("no scheme"));
        assert!(why("tcp:vcan0").contains("unknown scheme 'tcp'"));
        assert!(why("socketcan:").contains("empty interface name"));
        assert!(why("socketcan:a234567890123456").contains("at most 15"));
        assert!(why("socketcan:can/0").contains("'/'"));
        assert!(why("socketcan:can 0").contains("' '"));
        assert!(why("socketcan:..").contains("not a valid"));
        assert!(why("mem:").contains("empty memory bus name"));
        assert!(why("mem:a b").contains("' '"));
        // Separators of --map and of lists: a mistyped option, not a bus name.
        assert!(why("mem:x=y").contains("'='"), "{}", why("mem:x=y"));
        assert!(why("mem:a,b").contains("','"));
        let msg = BusAddr::parse("vcan0").unwrap_err().to_string();
        assert!(msg.contains("expected socketcan:IFACE or mem:NAME"), "{msg}");
    }

    #[test]
    fn opening_the_same_mem_address_twice_joins_one_bus() {
        let clock: Arc<dyn Clock> = Arc::new(ManualClock::new(srx_protocol::frame::Timestamp(5)));
        let addr = BusAddr::parse("mem:addr-open-test").unwrap();
        let mut a = addr.open(clock.clone()).unwrap();
        let mut b = addr.open(clock).unwrap();
        a.send(&Frame::new(0x42, &[1]).unwrap()).unwrap();
        let got = b.recv(Duration::ZERO).unwrap().unwrap();
        assert_eq!(got.frame.id, 0x42);
        assert_eq!(got.t, srx_protocol::frame::Timestamp(5));
        assert_eq!(b.name(), "mem:addr-open-test");
    }
}
