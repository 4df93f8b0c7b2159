//! A real person's hand on the simulated end effector: what a browser (or a
//! script) sends, turned into the force the plant feels.
//!
//! The server threads of [`crate::live`] write the person's latest intent into
//! a shared [`HandInput`]; the physics thread reads it every person step
//! through a [`RemoteHand`], which turns it into a force on the end effector,
//! exactly where the model person's force is applied ([`crate::world::World`]):
//!
//! - `hand_m` (the pointer, base frame \[m\]): a spring-damper from the pointer
//!   to the end effector, f = K (p_hand - r) - D r_dot, with the experiment's
//!   `[person]` stiffness and damping;
//! - `force_n` (a force on the end effector \[N\], base frame) as it is;
//! - either saturated in magnitude (direction kept) at `[person] force_max_n`;
//! - `release`, or no message for [`STALE_AFTER_S`], lets go: a released hand
//!   applies zero force at once, a silent one decays to zero with the time
//!   constant [`DECAY_TIME_S`] (a client that vanished mid-push does not
//!   leave its force on the arm, nor yank it off in one step).
//!
//! - `enabling` (true while the page's hold button or space bar is held):
//!   the guiding handle's 3-position enabling switch in its middle position,
//!   sent to the controller in `ForceSensor.HandleSwitch`. It is independent
//!   of the force (a hand may hold the switch without pulling); a client that
//!   lets go or goes stale releases it too.
//!
//! Several clients may be connected: the last writer wins, and a release
//! counts only from the client that holds the arm (a second page that merely
//! watches cannot drop what the first one holds).
//!
//! The reader never waits: [`HandInput`] is a sequence lock over atomics
//! (writers serialise among themselves on a mutex that the physics thread
//! never touches).

use srx_arm::model::Vec2;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// A hand that sent nothing for this long is treated as gone \[s\].
pub const STALE_AFTER_S: f64 = 0.5;
/// Time constant of the decay of a gone hand's force \[s\].
pub const DECAY_TIME_S: f64 = 0.1;

/// What the person asks for, as last sent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HandCommand {
    /// Hands off.
    Released,
    /// Pull the end effector toward this point \[m\] (spring-damper).
    Hand([f64; 2]),
    /// Push the end effector with this force \[N\].
    Force([f64; 2]),
}

/// A snapshot of [`HandInput`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandState {
    /// The command.
    pub command: HandCommand,
    /// The client that sent it (0: none).
    pub holder: u64,
    /// Seconds since it was sent (on [`HandInput`]'s own monotonic clock).
    pub age_s: f64,
}

const MODE_RELEASED: u64 = 0;
const MODE_HAND: u64 = 1;
const MODE_FORCE: u64 = 2;

/// The shared slot the server writes and the physics reads. See the [module docs](self).
#[derive(Debug)]
pub struct HandInput {
    epoch: Instant,
    writers: Mutex<()>,
    seq: AtomicU64,
    mode: AtomicU64,
    x: AtomicU64,
    y: AtomicU64,
    holder: AtomicU64,
    sent_ns: AtomicU64,
    /// The client holding the enabling switch (0: released).
    enabling: AtomicU64,
    /// When the enabling client last said so (its own stale clock).
    enabling_ns: AtomicU64,
}

impl Default for HandInput {
    fn default() -> Self {
        HandInput {
            epoch: Instant::now(),
            writers: Mutex::new(()),
            seq: AtomicU64::new(0),
            mode: AtomicU64::new(MODE_RELEASED),
            x: AtomicU64::new(0),
            y: AtomicU64::new(0),
            holder: AtomicU64::new(0),
            sent_ns: AtomicU64::new(0),
            enabling: AtomicU64::new(0),
            enabling_ns: AtomicU64::new(0),
        }
    }
}

impl HandInput {
    fn now_ns(&self) -> u64 {
        u64::try_from(self.epoch.elapsed().as_nanos()).unwrap_or(u64::MAX)
    }

    fn write(&self, mode: u64, v: [f64; 2], holder: u64) {
        // A poisoned lock only means another writer panicked mid-write; the
        // sequence number still tells the reader whether the data is whole.
        let _g = self.writers.lock().unwrap_or_else(|p| p.into_inner());
        self.seq.fetch_add(1, Ordering::AcqRel);
        self.mode.store(mode, Ordering::Release);
        self.x.store(v[0].to_bits(), Ordering::Release);
        self.y.store(v[1].to_bits(), Ordering::Release);
        self.holder.store(holder, Ordering::Release);
        self.sent_ns.store(self.now_ns(), Ordering::Release);
        self.seq.fetch_add(1, Ordering::AcqRel);
    }

    /// Client `client` (> 0) holds the arm at the pointer `p` \[m\]. Values
    /// must be finite (the server checks); a non-finite one is ignored.
    pub fn set_hand(&self, client: u64, p: [f64; 2]) {
        if p.iter().all(|v| v.is_finite()) {
            self.write(MODE_HAND, p, client);
        }
    }

