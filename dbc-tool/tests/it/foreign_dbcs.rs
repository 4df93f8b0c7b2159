//! DBCs in the forms other tools write, loaded and decoded as cantools
//! (45.1) loads and decodes them: extended multiplexing (`SG_MUL_VAL_`
//! ranges, several per signal, cascaded switches, and the nested form
//! cantools itself writes), CANdb++'s conventions (the independent-signals
//! placeholder, long names, a length that is no frame length), frames
//! longer than their message; and the limits on what a DBC may declare.
//! The expected values are cantools 45.1's decoding of the same frames.

use srx_dbc::{Database, FrameDecodeError, Lookup};

const HEAD: &str = "VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: ECU\n\n";

/// Extended multiplexing as a hand-written DBC has it: `Mux1 m1M` is both
/// selected (by Mux0 = 1) and a switch.
const EXT_MUX: &str = "BO_ 100 ExtMux: 8 ECU
 SG_ Mux0 M : 0|8@1+ (1,0) [0|255] \"\" ECU
 SG_ Mux1 m1M : 8|8@1+ (1,0) [0|255] \"\" ECU
 SG_ A m0 : 8|16@1+ (1,0) [0|65535] \"\" ECU
 SG_ B m2 : 16|16@1+ (1,0) [0|65535] \"\" ECU
 SG_ C m3 : 16|16@1+ (1,0) [0|65535] \"\" ECU
 SG_ D m5 : 24|8@1+ (1,0) [0|255] \"\" ECU

SG_MUL_VAL_ 100 Mux1 Mux0 1-1;
SG_MUL_VAL_ 100 A Mux0 0-0, 4-6;
SG_MUL_VAL_ 100 B Mux1 2-2;
SG_MUL_VAL_ 100 C Mux1 3-4, 9-9;
SG_MUL_VAL_ 100 D Mux0 5-5;
";

/// The same message as cantools 45.1 writes it (`as_dbc_string`): signals
/// in reverse, the nested switch as a second `M`, each `mN` the last value.
const EXT_MUX_CANTOOLS: &str = "BO_ 100 ExtMux: 8 ECU
 SG_ D m5 : 24|8@1+ (1,0) [0|255] \"\"  ECU
 SG_ C m9 : 16|16@1+ (1,0) [0|65535] \"\"  ECU
 SG_ B m2 : 16|16@1+ (1,0) [0|65535] \"\"  ECU
 SG_ A m0 : 8|16@1+ (1,0) [0|65535] \"\"  ECU
 SG_ Mux1 M : 8|8@1+ (1,0) [0|255] \"\"  ECU
 SG_ Mux0 M : 0|8@1+ (1,0) [0|255] \"\"  ECU

SG_MUL_VAL_ 100 Mux1 Mux0 1-1;
SG_MUL_VAL_ 100 A Mux0 0-0, 4-6;
SG_MUL_VAL_ 100 B Mux1 2-2;
SG_MUL_VAL_ 100 C Mux1 3-4, 9-9;
SG_MUL_VAL_ 100 D Mux0 5-5;
";

fn db(body: &str) -> Database {
    Database::parse(&format!("{HEAD}{body}")).unwrap_or_else(|e| panic!("{e}"))
}

fn signals(db: &Database, id: u32, data: &[u8]) -> Vec<(String, f64)> {
    match db.decode_data(id, false, data) {
        Ok(Lookup::Known(d)) => {
            let mut v: Vec<(String, f64)> = d.signals().map(|s| (s.name().to_owned(), s.value)).collect();
            v.sort_by(|a, b| a.0.cmp(&b.0));
            v
        }
        other => panic!("{other:?}"),
    }
}

fn named(v: &[(&str, f64)]) -> Vec<(String, f64)> {
    v.iter().map(|(n, x)| (n.to_string(), *x)).collect()
}

#[test]
fn extended_multiplexing_selects_signals_as_cantools_does_in_both_written_forms() {
    // cantools 45.1: m.decode(bytes.fromhex(...)) for each frame.
    let cases: [(&str, &[(&str, f64)]); 5] = [
        ("0009080706050403", &[("A", 2057.0), ("Mux0", 0.0)]),
        ("0102341200000000", &[("B", 4660.0), ("Mux0", 1.0), ("Mux1", 2.0)]),
        ("0104341200000000", &[("C", 4660.0), ("Mux0", 1.0), ("Mux1", 4.0)]),
        ("0109341200000000", &[("C", 4660.0), ("Mux0", 1.0), ("Mux1", 9.0)]),
        ("0503aabb00000000", &[("A", 43523.0), ("D", 187.0), ("Mux0", 5.0)]),
    ];
    for body in [EXT_MUX, EXT_MUX_CANTOOLS] {
        let db = db(body);
        for (hex, want) in cases {
            let data: Vec<u8> = (0..8)
                .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap())
                .collect();
            assert_eq!(signals(&db, 100, &data), named(want), "{hex}");
        }
    }
}

