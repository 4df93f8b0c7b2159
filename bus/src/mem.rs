//! An in-process CAN bus with vcan semantics.
//!
//! A [`MemBus`] is a bus; [`MemBus::endpoint`] attaches a [`MemEndpoint`]
//! (one "socket") that implements [`Bus`]. Like a raw socket on `vcan0`:
//!
//! - a frame sent on one endpoint reaches every *other* endpoint attached at
//!   that moment, never the sender itself (no loopback to self);
//! - frames from one sender arrive in the order they were sent;
//! - every copy of a frame carries the same timestamp: the injected
//!   [`Clock`]'s time at the moment of sending (simulated time in lockstep
//!   runs, wall time otherwise);
//! - endpoints join and leave at any time (dropping an endpoint detaches it);
//! - an error frame ([`FrameKind::Error`]) sent by one endpoint (a simulated
//!   controller reporting bus-off, say) reaches the others as the typed
//!   [`BusError`] a SocketCAN socket would report (see
//!   [`BusError::from_error_frame`]), unless
//!   [`MemEndpoint::set_raw_error_frames`] asks for the frame itself.
//!
//! # Design: no lock and no allocation per frame
//!
//! Each endpoint owns a bounded queue (a `std::sync::mpsc::sync_channel`,
//! whose storage is allocated once when the endpoint joins). The bus keeps
//! the list of attached endpoints behind a mutex, but that mutex is taken only
//! when an endpoint joins or leaves. Each endpoint caches a snapshot
//! (`Arc<[Peer]>`) of that list and a generation number; a send compares the
//! generation (one atomic load) and, only if membership changed, refreshes its
//! snapshot. So the per-frame path is: one atomic load, one clock read and one
//! non-blocking `try_send` per receiver; a blocking receive is a
//! `recv_timeout` on the endpoint's own queue.
//!
//! # Overflow
//!
//! Like a kernel socket receive buffer, a full queue never blocks the sender:
//! the frame is dropped *for that receiver only* and counted in its
//! [`MemEndpoint::dropped`] counter (the analogue of SocketCAN's
//! `SO_RXQ_OVFL` drop count). Other receivers still get it. The queue length
//! is [`DEFAULT_QUEUE_LEN`] unless set with [`MemBus::with_queue_len`].
//!
//! # Ordering across senders
//!
//! Frames from one sender are delivered in order to every receiver. Two
//! threads sending at the same instant may be interleaved differently at
//! different receivers (a real CAN bus would arbitrate them into one order).
//! The lockstep cycle never sends from two endpoints at once, so it does not
//! see this; if a test needs one global order, send from one thread.
//!
//! # Closing
//!
//! A receive that finds its queue empty reports [`BusError::Closed`] once no
//! other endpoint is attached *and* no [`MemBus`] handle is left that could
//! attach one: nobody can ever send to it again. Otherwise it waits (up to
//! the timeout), as a socket on an idle vcan would.
//!
//! # Named buses
//!
//! [`MemBus::named`] returns the same bus for the same name within the
//! process (e.g. for `mem:demo` addresses opened in two places). The registry
//! is consulted only when opening, never per frame, and holds buses weakly: a
//! bus no one uses any more is gone, and the next `named` call makes a new one.

use super::{Bus, BusError, Clock};
use srx_protocol::frame::{Frame, FrameKind, TimedFrame, Timestamp};
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TryRecvError, TrySendError, sync_channel};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock, Weak};
use std::time::Duration;

/// Default receive queue length per endpoint, in frames.
///
/// Large enough for several hundred cycles of the SRX-4CH protocol; a kernel
/// socket with the default `rmem` holds a few hundred classic frames.
pub const DEFAULT_QUEUE_LEN: usize = 1024;

/// One attached endpoint as the senders see it.
struct Peer {
    id: u64,
    tx: SyncSender<TimedFrame>,
    dropped: Arc<AtomicU64>,
}

