//! The firmware skeleton (`examples/firmware.rs`) run against its mock board:
//! the same code `cargo run -p srx-ecu-core --example firmware` runs, included
//! here so the test checks what it prints.

#[path = "../../examples/firmware.rs"]
mod skeleton;

/// The cycle and transition of each line that reports a state change.
fn transitions(log: &str) -> Vec<(u64, String)> {
    log.lines()
        .filter_map(|l| {
            let rest = l.strip_prefix("cycle")?;
            let (k, what) = rest.split_once(':')?;
            let change = what.split(',').next()?.trim().to_string();
            Some((k.trim().parse().ok()?, change))
        })
        .collect()
}

#[test]
fn the_skeleton_powers_up_enables_stops_on_the_watchdog_and_latches_the_estop() {
    let log = skeleton::run(120);
    let t = transitions(&log);
    let changes: Vec<&str> = t.iter().map(|(_, c)| c.as_str()).collect();
    assert_eq!(
        changes,
        [
            "Init -> Fault (PowerUp)",
            "Fault -> Ready (None)",
            "Ready -> Enabled (None)",
            "Enabled -> QuickStop (CommandTimeout)",
            "QuickStop -> Fault (CommandTimeout)",
            "Fault -> Estop (CommandTimeout)",
        ],
        "{log}"
    );
    // The last TorqueCmd is for cycle 43; the watchdog fires 3 periods later.
    let fired = t
        .iter()
        .find(|(_, c)| c.starts_with("Enabled -> QuickStop"))
        .map(|(k, _)| *k);
    assert_eq!(fired, Some(46), "{log}");
    // The stop brakes (the amplifiers on, a torque against the motion), then torque off.
    let stop_line = log.lines().find(|l| l.contains("-> QuickStop")).unwrap_or_default();
    assert!(
        stop_line.contains("amplifiers on") && stop_line.contains("torque [-"),
        "{stop_line}"
    );
    let last = log.lines().last().unwrap_or_default();
    assert!(last.contains("final Estop CommandTimeout, amplifiers off"), "{last}");
    assert!(last.contains("command timeouts 1"), "{last}");
}

#[test]
fn frames_map_between_embedded_can_and_the_core_and_extended_ids_are_dropped() {
    use embedded_can::{ExtendedId, Frame as _};
    use skeleton::mock::MockFrame;
    let core = srx_protocol::frame::Frame::new(0x080, &[1, 2, 3]).expect("a frame");
    let can: MockFrame = skeleton::from_core(&core).expect("a standard id");
    assert_eq!(can.data(), &[1, 2, 3]);
    assert_eq!(skeleton::to_core(&can), Some(core));
    let ext = MockFrame::new(ExtendedId::new(0x080).expect("an id"), &[1]).expect("a frame");
    assert_eq!(skeleton::to_core(&ext), None, "the contract has no extended ids");
}
