//! The SRX-4CH's ECU (protocol 3.0) as a [`JointBackend`]: the loop's frames
//! as they always were ([`crate::wire`]): one `TorqueCmd` per cycle, one
//! `ControllerCmd` per command, the ECU's own samples and `EcuStatus`. The
//! ECU supervises itself (its watchdog, its quick stop), so [`tick`]
//! finds nothing.
//!
//! [`tick`]: JointBackend::tick

use super::{DriveFault, JointBackend, RxList, TxList};
use crate::wire::{self, Command, Decoder, EncodeError};
use srx_arm::experiment::joints::JointsKind;
use srx_driver::frame::Frame;
use srx_driver::secoc::Authenticator;

/// The ECU backend: the receiver-side E2E state of [`Decoder`].
#[derive(Clone, Debug, Default)]
pub struct SrxEcu {
    decoder: Decoder,
}

impl SrxEcu {
    /// A backend that has seen nothing.
    pub fn new() -> Self {
        SrxEcu::default()
    }
}

impl JointBackend for SrxEcu {
    fn kind(&self) -> JointsKind {
        JointsKind::SrxEcu
    }
    fn classify(&mut self, frame: &Frame, cycle: Option<u64>, out: &mut RxList) {
        out.push(self.decoder.classify(frame, cycle));
    }
    fn tick(&mut self, _k: u64, _tx: &mut TxList) -> Option<DriveFault> {
        None
    }
    fn torque(
        &mut self,
        cycle: u64,
        enable: bool,
        tau: [f64; 2],
        auth: Option<&Authenticator>,
        tx: &mut TxList,
    ) -> Result<(), EncodeError> {
        tx.push(wire::torque_cmd_auth(cycle, enable, tau, auth)?);
        Ok(())
    }
    fn command(&mut self, cmd: Command, counter: u32, ack_fault: u8, auth: Option<&Authenticator>, tx: &mut TxList) {
        tx.push(wire::controller_cmd_auth(cmd, counter, ack_fault, auth));
    }
}