    /// Client `client` pushes with `f` \[N\] (saturated by the reader).
    pub fn set_force(&self, client: u64, f: [f64; 2]) {
        if f.iter().all(|v| v.is_finite()) {
            self.write(MODE_FORCE, f, client);
        }
    }

    /// Client `client` lets go; ignored unless it holds the arm. A client
    /// that lets go of the arm lets go of the enabling switch too.
    pub fn release(&self, client: u64) {
        if self.holder.load(Ordering::Acquire) == client {
            self.write(MODE_RELEASED, [0.0; 2], 0);
        }
        self.set_enabling(client, false);
    }

    /// Client `client` (> 0) holds the handle's enabling switch in its
    /// middle position (`on`) or lets go of it (ignored unless it holds it).
    /// Repeat `on` at least every [`STALE_AFTER_S`]: a silent switch is released.
    pub fn set_enabling(&self, client: u64, on: bool) {
        if on && client > 0 {
            self.enabling.store(client, Ordering::Release);
            self.enabling_ns.store(self.now_ns(), Ordering::Release);
        } else if !on {
            let _ = self
                .enabling
                .compare_exchange(client, 0, Ordering::AcqRel, Ordering::Acquire);
        }
    }

    /// Whether someone holds the enabling switch now (and said so within
    /// [`STALE_AFTER_S`], or is also the one holding the arm and not stale).
    pub fn enabling(&self) -> bool {
        let client = self.enabling.load(Ordering::Acquire);
        if client == 0 {
            return false;
        }
        let since = self.now_ns().saturating_sub(self.enabling_ns.load(Ordering::Acquire));
        let state = self.read();
        let fresh_hold = state.holder == client && state.age_s <= STALE_AFTER_S;
        since as f64 * 1e-9 <= STALE_AFTER_S || fresh_hold
    }

    /// The latest command, never torn: retried while a writer is mid-write.
    pub fn read(&self) -> HandState {
        loop {
            let s1 = self.seq.load(Ordering::Acquire);
            if s1 % 2 == 1 {
                std::hint::spin_loop();
                continue;
            }
            let mode = self.mode.load(Ordering::Acquire);
            let v = [
                f64::from_bits(self.x.load(Ordering::Acquire)),
                f64::from_bits(self.y.load(Ordering::Acquire)),
            ];
            let holder = self.holder.load(Ordering::Acquire);
            let sent = self.sent_ns.load(Ordering::Acquire);
            if self.seq.load(Ordering::Acquire) != s1 {
                continue;
            }
            let command = match mode {
                MODE_HAND => HandCommand::Hand(v),
                MODE_FORCE => HandCommand::Force(v),
                _ => HandCommand::Released,
            };
            let age_s = self.now_ns().saturating_sub(sent) as f64 * 1e-9;
            return HandState { command, holder, age_s };
        }
    }
}

/// Limits `f` to magnitude `f_max`, keeping its direction. Finite but huge
/// components (whose norm overflows to infinity) keep their direction too.
pub fn saturate(f: Vec2, f_max: f64) -> Vec2 {
    if !f.iter().all(|v| v.is_finite()) {
        return Vec2::zeros();
    }
    let big = f[0].abs().max(f[1].abs());
    if big == 0.0 {
        return f;
    }
    // Scale by the largest component first, so the norm cannot overflow.
    let unit = f / big;
    let n = unit.norm() * big;
    if n > f_max { unit * (f_max / unit.norm()) } else { f }
}

/// The person's hand as the physics sees it: [`HandInput`] turned into a force.
#[derive(Clone, Debug)]
pub struct RemoteHand {
    input: std::sync::Arc<HandInput>,
    stiffness: f64,
    damping: f64,
    f_max: f64,
    last: Vec2,
}

impl RemoteHand {
    /// A hand with spring `stiffness` \[N/m\], `damping` \[N s/m\] and force limit `f_max` \[N\].
    pub fn new(input: std::sync::Arc<HandInput>, stiffness: f64, damping: f64, f_max: f64) -> Self {
        RemoteHand {
            input,
            stiffness,
            damping,
            f_max,
            last: Vec2::zeros(),
        }
    }

    /// The force on the end effector at position `r` \[m\] and velocity `v`
    /// \[m/s\], for a step of `dt` \[s\] since the last call.
    pub fn force(&mut self, r: &Vec2, v: &Vec2, dt: f64) -> Vec2 {
        let state = self.input.read();
        let f = if state.age_s > STALE_AFTER_S && state.command != HandCommand::Released {
            self.last * (-dt / DECAY_TIME_S).exp()
        } else {
            match state.command {
                HandCommand::Released => Vec2::zeros(),
                HandCommand::Hand(p) => saturate(
                    (Vec2::new(p[0], p[1]) - r) * self.stiffness - v * self.damping,
                    self.f_max,
                ),
                HandCommand::Force(f) => saturate(Vec2::new(f[0], f[1]), self.f_max),
            }
        };
        self.last = if f.norm() < 1e-9 { Vec2::zeros() } else { f };
        self.last
    }

