//! `srxcan record` on a real vcan0, with can-utils' `candump -L` as the
//! witness: the capture holds exactly the frames candump saw, with the same
//! kernel timestamps, across rotated files, and is complete after SIGINT; a
//! recorder that falls behind reports the frames the kernel dropped.
//!
//! Ignored by default; run inside the VM harness (tests/vm/run-tests.sh runs
//! this binary in the guest), or on a machine with a vcan0 that is up:
//! `cargo test -p srxcan --test it record_vcan -- --ignored`.

use srx_driver::bus::Bus;
use srx_driver::bus::socketcan::SocketCanBus;
use srx_driver::frame::{Frame, Timestamp};
use srx_driver::log::read::LogReader;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|p| p.into_inner())
}

fn iface() -> String {
    std::env::var("SRX_VCAN").unwrap_or_else(|_| "vcan0".into())
}

fn dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("srxcan-record-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn read(path: &Path) -> Vec<(Timestamp, Frame)> {
    let mut r = LogReader::open_file(path, false).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut out = Vec::new();
    r.for_each(|t, _, f| {
        out.push((t, *f));
        Ok::<(), ()>(())
    })
    .unwrap_or_else(|_| panic!("{}: unreadable", path.display()));
    out
}

fn signal(child: &Child, sig: libc::c_int) {
    // SAFETY: kill(2) on a child we spawned and have not reaped.
    unsafe { libc::kill(child.id() as libc::pid_t, sig) };
}

/// `srxcan record` and `candump -L` both started and given 3 s to bind
/// before any frame is sent (the VM is slow to start processes): a frame
/// only one of them saw would fail the comparison.
fn start_both(out: &Path, extra: &[&str], witness: &Path) -> (Child, Child) {
    let iface = iface();
    let rec = Command::new(env!("CARGO_BIN_EXE_srxcan"))
        .args(["record", "--bus", &format!("socketcan:{iface}")])
        .arg(out)
        .args(extra)
        .stderr(Stdio::piped())
        .spawn()
        .expect("srxcan record");
    let dump = Command::new("candump")
        // An 8 MiB receive queue, as srxcan record asks for: with the
        // default one the witness itself dropped frames on a loaded VM.
        .args(["-L", "-r", "8388608", &iface])
        .stdout(std::fs::File::create(witness).unwrap())
        .spawn()
        .expect("candump (can-utils)");
    std::thread::sleep(Duration::from_secs(3));
    (rec, dump)
}

fn stop(rec: Child, dump: Child) -> String {
    std::thread::sleep(Duration::from_millis(500));
    signal(&rec, libc::SIGINT);
    signal(&dump, libc::SIGINT);
    let out = rec.wait_with_output().expect("srxcan record exits");
    let mut dump = dump;
    let _ = dump.wait();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "srxcan record: {:?}\n{stderr}", out.status);
    stderr
}

/// Standard and extended ids, lengths 0 to 8, a remote frame every 97th.
fn frame(i: u32) -> Frame {
    let data: Vec<u8> = (0..(i % 9) as u8)
        .map(|k| (i as u8).wrapping_mul(31).wrapping_add(k))
        .collect();
    if i % 97 == 0 {
        Frame::new_remote(0x321, false, 4).unwrap()
    } else if i % 5 == 0 {
        Frame::new_extended(0x1ABC_0000 | i, &data).unwrap()
    } else {
        Frame::new(0x100 + (i % 0x600), &data).unwrap()
    }
}

/// Sends frames 0..n on vcan0, pausing 2 ms after every 50.
fn send(n: u32) {
    send_paced(n, Duration::from_millis(2));
}

/// Sends frames 0..n on vcan0, pausing `pause` after every 50 (so the frames
/// span at least n / 50 pauses of bus time, however fast the machine is).
fn send_paced(n: u32, pause: Duration) {
    let mut tx = SocketCanBus::open(&iface()).unwrap();
    for i in 0..n {
        loop {
            match tx.send(&frame(i)) {
                Ok(()) => break,
                Err(_) => std::thread::sleep(Duration::from_micros(200)),
            }
        }
        if i % 50 == 49 {
            std::thread::sleep(pause);
        }
    }
}

