//! `srx_log::play`: deadlines come from the log, never from accumulated
//! sleeps; loops, id filters and interface maps apply; every frame reaches a
//! memory bus in order. Time is a fake sleeper: no wall-clock assertions.

use proptest::prelude::*;
use srx_bus::mem::MemBus;
use srx_bus::{Bus, BusError, Clock, ManualClock};
use srx_log::candump::CandumpWriter;
use srx_log::play::{IdFilter, Pace, PlayError, PlayOptions, PlayReport, Routes, Schedule, Sleeper, parse_map, play};
use srx_log::read::{LogError, LogReader};
use srx_protocol::frame::{Frame, TimedFrame, Timestamp};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// A sleeper that wakes `overshoot` ns after each deadline (a loaded
/// machine) and records every deadline it was asked for. It also moves a
/// `ManualClock`, so that a memory bus stamps frames with the fake time.
struct FakeSleeper {
    now: u64,
    overshoot: u64,
    deadlines: Vec<u64>,
    clock: Option<ManualClock>,
}

impl FakeSleeper {
    fn new(start: u64, overshoot: u64) -> Self {
        FakeSleeper {
            now: start,
            overshoot,
            deadlines: Vec::new(),
            clock: None,
        }
    }
}

impl Sleeper for FakeSleeper {
    fn now(&mut self) -> u64 {
        self.now
    }
    fn sleep_until(&mut self, deadline: u64) {
        self.deadlines.push(deadline);
        if deadline > self.now {
            self.now = deadline + self.overshoot;
        }
        if let Some(c) = &self.clock {
            c.set(Timestamp(self.now));
        }
    }
}

/// A candump log written by our writer: `(t_ns, iface, id)` per frame.
fn log_bytes(frames: &[(u64, &str, u32)]) -> Vec<u8> {
    let mut w = CandumpWriter::new(Vec::new());
    for (i, &(t, iface, id)) in frames.iter().enumerate() {
        let f = Frame::new(id, &(i as u32).to_le_bytes()).unwrap();
        w.write(Timestamp(t), iface, &f).unwrap();
    }
    w.into_inner().unwrap()
}

fn opener(bytes: Vec<u8>) -> impl FnMut() -> Result<LogReader, LogError> {
    move || LogReader::from_reader("test.log", Box::new(std::io::Cursor::new(bytes.clone())), false, None)
}

/// Plays `frames` (as `log_bytes` writes them) onto `buses` as `opts` says,
/// with `sl` for time.
fn play_frames(
    frames: &[(u64, &str, u32)],
    mut buses: Vec<Box<dyn Bus>>,
    opts: PlayOptions,
    sl: &mut FakeSleeper,
) -> Result<PlayReport, PlayError> {
    let mut open = opener(log_bytes(frames));
    play(&mut open, &mut buses, &opts, sl, &mut |_| {})
}

/// A bus that records what it is sent.
struct Recorder {
    name: String,
    sent: Arc<Mutex<Vec<Frame>>>,
    refuse: u64,
}

impl Recorder {
    fn new(name: &str) -> Self {
        Recorder {
            name: name.into(),
            sent: Arc::default(),
            refuse: 0,
        }
    }
}

impl Bus for Recorder {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        if self.refuse > 0 {
            self.refuse -= 1;
            return Err(BusError::TxBufferFull {
                iface: self.name.clone(),
            });
        }
        self.sent.lock().unwrap().push(*frame);
        Ok(())
    }
    fn recv(&mut self, _: Duration) -> Result<Option<TimedFrame>, BusError> {
        Ok(None)
    }
    fn name(&self) -> &str {
        &self.name
    }
    fn now(&self) -> Timestamp {
        Timestamp(0)
    }
}

/// Payload index of a frame written by `log_bytes`.
fn index(f: &Frame) -> u32 {
    u32::from_le_bytes(f.data()[..4].try_into().unwrap())
}

const T0: u64 = 1_700_000_000_000_000_000;

