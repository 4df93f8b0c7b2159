//! Test only: the generator's CAN FD output, compiled. `fd_example_gen.rs`
//! is what srx-dbc generates from `dbc-tool/tests/data/fd_codegen.dbc` (an
//! E2E FD command of 24 bytes with signals past byte 8 and a 64-bit tag, a
//! 48-byte FD sample, a 12-byte FD message without BRS, a classic one);
//! srx-dbc's `generated_fd_example_matches_its_dbc` keeps it current. The
//! tests here check that those types build the FD frames the DBC says and
//! read back what they wrote.

// The generator's whole output; the tests use part of it. As a private
// module it is no exported API, so clippy also asks `to_frame` of these
// `Copy` types to take `self` by value, which it does not for the public
// `messages` (clippy's avoid-breaking-exported-api).
#![allow(dead_code, clippy::wrong_self_convention)]

use crate::messages::{DecodeError, EncodeError};

include!("fd_example_gen.rs");

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{FD_BRS, FrameKind};

    #[test]
    fn an_fd_message_builds_its_fd_frame_and_reads_back_what_it_wrote() {
        let mut cmd = FdCommand::new(FdCommandEnable::On, 1.5, -0.25, 0.0).unwrap();
        cmd.set_tag_raw(0x0123_4567_89AB_CDEF).unwrap();
        cmd.seal(21);
        let f = cmd.to_frame();
        assert_eq!(
            (f.id, f.kind, f.len(), f.fd_flags, f.dlc()),
            (64, FrameKind::Fd, 24, FD_BRS, 12)
        );
        // The tag in bytes 16..24, little endian.
        assert_eq!(f.data()[16..24], 0x0123_4567_89AB_CDEFu64.to_le_bytes());
        let back = FdCommand::from_frame(&f).unwrap();
        assert!(back.crc_ok());
        assert_eq!(back.alive_counter_raw(), 21 % 16);
        assert_eq!(
            (back.enable(), back.tau1(), back.tau2()),
            (FdCommandEnable::On, 1.5, -0.25)
        );
        assert_eq!(back.tag_raw(), 0x0123_4567_89AB_CDEF);
        // A flipped bit past byte 8 breaks the CRC.
        let mut bad = f;
        bad.data_mut()[20] ^= 0x10;
        assert!(!FdCommand::from_frame(&bad).unwrap().crc_ok());
    }

    #[test]
    fn fd_flags_lengths_and_the_dispatcher_follow_the_dbc() {
        let mut s = FdSample::zeroed();
        s.set_q1(-3.25).unwrap();
        s.set_last_raw(0xA5).unwrap();
        let f = s.sealed(3).to_frame();
        assert_eq!((f.len(), f.dlc(), f.brs()), (48, 14, true));
        assert_eq!(f.data()[47], 0xA5);
        match decode_frame(&f) {
            Ok(Message::FdSample(m)) => assert!(m.crc_ok() && m.q1() == -3.25 && m.last_raw() == 0xA5),
            other => panic!("{other:?}"),
        }
        let n = NoBrs::new(655.35).unwrap().to_frame();
        assert_eq!((n.kind, n.len(), n.brs(), n.dlc()), (FrameKind::Fd, 12, false, 9));
        const { assert!(NoBrs::FD && !NoBrs::BRS && FdSample::BRS) };
        // The classic message is still a classic frame.
        let c = Classic::new(7.0).unwrap().to_frame();
        assert_eq!((c.kind, c.len()), (FrameKind::Data, 4));
        // A payload of the wrong length is refused.
        assert_eq!(
            decode(128, &[0; 24]),
            Err(DecodeError::WrongLength {
                id: 128,
                expected: 48,
                got: 24
            })
        );
    }
}