#[test]
#[ignore = "needs vcan0: run through the VM harness (tests/vm)"]
fn record_holds_what_candump_saw_across_rotated_files_after_sigint() {
    let _s = serial();
    let d = dir("rotate");
    let witness = d.join("witness.log");
    let out = d.join("cap.log");
    let (rec, dump) = start_both(&out, &["--rotate-s", "0.5"], &witness);
    let started = Instant::now();
    // 80 pauses of 15 ms: at least 1.2 s of bus time, so --rotate-s 0.5 makes
    // at least three files on any machine (2 ms pauses took longer than 0.5 s
    // only on a slow, emulated one).
    send_paced(4000, Duration::from_millis(15));
    let stderr = stop(rec, dump);
    let want = read(&witness);
    assert!(want.len() >= 4000, "candump saw {} frames", want.len());
    let mut files: Vec<PathBuf> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("cap-")))
        .collect();
    files.sort();
    assert!(
        files.len() >= 2,
        "{} files after {:.1} s at --rotate-s 0.5: {stderr}",
        files.len(),
        started.elapsed().as_secs_f64()
    );
    let got: Vec<(Timestamp, Frame)> = files.iter().flat_map(|f| read(f)).collect();
    assert_eq!(got.len(), want.len(), "{stderr}");
    for (i, (a, b)) in want.iter().zip(&got).enumerate() {
        assert_eq!(a.1, b.1, "frame {i}");
        // Both carry the kernel's receive timestamp; candump prints microseconds.
        assert_eq!(a.0.as_nanos() / 1000, b.0.as_nanos() / 1000, "frame {i} time");
    }
    assert!(stderr.contains("the kernel dropped none"), "{stderr}");
}

#[test]
#[ignore = "needs vcan0: run through the VM harness (tests/vm)"]
fn a_blf_and_an_mcap_capture_are_complete_after_sigint() {
    let _s = serial();
    for ext in ["blf", "mcap"] {
        let d = dir(ext);
        let witness = d.join("witness.log");
        let out = d.join(format!("cap.{ext}"));
        let (rec, dump) = start_both(&out, &[], &witness);
        send(1500);
        let stderr = stop(rec, dump);
        let want = read(&witness);
        let got = read(&out);
        assert_eq!(got.len(), want.len(), "{ext}: {stderr}");
        assert!(want.iter().zip(&got).all(|(a, b)| a.1 == b.1), "{ext}: frames differ");
    }
}

#[test]
#[ignore = "needs vcan0: run through the VM harness (tests/vm)"]
fn a_recorder_that_falls_behind_reports_the_frames_the_kernel_dropped() {
    let _s = serial();
    let d = dir("drops");
    let witness = d.join("witness.log");
    let out = d.join("cap.log");
    let (rec, dump) = start_both(&out, &[], &witness);
    // Stopped, it reads nothing: the socket's receive queue fills and the
    // kernel drops the rest (SO_RXQ_OVFL counts them).
    signal(&rec, libc::SIGSTOP);
    send(30_000);
    signal(&rec, libc::SIGCONT);
    std::thread::sleep(Duration::from_secs(1));
    // One more frame after the drops, which carries the counter.
    send(1);
    let stderr = stop(rec, dump);
    assert!(stderr.contains("WARNING: the kernel dropped"), "{stderr}");
    let got = read(&out);
    assert!(got.len() < 30_001, "{} frames recorded", got.len());
}

#[test]
#[ignore = "needs vcan0: run through the VM harness (tests/vm)"]
fn kernel_drops_count_what_a_full_receive_queue_lost() {
    let _s = serial();
    let mut rx = SocketCanBus::open(&iface()).unwrap();
    while let Ok(Some(_)) = rx.recv(Duration::ZERO) {}
    let small: libc::c_int = 4096;
    // SAFETY: setsockopt with an int of its size on a socket we own.
    let rc = unsafe {
        libc::setsockopt(
            std::os::fd::AsRawFd::as_raw_fd(rx.socket()),
            libc::SOL_SOCKET,
            libc::SO_RCVBUF,
            (&small as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    assert_eq!(rc, 0);
    send(2000);
    let mut n = 0u64;
    while let Ok(Some(_)) = rx.recv(Duration::from_millis(200)) {
        n += 1;
    }
    // The counter comes with the next frame after a drop.
    send(1);
    while let Ok(Some(_)) = rx.recv(Duration::from_millis(200)) {
        n += 1;
    }
    let drops = rx.kernel_drops();
    assert!(drops > 0, "received {n}, no drops counted");
    assert_eq!(n + drops, 2001, "received {n} + dropped {drops}");
}

#[test]
#[ignore = "needs vcan0: run through the VM harness (tests/vm)"]
fn count_stops_the_capture_after_that_many_frames_with_a_finished_file() {
    let _s = serial();
    let d = dir("count");
    let out = d.join("cap.asc");
    let rec = Command::new(env!("CARGO_BIN_EXE_srxcan"))
        .args(["record", "--bus", &format!("socketcan:{}", iface())])
        .arg(&out)
        .args(["--count", "100"])
        .stderr(Stdio::piped())
        .spawn()
        .expect("srxcan record");
    std::thread::sleep(Duration::from_secs(3));
    send(500);
    let o = rec.wait_with_output().expect("srxcan record exits by itself");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(stderr.contains("recorded 100 frames"), "{stderr}");
    let got = read(&out);
    assert_eq!(got.len(), 100);
    assert!(
        got.iter().enumerate().all(|(i, (_, f))| *f == frame(i as u32)),
        "not the first 100 frames sent"
    );
}