struct Inner {
    name: String,
    clock: Arc<dyn Clock>,
    queue_len: usize,
    /// Attached endpoints. Locked only on join and leave.
    peers: Mutex<Arc<[Peer]>>,
    /// Bumped (under the `peers` lock) whenever `peers` changes.
    generation: AtomicU64,
    next_id: AtomicU64,
    /// Live `MemBus` handles (endpoints not counted).
    handles: AtomicUsize,
    /// Attached endpoints (`peers.len()`, readable without the lock).
    attached: AtomicUsize,
}

impl Inner {
    fn peers(&self) -> MutexGuard<'_, Arc<[Peer]>> {
        // A panic while holding this lock cannot leave the list half-updated
        // (it is replaced whole), so a poisoned lock is still usable.
        self.peers.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// An in-process CAN bus. Cloning shares the bus; see the [module docs](self).
pub struct MemBus {
    inner: Arc<Inner>,
}

impl MemBus {
    /// A new, empty bus called `name` (used in [`Bus::name`] as `mem:NAME`),
    /// stamping frames with `clock`.
    pub fn new(name: &str, clock: Arc<dyn Clock>) -> MemBus {
        Self::with_queue_len(name, clock, DEFAULT_QUEUE_LEN)
    }

    /// Like [`MemBus::new`] with each endpoint's receive queue holding
    /// `queue_len` frames (at least 1).
    pub fn with_queue_len(name: &str, clock: Arc<dyn Clock>, queue_len: usize) -> MemBus {
        let empty: Arc<[Peer]> = Arc::new([]);
        MemBus {
            inner: Arc::new(Inner {
                name: format!("mem:{name}"),
                clock,
                queue_len: queue_len.max(1),
                peers: Mutex::new(empty),
                generation: AtomicU64::new(0),
                next_id: AtomicU64::new(0),
                handles: AtomicUsize::new(1),
                attached: AtomicUsize::new(0),
            }),
        }
    }

    /// The bus called `name` in this process: the same bus for the same name
    /// while anyone (a `MemBus` or an endpoint) still holds it, otherwise a
    /// new one stamping with `clock`. An existing bus keeps the clock it was
    /// made with; `clock` is then unused.
    pub fn named(name: &str, clock: Arc<dyn Clock>) -> MemBus {
        static REGISTRY: OnceLock<Mutex<HashMap<String, Weak<Inner>>>> = OnceLock::new();
        let registry = REGISTRY.get_or_init(|| Mutex::new(HashMap::new()));
        let mut map = registry.lock().unwrap_or_else(|p| p.into_inner());
        map.retain(|_, w| w.strong_count() > 0);
        if let Some(inner) = map.get(name).and_then(Weak::upgrade) {
            inner.handles.fetch_add(1, Ordering::AcqRel);
            return MemBus { inner };
        }
        let bus = MemBus::new(name, clock);
        map.insert(name.to_owned(), Arc::downgrade(&bus.inner));
        bus
    }

    /// Attach a new endpoint. It receives every frame sent by other
    /// endpoints from now on.
    pub fn endpoint(&self) -> MemEndpoint {
        let inner = &self.inner;
        let (tx, rx) = sync_channel(inner.queue_len);
        let dropped = Arc::new(AtomicU64::new(0));
        let id = inner.next_id.fetch_add(1, Ordering::Relaxed);
        let snapshot = {
            let mut peers = inner.peers();
            let mut list: Vec<Peer> = peers
                .iter()
                .map(|p| Peer {
                    id: p.id,
                    tx: p.tx.clone(),
                    dropped: p.dropped.clone(),
                })
                .collect();
            list.push(Peer {
                id,
                tx,
                dropped: dropped.clone(),
            });
            *peers = list.into();
            inner.attached.store(peers.len(), Ordering::Release);
            inner.generation.fetch_add(1, Ordering::AcqRel);
            peers.clone()
        };
        MemEndpoint {
            inner: inner.clone(),
            id,
            rx,
            dropped,
            generation: inner.generation.load(Ordering::Acquire),
            snapshot,
            raw_error_frames: false,
        }
    }

    /// The bus name as endpoints report it (`mem:NAME`).
    pub fn name(&self) -> &str {
        &self.inner.name
    }