#[test]
fn deadlines_follow_log_time_over_speed_without_drift_on_a_long_log() {
    // 100 000 frames over 100 s with irregular spacing (all whole microseconds,
    // as candump stores them); every wake-up 137 us late.
    let times: Vec<u64> = (0..100_000u64)
        .map(|i| T0 + i * 1_000_000 + (i * 7919 % 500) * 1000)
        .collect();
    let frames: Vec<(u64, &str, u32)> = times.iter().map(|&t| (t, "vcan0", 0x80)).collect();
    for speed in [1.0, 2.5, 0.5] {
        let base = 5_000_000_000;
        let mut sl = FakeSleeper::new(base, 137_000);
        let opts = PlayOptions {
            pace: Pace::Speed(speed),
            ..PlayOptions::default()
        };
        let rep = play_frames(&frames, vec![Box::new(Recorder::new("rec"))], opts, &mut sl).unwrap();
        assert_eq!(rep.sent, 100_000);
        assert_eq!(sl.deadlines.len(), 100_000);
        for (d, &t) in sl.deadlines.iter().zip(&times) {
            let want = base + ((t - T0) as f64 / speed).round() as u64;
            assert_eq!(*d, want, "speed {speed}");
        }
        // The whole run is as long as the log says, however late each wake-up was.
        let span = (times[times.len() - 1] - T0) as f64 / speed;
        assert_eq!(rep.last_deadline, base + span.round() as u64);
        assert!(
            rep.finished - rep.last_deadline <= 137_000,
            "drift is one overshoot, not the sum of them"
        );
        assert!(rep.drift_percent() < 0.001);
    }
}

#[test]
fn loop_repeats_the_log_and_each_loop_starts_at_the_last_deadline() {
    // Frames at 0, 10 and 30 ms of log time.
    let frames = [(0, 1), (10, 2), (30, 3)].map(|(ms, id)| (T0 + ms * 1_000_000, "vcan0", id));
    let mut sl = FakeSleeper::new(0, 0);
    let opts = PlayOptions {
        loops: 3,
        ..PlayOptions::default()
    };
    let rep = play_frames(&frames, vec![Box::new(Recorder::new("rec"))], opts, &mut sl).unwrap();
    assert_eq!((rep.sent, rep.loops), (9, 3));
    let ms = |v: &[u64]| v.iter().map(|d| d / 1_000_000).collect::<Vec<_>>();
    assert_eq!(ms(&sl.deadlines), vec![0, 10, 30, 30, 40, 60, 60, 70, 90]);
    assert_eq!(rep.last_deadline, 90_000_000);
}

#[test]
fn id_filter_and_interface_map_choose_what_goes_where() {
    let frames = [
        (T0, "vcan0", 0x20),
        (T0 + 1000, "vcan1", 0x44),
        (T0 + 2000, "vcan0", 0x80),
        (T0 + 3000, "vcan2", 0x81),
        (T0 + 4000, "vcan1", 0x300),
        (T0 + 5000, "vcan1", 0x20),
    ];
    let db = srx_dbc::Database::parse(srx_protocol::SRX4CH_DBC).unwrap();
    let ids = IdFilter::parse("Sync,0x44,0x80-0x8F", |n| db.message_by_name(n).map(|m| m.id)).unwrap();
    // vcan1 -> bus 1, everything else -> bus 0 ... except: no default, so vcan2 is unrouted.
    let routes = Routes::default().map("vcan1", 1).map("vcan0", 0);
    let a = Recorder::new("a");
    let b = Recorder::new("b");
    let (sa, sb) = (a.sent.clone(), b.sent.clone());
    let opts = PlayOptions {
        ids: Some(ids),
        routes,
        ..PlayOptions::default()
    };
    let rep = play_frames(
        &frames,
        vec![Box::new(a), Box::new(b)],
        opts,
        &mut FakeSleeper::new(0, 0),
    )
    .unwrap();
    assert_eq!((rep.sent, rep.filtered, rep.unrouted), (4, 1, 1));
    let got = |r: &Mutex<Vec<Frame>>| r.lock().unwrap().iter().map(|f| (f.id, index(f))).collect::<Vec<_>>();
    assert_eq!(got(&sa), vec![(0x20, 0), (0x80, 2)]);
    assert_eq!(got(&sb), vec![(0x44, 1), (0x20, 5)]);
}