    /// Whether the person holds the handle's enabling switch
    /// ([`HandInput::enabling`]).
    pub fn enabling(&self) -> bool {
        self.input.enabling()
    }

    /// The pointer, if someone is holding the arm by it.
    pub fn hand_point(&self) -> Option<[f64; 2]> {
        match self.input.read().command {
            HandCommand::Hand(p) => Some(p),
            _ => None,
        }
    }

    /// The shared input.
    pub fn input(&self) -> &std::sync::Arc<HandInput> {
        &self.input
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    fn hand() -> (Arc<HandInput>, RemoteHand) {
        let input = Arc::new(HandInput::default());
        (input.clone(), RemoteHand::new(input, 300.0, 20.0, 20.0))
    }

    #[test]
    fn a_far_pointer_pulls_with_at_most_the_limit_toward_it() {
        let (input, mut h) = hand();
        input.set_hand(1, [1000.0, 0.0]);
        let f = h.force(&Vec2::zeros(), &Vec2::zeros(), 0.001);
        assert!((f.norm() - 20.0).abs() < 1e-9, "{f}");
        assert!(f[0] > 0.0 && f[1].abs() < 1e-9);
    }

    #[test]
    fn a_near_pointer_is_a_spring_damper() {
        let (input, mut h) = hand();
        input.set_hand(1, [0.01, 0.0]);
        let f = h.force(&Vec2::zeros(), &Vec2::new(0.0, 0.1), 0.001);
        assert!((f - Vec2::new(3.0, -2.0)).norm() < 1e-9, "{f}");
    }

    #[test]
    fn a_huge_force_is_saturated_and_non_finite_values_change_nothing() {
        let (input, mut h) = hand();
        input.set_force(1, [3.0, 4.0]);
        input.set_force(1, [f64::NAN, 1.0]);
        input.set_hand(1, [f64::INFINITY, 1.0]);
        assert_eq!(h.force(&Vec2::zeros(), &Vec2::zeros(), 0.001), Vec2::new(3.0, 4.0));
        input.set_force(1, [1e300, -1e300]);
        let f = h.force(&Vec2::zeros(), &Vec2::zeros(), 0.001);
        assert!(
            (f.norm() - 20.0).abs() < 1e-9,
            "a norm that overflows still saturates: {f}"
        );
        assert!((f[0] + f[1]).abs() < 1e-9 && f[0] > 0.0, "direction kept: {f}");
    }

    #[test]
    fn only_the_holder_can_release() {
        let (input, mut h) = hand();
        input.set_force(1, [5.0, 0.0]);
        input.release(2);
        assert_eq!(h.force(&Vec2::zeros(), &Vec2::zeros(), 0.001), Vec2::new(5.0, 0.0));
        input.set_force(2, [0.0, 5.0]);
        assert_eq!(input.read().holder, 2, "last writer wins");
        input.release(2);
        assert_eq!(h.force(&Vec2::zeros(), &Vec2::zeros(), 0.001), Vec2::zeros());
    }

    #[test]
    fn the_enabling_switch_is_held_by_one_client_and_released_by_it_or_by_letting_go() {
        let (input, h) = hand();
        assert!(!h.enabling(), "released at first");
        input.set_enabling(1, true);
        assert!(h.enabling());
        input.set_enabling(2, false);
        assert!(h.enabling(), "another client cannot release it");
        input.set_enabling(1, false);
        assert!(!h.enabling());
        input.set_enabling(1, true);
        input.set_force(1, [5.0, 0.0]);
        input.release(1);
        assert!(!h.enabling(), "letting go of the arm releases the switch");
    }

    #[test]
    fn a_silent_enabling_switch_is_released() {
        let (input, h) = hand();
        input.set_enabling(1, true);
        std::thread::sleep(std::time::Duration::from_secs_f64(STALE_AFTER_S + 0.05));
        assert!(!h.enabling());
        // Still dragging (fresh hand messages) keeps it held.
        input.set_enabling(1, true);
        std::thread::sleep(std::time::Duration::from_secs_f64(STALE_AFTER_S + 0.05));
        input.set_hand(1, [0.1, 0.0]);
        assert!(h.enabling());
    }

    #[test]
    fn a_silent_hand_decays_to_zero() {
        let (input, mut h) = hand();
        input.set_force(1, [10.0, 0.0]);
        assert_eq!(h.force(&Vec2::zeros(), &Vec2::zeros(), 0.001)[0], 10.0);
        std::thread::sleep(std::time::Duration::from_secs_f64(STALE_AFTER_S + 0.05));
        let mut f = 10.0;
        for _ in 0..1000 {
            let now = h.force(&Vec2::zeros(), &Vec2::zeros(), 0.001)[0];
            assert!(now <= f && now >= 0.0, "monotone decay: {now} after {f}");
            f = now;
        }
        assert!(f < 10.0 * (-9.0f64).exp(), "1 s of 0.1 s decay: {f}");
    }
}