#[test]
fn signals_that_are_present_together_may_not_share_bits_even_with_extended_multiplexing() {
    // A and D both selected by Mux0 = 5 would overlap.
    let bad = EXT_MUX.replace(" SG_ D m5 : 24|8@1+", " SG_ D m5 : 16|8@1+");
    let e = Database::parse(&format!("{HEAD}{bad}")).unwrap_err().to_string();
    assert!(e.contains("shares bits with signal A"), "{e}");
}

#[test]
fn a_cycle_of_switches_is_refused() {
    let bad = format!(
        "{HEAD}BO_ 1 M: 8 ECU\n SG_ S M : 0|8@1+ (1,0) [0|0] \"\" ECU\n SG_ X m1M : 8|8@1+ (1,0) [0|0] \"\" ECU\n SG_ Y m1M : 16|8@1+ (1,0) [0|0] \"\" ECU\n\nSG_MUL_VAL_ 1 X Y 1-1;\nSG_MUL_VAL_ 1 Y X 1-1;\n"
    );
    let e = Database::parse(&bad).unwrap_err().to_string();
    assert!(e.contains("cycle"), "{e}");
}

#[test]
fn candb_independent_signals_placeholder_is_ignored_with_a_note() {
    // As CANdb++ writes it: id 0xC0000000, length 0, signals in no frame.
    let db = db("BO_ 3221225472 VECTOR__INDEPENDENT_SIG_MSG: 0 Vector__XXX
 SG_ Orphan : 0|8@1+ (1,0) [0|0] \"\" Vector__XXX

BO_ 16 Real: 1 ECU
 SG_ V : 0|8@1+ (1,0) [0|255] \"\" ECU
");
    assert_eq!(db.messages().len(), 1);
    assert_eq!(db.messages()[0].name, "Real");
    assert!(
        db.notes().iter().any(|n| n.contains("VECTOR__INDEPENDENT_SIG_MSG")),
        "{:?}",
        db.notes()
    );
}

#[test]
fn candb_long_names_replace_the_truncated_ones() {
    let db = db(r#"BO_ 16 VeryLongMessageNameThatCANdbCu: 2 ECU
 SG_ VeryLongSignalNameThatCANdbCutsA : 0|8@1+ (1,0) [0|255] "" ECU
 SG_ Short : 8|8@1+ (1,0) [0|255] "" ECU

BA_DEF_ BO_  "SystemMessageLongSymbol" STRING ;
BA_DEF_ SG_  "SystemSignalLongSymbol" STRING ;
BA_DEF_DEF_  "SystemMessageLongSymbol" "";
BA_DEF_DEF_  "SystemSignalLongSymbol" "";
BA_ "SystemMessageLongSymbol" BO_ 16 "VeryLongMessageNameThatCANdbCutsAt32Characters";
BA_ "SystemSignalLongSymbol" SG_ 16 VeryLongSignalNameThatCANdbCutsA "VeryLongSignalNameThatCANdbCutsAt32Characters";
VAL_ 16 VeryLongSignalNameThatCANdbCutsA 1 "one" ;
"#);
    let m = db.message(16, false).unwrap();
    assert_eq!(m.name, "VeryLongMessageNameThatCANdbCutsAt32Characters");
    assert!(
        db.message_by_name("VeryLongMessageNameThatCANdbCutsAt32Characters")
            .is_some()
    );
    let s = &m.signals[0];
    assert_eq!(s.name, "VeryLongSignalNameThatCANdbCutsAt32Characters");
    // Tables keyed by the written name still apply.
    assert_eq!(s.label(1), Some("one"));
    assert_eq!(m.signals[1].name, "Short");
}

#[test]
fn a_length_that_is_no_frame_length_loads_with_a_note_naming_the_message() {
    let db = db("BO_ 16 Ten: 10 ECU\n SG_ Last : 72|8@1+ (1,0) [0|255] \"\" ECU\n");
    assert_eq!(db.message(16, false).unwrap().size, 10);
    assert!(
        db.notes().iter().any(|n| n.contains("Ten") && n.contains("10 bytes")),
        "{:?}",
        db.notes()
    );
    // A 12-byte FD frame of it decodes from its first 10 bytes.
    let mut data = [0u8; 12];
    data[9] = 0x42;
    assert_eq!(signals(&db, 16, &data), named(&[("Last", 66.0)]));
}

#[test]
fn a_frame_longer_than_its_message_decodes_and_a_shorter_one_is_refused() {
    let db = db("BO_ 16 Five: 5 ECU\n SG_ V : 32|8@1+ (1,0) [0|255] \"\" ECU\n");
    assert_eq!(
        signals(&db, 16, &[0, 0, 0, 0, 7, 0xAA, 0xAA, 0xAA]),
        named(&[("V", 7.0)])
    );
    match db.decode_data(16, false, &[0, 0, 0, 0]) {
        Err(FrameDecodeError::WrongLength {
            expected: 5, got: 4, ..
        }) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn duplicate_message_names_are_refused() {
    let e = Database::parse(&format!(
        "{HEAD}BO_ 16 Same: 1 ECU\n SG_ A : 0|8@1+ (1,0) [0|0] \"\" ECU\n\nBO_ 17 Same: 1 ECU\n SG_ B : 0|8@1+ (1,0) [0|0] \"\" ECU\n"
    ))
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("Same") && e.contains("defined twice") && !e.contains('\n'),
        "{e}"
    );
}

#[test]
fn a_scaling_whose_values_cannot_be_represented_is_refused() {
    let e = Database::parse(&format!(
        "{HEAD}BO_ 16 M: 1 ECU\n SG_ A : 0|8@1+ (1e300,0) [0|0] \"\" ECU\n"
    ))
    .unwrap_err()
    .to_string();
    assert!(e.contains("1e300") && e.contains("beyond"), "{e}");
    // A large but representable one loads.
    db("BO_ 16 M: 8 ECU\n SG_ A : 0|64@1+ (1e12,0) [0|0] \"\" ECU\n");
}

#[test]
fn declared_counts_and_sizes_have_limits_each_refused_in_one_line() {
    let mut many = String::from("BO_ 16 M: 64 ECU\n");
    for i in 0..=srx_dbc::MAX_SIGNALS_PER_MESSAGE {
        many.push_str(&format!(" SG_ S{i} m{i} : 8|8@1+ (1,0) [0|0] \"\" ECU\n"));
    }
    many.push_str(" SG_ Sw M : 0|8@1+ (1,0) [0|0] \"\" ECU\n");
    let e = Database::parse(&format!("{HEAD}{many}")).unwrap_err().to_string();
    assert!(e.contains("signals, more than the 2048"), "{e}");
    let long = "x".repeat(srx_dbc::MAX_COMMENT_BYTES + 1);
    let e = Database::parse(&format!("{HEAD}BO_ 16 M: 1 ECU\n\nCM_ BO_ 16 \"{long}\";\n"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("comment") && e.len() < 200, "{e}");
    let dir = std::env::temp_dir().join(format!("srx-dbc-big-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let big = dir.join("big.dbc");
    // A 50 MB file (sparse): refused from its size, before it is read.
    std::fs::File::create(&big).unwrap().set_len(50_000_000).unwrap();
    let t = std::time::Instant::now();
    let e = Database::from_file(&big).unwrap_err().to_string();
    assert!(e.contains("larger than") && t.elapsed().as_secs_f64() < 1.0, "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_dbc_parsed_in_pieces_is_the_dbc_and_errors_keep_their_line() {
    // Over 256 KiB, so the loader parses it in several pieces; a comment
    // spanning lines holds a `BO_ ` at a line start, which is no cut.
    let mut text = String::from(HEAD);
    for i in 0..6000u32 {
        text.push_str(&format!(
            "BO_ {} M{i}: 2 ECU\n SG_ S{i} : 0|16@1+ (0.5,0) [0|0] \"\" ECU\n\n",
            0x8000_0000u32 | i
        ));
        if i == 3000 {
            text.push_str("CM_ BO_ 2147483649 \"two\nBO_ 7 lines\";\n");
        }
    }
    let db = Database::parse(&text).unwrap();
    assert_eq!(db.messages().len(), 6000);
    assert_eq!(db.message(5999, true).unwrap().signals[0].name, "S5999");
    assert_eq!(
        db.message(1, true).unwrap().comment.as_deref(),
        Some("two\nBO_ 7 lines")
    );
    let bad = text.replacen(" SG_ S5000 : 0|16@1+", " SG_ S5000 : 0|16@1x", 1);
    let want = bad.lines().position(|l| l.contains("SG_ S5000")).unwrap() + 1;
    let e = Database::parse(&bad).unwrap_err();
    assert_eq!(e.line_col().map(|p| p.0), Some(want), "{e}");
}