    /// How many endpoints are attached now.
    pub fn endpoint_count(&self) -> usize {
        self.inner.attached.load(Ordering::Acquire)
    }
}

impl Clone for MemBus {
    fn clone(&self) -> Self {
        self.inner.handles.fetch_add(1, Ordering::AcqRel);
        MemBus {
            inner: self.inner.clone(),
        }
    }
}

impl Drop for MemBus {
    fn drop(&mut self) {
        self.inner.handles.fetch_sub(1, Ordering::AcqRel);
    }
}

impl std::fmt::Debug for MemBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MemBus")
            .field("name", &self.inner.name)
            .finish_non_exhaustive()
    }
}

/// One endpoint ("socket") on a [`MemBus`]. Dropping it detaches it.
pub struct MemEndpoint {
    inner: Arc<Inner>,
    id: u64,
    rx: Receiver<TimedFrame>,
    dropped: Arc<AtomicU64>,
    /// The membership generation `snapshot` was taken at.
    generation: u64,
    snapshot: Arc<[Peer]>,
    raw_error_frames: bool,
}

impl MemEndpoint {
    /// Deliver error frames ([`FrameKind::Error`]) as frames instead of as
    /// typed errors (the default, as on SocketCAN; see [`Bus::recv`]). A
    /// recorder that logs every frame wants this.
    pub fn set_raw_error_frames(&mut self, raw: bool) {
        self.raw_error_frames = raw;
    }

    fn deliver(&self, tf: TimedFrame) -> Result<Option<TimedFrame>, BusError> {
        if tf.frame.kind == FrameKind::Error && !self.raw_error_frames {
            Err(BusError::from_error_frame(&self.inner.name, &tf.frame))
        } else {
            Ok(Some(tf))
        }
    }

    /// Frames that were meant for this endpoint but dropped because its
    /// receive queue was full (never reset; like `SO_RXQ_OVFL`).
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Discard every frame waiting in this endpoint's receive queue and return
    /// how many there were (useful to start a test from a quiet bus).
    pub fn drain(&mut self) -> usize {
        let mut n = 0;
        while self.rx.try_recv().is_ok() {
            n += 1;
        }
        n
    }

    /// A handle on the bus this endpoint is attached to (to attach more).
    pub fn bus(&self) -> MemBus {
        self.inner.handles.fetch_add(1, Ordering::AcqRel);
        MemBus {
            inner: self.inner.clone(),
        }
    }

    fn refresh(&mut self) {
        let current = self.inner.generation.load(Ordering::Acquire);
        if current != self.generation {
            let peers = self.inner.peers();
            self.snapshot = peers.clone();
            self.generation = self.inner.generation.load(Ordering::Acquire);
        }
    }

    /// True when nobody can send to this endpoint any more.
    fn orphaned(&self) -> bool {
        // While attached we count ourselves, so "nobody else" is <= 1.
        self.inner.handles.load(Ordering::Acquire) == 0 && self.inner.attached.load(Ordering::Acquire) <= 1
    }
}

impl Bus for MemEndpoint {
    /// Deliver `frame` to every other attached endpoint. Never blocks; a full
    /// receiver queue drops the frame for that receiver and counts it there.
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        self.refresh();
        let tf = TimedFrame {
            t: self.inner.clock.now(),
            frame: *frame,
        };
        for peer in self.snapshot.iter() {
            if peer.id == self.id {
                continue;
            }
            match peer.tx.try_send(tf) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => {
                    peer.dropped.fetch_add(1, Ordering::Relaxed);
                }
                // The peer left after our snapshot was taken: nothing to deliver.
                Err(TrySendError::Disconnected(_)) => {}
            }
        }
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<TimedFrame>, BusError> {
        let closed = || BusError::Closed {
            name: self.inner.name.clone(),
        };
        match self.rx.try_recv() {
            Ok(tf) => return self.deliver(tf),
            // Our own sender lives in the peer list while we are attached.
            Err(TryRecvError::Disconnected) => return Err(closed()),
            Err(TryRecvError::Empty) => {}
        }
        if self.orphaned() {
            return Err(closed());
        }
        if timeout.is_zero() {
            return Ok(None);
        }
        match self.rx.recv_timeout(timeout) {
            Ok(tf) => self.deliver(tf),
            Err(RecvTimeoutError::Timeout) => {
                if self.orphaned() {
                    Err(closed())
                } else {
                    Ok(None)
                }
            }
            Err(RecvTimeoutError::Disconnected) => Err(closed()),
        }
    }

    fn name(&self) -> &str {
        &self.inner.name
    }

    fn now(&self) -> Timestamp {
        self.inner.clock.now()
    }
    fn receive_drops(&self) -> Option<u64> {
        Some(self.dropped())
    }
}