#[test]
fn every_frame_reaches_a_memory_bus_in_order_at_its_deadline() {
    let n = 5000u64;
    let frames: Vec<(u64, &str, u32)> = (0..n)
        .map(|i| (T0 + i * 250_000, "vcan0", [0x20, 0x44, 0x80, 0x90][i as usize % 4]))
        .collect();
    let clock = ManualClock::new(Timestamp(1_000_000_000));
    let shared: Arc<dyn Clock> = Arc::new(clock.clone());
    let bus = MemBus::with_queue_len("replay-order", shared, n as usize + 10);
    let mut rx = bus.endpoint();
    let mut sl = FakeSleeper::new(1_000_000_000, 40_000);
    sl.clock = Some(clock);
    let opts = PlayOptions {
        pace: Pace::Speed(2.0),
        ..PlayOptions::default()
    };
    let rep = play_frames(&frames, vec![Box::new(bus.endpoint())], opts, &mut sl).unwrap();
    assert_eq!(rep.sent, n);
    for i in 0..n {
        let tf = rx.recv(Duration::ZERO).unwrap().expect("every frame arrives");
        assert_eq!(index(&tf.frame), i as u32, "in order");
        assert_eq!(tf.frame.id, frames[i as usize].2);
        // Stamped when sent: its deadline (log time / 2 after the start) plus the wake-up delay.
        let deadline = 1_000_000_000 + i * 125_000;
        assert!(tf.t.as_nanos() >= deadline && tf.t.as_nanos() <= deadline + 40_000);
    }
    assert!(rx.recv(Duration::ZERO).unwrap().is_none());
}

#[test]
fn max_pace_never_sleeps_except_to_back_off_from_a_full_queue() {
    let frames: Vec<(u64, &str, u32)> = (0..100).map(|i| (T0 + i * 1_000_000, "vcan0", 0x44)).collect();
    let mut r = Recorder::new("full");
    r.refuse = 5;
    let mut sl = FakeSleeper::new(0, 0);
    let opts = PlayOptions {
        pace: Pace::Max,
        ..PlayOptions::default()
    };
    let rep = play_frames(&frames, vec![Box::new(r)], opts, &mut sl).unwrap();
    assert_eq!((rep.sent, rep.retries), (100, 5));
    // Five backoffs, doubling from 50 us; no sleep for the frames themselves.
    assert_eq!(sl.deadlines, vec![50_000, 150_000, 350_000, 750_000, 1_550_000]);
}

#[test]
fn a_bus_that_never_takes_a_frame_stops_the_run_with_a_clear_error() {
    let frames = [(T0, "vcan0", 0x44)];
    let mut r = Recorder::new("stuck0");
    r.refuse = u64::MAX;
    let opts = PlayOptions {
        pace: Pace::Max,
        give_up: Duration::from_millis(100),
        ..PlayOptions::default()
    };
    let e = play_frames(&frames, vec![Box::new(r)], opts, &mut FakeSleeper::new(0, 0)).unwrap_err();
    assert!(matches!(e, PlayError::Stalled { .. }), "{e}");
    assert!(e.to_string().contains("stuck0"));
}

