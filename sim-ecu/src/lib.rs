//! # srx-sim-ecu: the simulated SRX-4CH arm
//!
//! (being written: plant, sensors, person, ECU behaviour.)