impl Drop for MemEndpoint {
    fn drop(&mut self) {
        let mut peers = self.inner.peers();
        let list: Vec<Peer> = peers
            .iter()
            .filter(|p| p.id != self.id)
            .map(|p| Peer {
                id: p.id,
                tx: p.tx.clone(),
                dropped: p.dropped.clone(),
            })
            .collect();
        *peers = list.into();
        self.inner.attached.store(peers.len(), Ordering::Release);
        self.inner.generation.fetch_add(1, Ordering::AcqRel);
    }
}

impl std::fmt::Debug for MemEndpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MemEndpoint")
            .field("bus", &self.inner.name)
            .field("id", &self.id)
            .field("dropped", &self.dropped())
            .finish_non_exhaustive()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ManualClock;

    fn clock() -> (ManualClock, Arc<dyn Clock>) {
        let c = ManualClock::new(Timestamp(1_000));
        let dync: Arc<dyn Clock> = Arc::new(c.clone());
        (c, dync)
    }

    fn f(id: u32, b: u8) -> Frame {
        Frame::new(id, &[b]).unwrap()
    }

    #[test]
    fn every_other_endpoint_gets_every_frame_in_order_and_sender_gets_none() {
        let (c, clk) = clock();
        let bus = MemBus::new("t1", clk);
        let mut a = bus.endpoint();
        let mut b = bus.endpoint();
        let mut d = bus.endpoint();
        for i in 0..10u8 {
            c.advance(Duration::from_micros(10));
            a.send(&f(0x100, i)).unwrap();
        }
        for ep in [&mut b, &mut d] {
            for i in 0..10u8 {
                let tf = ep.recv(Duration::ZERO).unwrap().unwrap();
                assert_eq!(tf.frame, f(0x100, i));
                assert_eq!(tf.t, Timestamp(1_000 + 10_000 * (i as u64 + 1)));
            }
            assert_eq!(ep.recv(Duration::ZERO).unwrap(), None);
        }
        assert_eq!(a.recv(Duration::ZERO).unwrap(), None, "no loopback to the sender");
        assert_eq!(a.name(), "mem:t1");
        assert_eq!(a.now(), c.now());
    }

    #[test]
    fn late_joiner_sees_only_later_frames_and_leaver_stops_receiving() {
        let (_c, clk) = clock();
        let bus = MemBus::new("t2", clk);
        let mut a = bus.endpoint();
        a.send(&f(1, 1)).unwrap();
        let mut b = bus.endpoint();
        a.send(&f(1, 2)).unwrap();
        assert_eq!(b.recv(Duration::ZERO).unwrap().unwrap().frame, f(1, 2));
        assert_eq!(bus.endpoint_count(), 2);
        drop(b);
        assert_eq!(bus.endpoint_count(), 1);
        a.send(&f(1, 3)).unwrap(); // nobody listening: fine, like vcan
        let mut c2 = bus.endpoint();
        c2.send(&f(2, 4)).unwrap();
        assert_eq!(a.recv(Duration::ZERO).unwrap().unwrap().frame, f(2, 4));
    }

    #[test]
    fn full_queue_drops_and_counts_for_that_receiver_only_without_blocking() {
        let (_c, clk) = clock();
        let bus = MemBus::with_queue_len("t3", clk, 4);
        let mut a = bus.endpoint();
        let mut slow = bus.endpoint();
        let mut fast = bus.endpoint();
        for i in 0..10u8 {
            a.send(&f(7, i)).unwrap();
            assert_eq!(fast.recv(Duration::ZERO).unwrap().unwrap().frame, f(7, i));
        }
        assert_eq!(slow.dropped(), 6);
        assert_eq!(fast.dropped(), 0);
        // The oldest frames survive (newest dropped), like a socket buffer.
        for i in 0..4u8 {
            assert_eq!(slow.recv(Duration::ZERO).unwrap().unwrap().frame, f(7, i));
        }
        assert_eq!(slow.drain(), 0);
    }

    #[test]
    fn blocking_recv_wakes_on_a_frame_from_another_thread() {
        let bus = MemBus::new("t4", Arc::new(crate::SystemClock));
        let mut rx = bus.endpoint();
        let mut tx = bus.endpoint();
        let h = std::thread::spawn(move || {
            for i in 0..100u8 {
                tx.send(&f(0x10, i)).unwrap();
            }
        });
        for i in 0..100u8 {
            let tf = rx.recv(Duration::from_secs(10)).unwrap().expect("frame before timeout");
            assert_eq!(tf.frame, f(0x10, i));
        }
        h.join().unwrap();
    }

    #[test]
    fn recv_times_out_with_none_while_someone_could_still_send() {
        let (_c, clk) = clock();
        let bus = MemBus::new("t5", clk);
        let mut a = bus.endpoint();
        assert_eq!(a.recv(Duration::from_millis(1)).unwrap(), None);
    }

    #[test]
    fn recv_reports_closed_when_nobody_can_send_again_after_draining() {
        let (_c, clk) = clock();
        let bus = MemBus::new("t6", clk);
        let mut a = bus.endpoint();
        let mut b = bus.endpoint();
        drop(bus);
        b.send(&f(3, 3)).unwrap();
        drop(b);
        assert_eq!(a.recv(Duration::ZERO).unwrap().unwrap().frame, f(3, 3));
        let err = a.recv(Duration::from_millis(1)).unwrap_err();
        assert!(
            matches!(err, BusError::Closed { ref name } if name == "mem:t6"),
            "{err}"
        );
    }

    #[test]
    fn named_returns_the_same_bus_while_it_is_in_use() {
        let (_c, clk) = clock();
        let one = MemBus::named("shared-name-test", clk.clone());
        let mut a = one.endpoint();
        let two = MemBus::named("shared-name-test", clk.clone());
        let mut b = two.endpoint();
        a.send(&f(5, 5)).unwrap();
        assert_eq!(b.recv(Duration::ZERO).unwrap().unwrap().frame, f(5, 5));
        let other = MemBus::named("another-name-test", clk);
        assert_eq!(other.endpoint_count(), 0);
    }

    #[test]
    fn error_frames_arrive_as_typed_errors_unless_raw_is_asked_for() {
        let (_c, clk) = clock();
        let bus = MemBus::new("t8", clk);
        let mut ecu = bus.endpoint();
        let mut ctl = bus.endpoint();
        let mut rec = bus.endpoint();
        rec.set_raw_error_frames(true);
        let busoff = Frame::new_error(crate::can_err::BUSOFF, &[0; 8]).unwrap();
        ecu.send(&busoff).unwrap();
        ecu.send(&f(1, 1)).unwrap();
        let e = ctl.recv(Duration::ZERO).unwrap_err();
        assert!(matches!(e, BusError::BusOff { ref iface } if iface == "mem:t8"), "{e}");
        assert!(e.is_error_frame());
        assert_eq!(
            ctl.recv(Duration::ZERO).unwrap().unwrap().frame,
            f(1, 1),
            "bus still usable"
        );
        assert_eq!(rec.recv(Duration::ZERO).unwrap().unwrap().frame, busoff);
    }

    #[test]
    fn clones_and_endpoint_bus_handles_share_the_bus() {
        let (_c, clk) = clock();
        let bus = MemBus::new("t7", clk);
        let mut a = bus.clone().endpoint();
        let mut b = a.bus().endpoint();
        b.send(&f(9, 9)).unwrap();
        assert_eq!(a.recv(Duration::ZERO).unwrap().unwrap().frame, f(9, 9));
    }
}
