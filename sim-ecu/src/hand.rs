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
//! - the grip stiffens while the pointer holds still ([`Grip`]): a person who
//!   has put the pointer on a target and keeps it there is asking for the arm
//!   to be *there*, and a relaxed 150 N/m spring stops short of it by the
//!   friction over the stiffness (a few cm); the grip adds a stiffer spring
//!   (up to [`GRIP_STIFFNESS_MAX_N_PER_M`], reached in [`GRIP_RAMP_S`]) whose
//!   own force is capped at [`GRIP_FORCE_MAX_N`], and lets go of it at once
//!   when the pointer moves again;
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

/// The pointer counts as holding still while it stays within this distance
/// of where it came to rest \[m\].
pub const GRIP_STILL_M: f64 = 0.002;
/// The grip's extra stiffness at its firmest \[N/m\]: against the plant's
/// friction and bias (about 2.5 N at the tip in experiment 2) it leaves the
/// arm under 1 mm from a still pointer.
pub const GRIP_STIFFNESS_MAX_N_PER_M: f64 = 3000.0;
/// How long a still pointer takes to bring the grip from relaxed to firmest \[s\].
pub const GRIP_RAMP_S: f64 = 1.5;
/// The most force the grip adds to the relaxed spring \[N\]: well under the
/// contact limits (10 N in experiment 2), so a stiff grip never turns a held
/// arm into a contact fault when the robot moves it.
pub const GRIP_FORCE_MAX_N: f64 = 5.0;
/// The grip's damping per unit of its stiffness \[s\] (as the model person's
/// co-contraction: D = 0.05 s K), about 0.8 of critical for the arm's tip.
pub const GRIP_DAMPING_PER_STIFFNESS_S: f64 = 0.05;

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
    grip: Grip,
}

/// The grip that stiffens while the pointer holds still (see the [module docs](self)).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Grip {
    /// Where the pointer came to rest \[m\], while it holds still.
    rest: Option<[f64; 2]>,
    /// The extra stiffness now \[N/m\].
    stiffness: f64,
}

impl Grip {
    /// The grip's force for the pointer at `p`, the tip at `r` moving at `v`,
    /// `dt` \[s\] after the last step: a spring-damper of the grip's
    /// stiffness, capped at [`GRIP_FORCE_MAX_N`] (direction kept).
    pub fn force(&mut self, p: [f64; 2], r: &Vec2, v: &Vec2, dt: f64) -> Vec2 {
        let still = self
            .rest
            .is_some_and(|a| (a[0] - p[0]).hypot(a[1] - p[1]) <= GRIP_STILL_M);
        if still {
            let rate = GRIP_STIFFNESS_MAX_N_PER_M / GRIP_RAMP_S;
            self.stiffness = (self.stiffness + rate * dt.max(0.0)).min(GRIP_STIFFNESS_MAX_N_PER_M);
        } else {
            self.rest = Some(p);
            self.stiffness = 0.0;
        }
        let k = self.stiffness;
        if k <= 0.0 {
            return Vec2::zeros();
        }
        let d = saturate(Vec2::new(p[0], p[1]) - r, GRIP_FORCE_MAX_N / k);
        saturate(d * k - v * (GRIP_DAMPING_PER_STIFFNESS_S * k), GRIP_FORCE_MAX_N)
    }

    /// The extra stiffness now \[N/m\] (0: relaxed).
    pub fn stiffness(&self) -> f64 {
        self.stiffness
    }

    /// Lets go: the next hold starts relaxed.
    pub fn relax(&mut self) {
        *self = Grip::default();
    }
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
            grip: Grip::default(),
        }
    }

    /// The force on the end effector at position `r` \[m\] and velocity `v`
    /// \[m/s\], for a step of `dt` \[s\] since the last call.
    pub fn force(&mut self, r: &Vec2, v: &Vec2, dt: f64) -> Vec2 {
        let state = self.input.read();
        let f = if state.age_s > STALE_AFTER_S && state.command != HandCommand::Released {
            self.grip.relax();
            self.last * (-dt / DECAY_TIME_S).exp()
        } else {
            match state.command {
                HandCommand::Released => {
                    self.grip.relax();
                    Vec2::zeros()
                }
                HandCommand::Hand(p) => {
                    // The relaxed spring on a displacement saturated first, so
                    // that a pointer however far away pulls with f_max, never
                    // with an overflow.
                    let d = saturate(Vec2::new(p[0], p[1]) - r, self.f_max / self.stiffness.max(1e-9));
                    let relaxed = d * self.stiffness - v * self.damping;
                    saturate(relaxed + self.grip.force(p, r, v, dt), self.f_max)
                }
                HandCommand::Force(f) => {
                    self.grip.relax();
                    saturate(Vec2::new(f[0], f[1]), self.f_max)
                }
            }
        };
        self.last = if f.norm() < 1e-9 { Vec2::zeros() } else { f };
        self.last
    }

    /// The grip's extra stiffness now \[N/m\] (0: relaxed).
    pub fn grip_stiffness(&self) -> f64 {
        self.grip.stiffness()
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
    fn a_pointer_however_far_pulls_with_the_limit_never_with_nothing() {
        let (input, mut h) = hand();
        input.set_hand(1, [1e308, 1e308]);
        let f = h.force(&Vec2::zeros(), &Vec2::zeros(), 0.001);
        assert!((f.norm() - 20.0).abs() < 1e-9, "{f}");
        assert!((f[0] - f[1]).abs() < 1e-9 && f[0] > 0.0, "toward the pointer: {f}");
    }

    #[test]
    fn a_still_pointer_stiffens_the_grip_until_friction_gives_and_a_moving_one_relaxes_it() {
        let (input, mut h) = hand();
        // 2.5 N of friction holds the arm 2 mm short of the pointer: the
        // relaxed 300 N/m spring gives 0.6 N there.
        let r = Vec2::new(0.0, 0.0);
        input.set_hand(1, [0.002, 0.0]);
        let f0 = h.force(&r, &Vec2::zeros(), 0.002)[0];
        assert!((f0 - 0.6).abs() < 0.01, "{f0}");
        let mut f = f0;
        for _ in 0..(GRIP_RAMP_S / 0.002) as usize {
            f = h.force(&r, &Vec2::zeros(), 0.002)[0];
        }
        assert!(f > 2.5 + 0.6, "held still for {GRIP_RAMP_S} s, the grip pulls {f} N");
        assert!((h.grip_stiffness() - GRIP_STIFFNESS_MAX_N_PER_M).abs() < 1e-6);
        // Far off, the grip's part stays under its cap.
        input.set_hand(1, [0.0021, 0.0]);
        let far = h.force(&Vec2::new(-0.05, 0.0), &Vec2::zeros(), 0.002)[0];
        assert!(far <= 300.0 * 0.0521 + GRIP_FORCE_MAX_N + 1e-9, "{far}");
        // The pointer moves on: the grip lets go at once.
        input.set_hand(1, [0.05, 0.0]);
        h.force(&r, &Vec2::zeros(), 0.002);
        assert_eq!(h.grip_stiffness(), 0.0);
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