#[test]
fn bad_speed_and_bad_specs_are_errors() {
    let mut open = opener(log_bytes(&[(T0, "vcan0", 1)]));
    let mut buses: Vec<Box<dyn Bus>> = vec![Box::new(Recorder::new("r"))];
    for s in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let opts = PlayOptions {
            pace: Pace::Speed(s),
            ..PlayOptions::default()
        };
        let e = play(&mut open, &mut buses, &opts, &mut FakeSleeper::new(0, 0), &mut |_| {});
        assert!(matches!(e, Err(PlayError::BadSpeed(_))));
    }
    assert!(
        IdFilter::parse("0x44,Nope", |_| None)
            .unwrap_err()
            .to_string()
            .contains("Nope")
    );
    assert!(IdFilter::parse("0x50-0x40", |_| None).is_err());
    assert!(IdFilter::parse("", |_| None).is_err());
    let f = IdFilter::parse("68, 0x80-0x81", |_| None).unwrap();
    assert!(f.matches(0x44) && f.matches(0x81) && !f.matches(0x82));
    assert_eq!(parse_map("vcan0=socketcan:can1").unwrap(), ("vcan0", "socketcan:can1"));
    assert!(parse_map("vcan0").is_err() && parse_map("=x").is_err());
}

#[test]
fn a_bad_line_stops_play_with_its_line_number() {
    let mut bytes = log_bytes(&[(T0, "vcan0", 1), (T0 + 1000, "vcan0", 2)]);
    bytes.extend_from_slice(b"(1700000000.000300) vcan0 12#0102\n");
    let mut open = opener(bytes);
    let mut buses: Vec<Box<dyn Bus>> = vec![Box::new(Recorder::new("r"))];
    let e = play(
        &mut open,
        &mut buses,
        &PlayOptions::default(),
        &mut FakeSleeper::new(0, 0),
        &mut |_| {},
    )
    .unwrap_err();
    assert!(e.to_string().contains("line 3"), "{e}");
}

proptest! {
    #[test]
    fn schedule_is_base_plus_log_time_over_speed(
        base in 0u64..1 << 50,
        speed in 0.01f64..100.0,
        steps in prop::collection::vec(0u64..10_000_000_000, 1..200),
    ) {
        let mut s = Schedule::new(base, speed);
        let mut t = T0;
        let mut last = 0;
        for (i, d) in steps.iter().enumerate() {
            if i > 0 { t += d; }
            let got = s.deadline(Timestamp(t));
            let want = base + ((t - T0) as f64 / speed).round() as u64;
            prop_assert_eq!(got, want);
            prop_assert!(got >= last);
            last = got;
        }
        prop_assert_eq!(s.last_deadline(), last);
    }
}

/// `--skip-gaps`: a pause in the log longer than the limit is played as
/// the limit, and every later frame keeps its spacing; shorter gaps and the
/// first frame are untouched.
#[test]
fn gaps_longer_than_the_limit_are_shortened_to_it() {
    // Frames at 0, 1 ms, 10 s (a pause), 10.002 s, 30 s, 30.0005 s.
    let ms = 1_000_000u64;
    let times = [0, ms, 10_000 * ms, 10_002 * ms, 30_000 * ms, 30_000 * ms + ms / 2];
    let frames: Vec<(u64, &str, u32)> = times.iter().map(|&t| (T0 + t, "vcan0", 0x80)).collect();
    let opts = PlayOptions {
        max_gap: Some(Duration::from_millis(500)),
        ..PlayOptions::default()
    };
    let mut sl = FakeSleeper::new(0, 0);
    let rep = play_frames(&frames, vec![Box::new(Recorder::new("rec"))], opts, &mut sl).unwrap();
    assert_eq!(rep.sent, 6);
    let want = [0, ms, 501 * ms, 503 * ms, 1003 * ms, 1003 * ms + ms / 2];
    assert_eq!(sl.deadlines, want);
    // Without the limit the same log takes its 30 s.
    let mut sl = FakeSleeper::new(0, 0);
    play_frames(
        &frames,
        vec![Box::new(Recorder::new("rec"))],
        PlayOptions::default(),
        &mut sl,
    )
    .unwrap();
    assert_eq!(sl.deadlines.last(), Some(&(30_000 * ms + ms / 2)));
}
