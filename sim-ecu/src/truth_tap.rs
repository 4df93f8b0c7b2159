//! The plant's true state at each cycle's sampling instant, handed from the
//! simulated ECU to the run's analysis in the same process, beside the bus
//! and never over it ([`TruthTap`]). Only a simulation has one: a real arm's
//! run has no true state to compare its measurements with.
//!
//! The simulated ECU writes cycle k's sample when it handles `Sync(k)`,
//! before it sends that cycle's encoder and sensor frames; the analysis
//! reads it when the loop hands it cycle k's record, which is after those
//! frames arrived. A slot per cycle in a small ring, each a sequence lock
//! over atomics ([`SeqCell`]): neither side ever waits on a lock or
//! allocates, and a sample that was overwritten (or never written) reads as
//! `None`, never as another cycle's.

use crate::live::SeqCell;

/// Cycles the ring holds: the ECU runs at most a cycle or two ahead of the
/// analysis (it answers Sync(k) before the loop records cycle k).
const SLOTS: usize = 64;

/// Values per slot: the cycle, t, q, qd, x_I, in view, the torque applied
/// and the person's joint torque.
const VALUES: usize = 13;

/// The true state the plant had when the sensors sampled cycle `cycle`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrueSample {
    /// The cycle k of the Sync that sampled it.
    pub cycle: u64,
    /// Experiment time (the plant's clock) \[s\].
    pub t: f64,
    /// Joint angles \[rad\] (not quantised).
    pub q: [f64; 2],
    /// Joint velocities \[rad/s\] (not filtered).
    pub qd: [f64; 2],
    /// The end effector's true image position \[V\] (the true camera, no noise).
    pub x_image: [f64; 2],
    /// Whether the spot is inside the camera's field of view.
    pub in_view: bool,
    /// The motor torque the plant was driven with over the period that ended
    /// here (after the amplifiers' saturation, with any brake) \[N m\].
    pub tau_applied: [f64; 2],
    /// The person's joint torque J_r(q)^T f_e (tau_e of (14)) \[N m\].
    pub tau_person: [f64; 2],
}

/// The ring the simulated ECU writes true samples into and the analysis
/// reads them from (wait-free both ways).
#[derive(Debug)]
pub struct TruthTap {
    slots: [SeqCell<VALUES>; SLOTS],
}

impl Default for TruthTap {
    fn default() -> Self {
        TruthTap {
            slots: std::array::from_fn(|_| SeqCell::default()),
        }
    }
}

impl TruthTap {
    /// Publishes `s` (one writer: the simulated ECU).
    pub fn publish(&self, s: &TrueSample) {
        let v = [
            s.cycle as f64,
            s.t,
            s.q[0],
            s.q[1],
            s.qd[0],
            s.qd[1],
            s.x_image[0],
            s.x_image[1],
            if s.in_view { 1.0 } else { 0.0 },
            s.tau_applied[0],
            s.tau_applied[1],
            s.tau_person[0],
            s.tau_person[1],
        ];
        self.slots[(s.cycle % SLOTS as u64) as usize].write(&v);
    }

    /// Cycle `cycle`'s sample, if it was published and not yet overwritten.
    pub fn get(&self, cycle: u64) -> Option<TrueSample> {
        let (v, writes) = self.slots[(cycle % SLOTS as u64) as usize].read();
        (writes > 0 && v[0] == cycle as f64).then_some(TrueSample {
            cycle,
            t: v[1],
            q: [v[2], v[3]],
            qd: [v[4], v[5]],
            x_image: [v[6], v[7]],
            in_view: v[8] != 0.0,
            tau_applied: [v[9], v[10]],
            tau_person: [v[11], v[12]],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(cycle: u64) -> TrueSample {
        TrueSample {
            cycle,
            t: cycle as f64 * 0.002,
            q: [0.1, -0.2],
            qd: [0.3, 0.4],
            x_image: [1.0, -1.0],
            in_view: cycle % 2 == 0,
            tau_applied: [0.5, -0.5],
            tau_person: [0.01, 0.02],
        }
    }

    #[test]
    fn a_sample_reads_back_for_its_own_cycle_only() {
        let tap = TruthTap::default();
        assert_eq!(tap.get(3), None, "nothing published yet");
        tap.publish(&sample(3));
        assert_eq!(tap.get(3), Some(sample(3)));
        assert_eq!(tap.get(4), None);
        // The ring's slot of cycle 3 taken by cycle 3 + SLOTS: 3 is gone, not misread.
        tap.publish(&sample(3 + SLOTS as u64));
        assert_eq!(tap.get(3), None);
        assert_eq!(tap.get(3 + SLOTS as u64), Some(sample(3 + SLOTS as u64)));
    }
}
