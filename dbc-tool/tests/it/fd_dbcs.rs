//! CAN FD messages in DBCs as cantools and Vector's tools write them: the
//! `VFrameFormat` and `CANFD_BRS` attributes, lengths past 8 bytes and their
//! DLC codes, and FD frames decoded and built from them.

use srx_dbc::load::{Database, Lookup};
use srx_protocol::frame::{FD_BRS, Frame};

/// What cantools 45 writes for a bus of `BusType` "CAN FD" (its writer's
/// output, signals as it orders them): enum definitions, a string default,
/// index values 14 and 15.
const CANTOOLS_FD: &str = r#"VERSION ""

BS_:

BU_: ECU

BO_ 256 FdMsg: 24 ECU
 SG_ B : 150|16@1+ (1,0) [0|0] ""  ECU
 SG_ A : 0|16@1+ (1,0) [0|0] ""  ECU

BO_ 2147488308 ExtFd: 64 ECU
 SG_ C : 500|8@1+ (1,0) [0|0] ""  ECU

BO_ 512 Classic: 8 ECU
 SG_ D : 0|8@1+ (1,0) [0|0] ""  ECU

BO_ 513 ShortFd: 6 ECU
 SG_ E : 0|8@1+ (1,0) [0|0] ""  ECU

BA_DEF_  "BusType" STRING ;
BA_DEF_ BO_  "VFrameFormat" ENUM  "StandardCAN","ExtendedCAN","reserved","J1939PG","reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved","StandardCAN_FD","ExtendedCAN_FD";
BA_DEF_ BO_  "CANFD_BRS" ENUM  "0","1";
BA_DEF_DEF_  "BusType" "CAN FD";
BA_DEF_DEF_  "VFrameFormat" "StandardCAN";
BA_DEF_DEF_  "CANFD_BRS" "1";
BA_ "BusType" "CAN FD";
BA_ "VFrameFormat" BO_ 256 14;
BA_ "VFrameFormat" BO_ 2147488308 15;
BA_ "VFrameFormat" BO_ 513 14;
BA_ "CANFD_BRS" BO_ 513 0;
"#;

fn message<'a>(db: &'a Database, name: &str) -> &'a srx_dbc::load::MessageDef {
    db.message_by_name(name).unwrap_or_else(|| panic!("no message {name}"))
}

#[test]
fn cantools_fd_attributes_make_fd_messages_with_their_brs() {
    let db = Database::parse(CANTOOLS_FD).unwrap();
    let fd = message(&db, "FdMsg");
    assert!(fd.fd && fd.brs);
    assert_eq!((fd.size, fd.dlc()), (24, 12));
    let ext = message(&db, "ExtFd");
    assert!(ext.fd && ext.brs && ext.extended);
    assert_eq!(ext.dlc(), 15);
    let classic = message(&db, "Classic");
    assert!(!classic.fd && !classic.brs);
    assert_eq!(classic.dlc(), 8);
    // An FD message of 6 bytes, without the bit rate switch.
    let short = message(&db, "ShortFd");
    assert!(short.fd && !short.brs);
    assert_eq!(short.dlc(), 6);
}

#[test]
fn an_fd_frame_decodes_signals_past_byte_8_and_message_frames_are_fd() {
    let db = Database::parse(CANTOOLS_FD).unwrap();
    let m = message(&db, "FdMsg");
    let mut payload = [0u8; 24];
    payload[0] = 0x34;
    payload[1] = 0x12;
    // B at bit 150: bytes 18 (bits 6, 7) .. 20.
    let b: u32 = 0xBEEF;
    let word = (b << 6) as u64;
    payload[18..21].copy_from_slice(&word.to_le_bytes()[..3]);
    let f = m.frame(&payload).unwrap();
    assert!(f.is_fd() && f.brs());
    assert_eq!(f.fd_flags, FD_BRS);
    let Ok(Lookup::Known(d)) = db.decode(&f) else {
        panic!("FdMsg not decoded");
    };
    let values: Vec<(String, f64)> = d.signals().map(|s| (s.name().to_string(), s.value)).collect();
    assert_eq!(values, [("B".to_string(), 48879.0), ("A".to_string(), 4660.0)]);
    // A payload of no FD length is padded to the next one.
    let ext = message(&db, "ExtFd");
    let f = ext.frame(&[1; 50]).unwrap();
    assert_eq!((f.len(), f.dlc(), f.extended), (64, 15, true));
    assert_eq!(&f.data()[50..], &[0; 14]);
    // Classic messages still build classic frames.
    let f = message(&db, "Classic").frame(&[7]).unwrap();
    assert_eq!(f, Frame::new(512, &[7]).unwrap());
}

/// Vector's CANdb++ writes the enum index as the default and may define
/// VFrameFormat as an INT; the index then names Vector's list. A message
/// longer than 8 bytes with no VFrameFormat is FD too.
#[test]
fn vector_int_frame_format_and_long_messages_without_the_attribute() {
    let text = r#"VERSION ""

BS_:

BU_: ECU

BO_ 16 Plain: 8 ECU
 SG_ A : 0|8@1+ (1,0) [0|0] "" ECU

BO_ 17 FdInt: 12 ECU
 SG_ A : 88|8@1+ (1,0) [0|0] "" ECU

BO_ 18 LongNoAttr: 32 ECU
 SG_ A : 248|8@1+ (1,0) [0|0] "" ECU

BA_DEF_ BO_  "VFrameFormat" INT 0 15;
BA_DEF_DEF_  "VFrameFormat" 0;
BA_ "VFrameFormat" BO_ 17 14;
"#;
    let db = Database::parse(text).unwrap();
    assert!(!message(&db, "Plain").fd);
    let fd = message(&db, "FdInt");
    assert!(fd.fd && fd.brs, "no CANFD_BRS: Vector's default, on");
    assert_eq!(fd.dlc(), 9);
    let long = message(&db, "LongNoAttr");
    assert!(long.fd);
    assert_eq!(long.dlc(), 13);
}

/// A VFrameFormat value that names no format does not fail the load: it
/// is a note, and the message is read by its length.
#[test]
fn an_unknown_frame_format_is_a_note() {
    let text = r#"VERSION ""

BS_:

BU_: ECU

BO_ 16 Odd: 8 ECU
 SG_ A : 0|8@1+ (1,0) [0|0] "" ECU

BA_DEF_ BO_  "VFrameFormat" INT 0 99;
BA_ "VFrameFormat" BO_ 16 42;
"#;
    let db = Database::parse(text).unwrap();
    assert!(!message(&db, "Odd").fd);
    assert!(
        db.notes().iter().any(|n| n.contains("VFrameFormat 42")),
        "{:?}",
        db.notes()
    );
}
