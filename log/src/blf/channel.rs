//! Which interface name a BLF channel becomes, and back.

/// The interface name the log reader gives BLF channel `channel` (1-based):
/// `can{channel-1}`, and `can` for channel 0 (no channel).
pub fn channel_iface(channel: u16) -> String {
    match channel {
        0 => "can".to_owned(),
        c => format!("can{}", c - 1),
    }
}

/// The BLF channel (1-based) of an interface named `iface` when its name
/// ends in a number `N` (`can0`, `vcan1`): `N + 1`. `None` for other names
/// (the writer gives those the first free channel).
pub fn iface_channel(iface: &str) -> Option<u16> {
    let digits = iface.len() - iface.trim_end_matches(|c: char| c.is_ascii_digit()).len();
    if digits == 0 {
        return None;
    }
    let n: u32 = iface[iface.len() - digits..].parse().ok()?;
    u16::try_from(n + 1).ok()
}
