//! `srxcan monitor` in a real terminal (a detached tmux session of fixed
//! size, driven with `send-keys` and read with `capture-pane`), and `srxcan
//! stats -` on a pipe that is still open. The tmux tests skip themselves
//! without tmux unless `SRX_REQUIRE_PEERS` is set.
//!
//! Nothing here waits for a fixed time: every wait polls for what the screen
//! or the output should show, with a generous timeout that only a hang hits.

use crate::support::{BIN, gen_log, scratch, spawn_fed};
use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const PATIENCE: Duration = Duration::from_secs(60);

/// A tmux server of our own (its own socket), killed when dropped.
struct Tmux {
    bin: PathBuf,
    socket: String,
}

impl Tmux {
    /// A detached session of `w` x `h` cells running `sh`, or `None` without tmux.
    fn start(name: &str, w: u16, h: u16) -> Option<Tmux> {
        let bin = srx_testkit_io::peers::tmux()?;
        let t = Tmux {
            bin,
            socket: format!("srxcan-{}-{name}", std::process::id()),
        };
        let (w, h) = (w.to_string(), h.to_string());
        t.run(&["new-session", "-d", "-s", "m", "-x", &w, "-y", &h, "sh"]);
        t.wait_for("the shell's prompt", |s| !s.trim().is_empty());
        Some(t)
    }

    fn run(&self, args: &[&str]) -> String {
        let o = Command::new(&self.bin)
            .args(["-L", &self.socket, "-f", "/dev/null"])
            .args(args)
            .env("TERM", "xterm-256color")
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "tmux {args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        String::from_utf8_lossy(&o.stdout).into_owned()
    }

    /// Types `line` and Enter into the shell.
    fn type_line(&self, line: &str) {
        self.run(&["send-keys", "-t", "m", "-l", line]);
        self.run(&["send-keys", "-t", "m", "Enter"]);
    }

    fn key(&self, key: &str) {
        self.run(&["send-keys", "-t", "m", key]);
    }

    fn screen(&self) -> String {
        self.run(&["capture-pane", "-p", "-t", "m"])
    }

    /// Polls the screen until `ok` holds for it; panics with the screen after [`PATIENCE`].
    fn wait_for(&self, what: &str, ok: impl Fn(&str) -> bool) -> String {
        let t0 = Instant::now();
        loop {
            let s = self.screen();
            if ok(&s) {
                return s;
            }
            assert!(t0.elapsed() < PATIENCE, "the screen never showed {what}:\n{s}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = Command::new(&self.bin)
            .args(["-L", &self.socket, "kill-server"])
            .output();
    }
}

/// The screen's lines with a shell prompt (`# `, `$ `) in front taken off:
/// what commands printed.
fn printed(screen: &str) -> impl Iterator<Item = &str> {
    screen
        .lines()
        .map(|l| l.trim_start_matches("# ").trim_start_matches("$ "))
}

/// The row of `name` on the screen.
fn row<'a>(screen: &'a str, name: &str) -> Option<&'a str> {
    screen.lines().find(|l| l.split_whitespace().nth(1) == Some(name))
}

/// After the monitor quit: the shell's screen is back (no table left), the
/// exit status was 0, and the terminal is in cooked mode again.
fn check_restored(t: &Tmux) {
    let s = t.wait_for("the exit status", |s| printed(s).any(|l| l.starts_with("EXIT=")));
    assert!(printed(&s).any(|l| l == "EXIT=0"), "{s}");
    assert!(
        !s.contains("rate/Hz") && !s.contains("q: quit"),
        "the table was left on the screen:\n{s}"
    );
    // In raw mode Enter would not end a line for sh: this would never print.
    t.type_line("case \"$(stty -a)\" in *' icanon'*' echo '*) echo COOKED-TTY;; *) echo RAW-TTY;; esac");
    let s = t.wait_for("the stty check", |s| {
        printed(s).any(|l| l == "COOKED-TTY" || l == "RAW-TTY")
    });
    assert!(
        printed(&s).any(|l| l == "COOKED-TTY"),
        "the terminal was left in raw mode:\n{s}"
    );
}

#[test]
fn monitor_of_a_log_draws_its_table_under_tmux_and_q_restores_the_terminal() {
    let d = scratch("monitor-log");
    let log = gen_log(&d, 4000);
    let Some(t) = Tmux::start("log", 132, 24) else { return };
    t.type_line(&format!("{BIN} monitor {log}; echo EXIT=$?"));
    // The whole log plays at its pace; the last table stays until q.
    let s = t.wait_for("every message, the ECU's state and the end of the log", |s| {
        s.contains("[end of input]  4000 frames")
            && s.contains("ECU: Enabled (fault None)")
            && ["Sync", "TorqueCmd", "JointState", "PsdCamera", "EcuStatus"]
                .iter()
                .all(|n| row(s, n).is_some())
    });
    assert!(s.contains("rate/Hz") && s.contains("bus load"), "{s}");
    // id name count rate/Hz ...: the 1 kHz cycle of the log, EcuStatus at 10 Hz.
    let cmd: Vec<&str> = row(&s, "TorqueCmd").unwrap().split_whitespace().collect();
    assert_eq!(cmd[0], "044");
    let rate: f64 = cmd[3].parse().unwrap();
    assert!((rate - 1000.0).abs() < 5.0, "{cmd:?}");
    assert!(cmd.join(" ").contains("Enable: On"), "{cmd:?}");
    let ecu: Vec<&str> = row(&s, "EcuStatus").unwrap().split_whitespace().collect();
    let rate: f64 = ecu[3].parse().unwrap();
    assert!((rate - 10.0).abs() < 0.5, "{ecu:?}");
    t.key("q");
    check_restored(&t);
}

#[test]
fn monitor_of_a_pipe_shows_rows_while_the_pipe_is_still_open_and_ctrl_c_quits() {
    // `candump -L can0 | srxcan monitor -`: rows appear for the frames that
    // came, before the producer ends.
    let d = scratch("monitor-pipe");
    let log = gen_log(&d, 800);
    let fifo = d.join("fifo");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0, "mkfifo");
    let Some(t) = Tmux::start("pipe", 132, 24) else { return };
    t.type_line(&format!("cat {} | {BIN} monitor -; echo EXIT=$?", fifo.display()));
    // Opening blocks until cat opens the other end.
    let mut w = std::fs::OpenOptions::new().write(true).open(&fifo).unwrap();
    w.write_all(&std::fs::read(&log).unwrap()).unwrap();
    w.flush().unwrap();
    let s = t.wait_for("the rows of the frames sent so far", |s| {
        row(s, "TorqueCmd").is_some() && s.contains("ECU: Enabled") && s.contains("800 frames")
    });
    assert!(s.contains("[live]"), "the input has not ended: {s}");
    t.key("C-c");
    // The monitor leaves its screen while the pipe is still open; the
    // pipeline ends once `cat` does.
    t.wait_for("the shell again", |s| !s.contains("q: quit"));
    drop(w);
    check_restored(&t);
}

#[test]
fn monitor_refuses_an_output_that_is_not_a_terminal() {
    let d = scratch("monitor-notty");
    let log = gen_log(&d, 10);
    let o = Command::new(BIN)
        .arg("monitor")
        .arg(&log)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("not a terminal") && e.contains("srxcan stats -"), "{e}");
    assert!(o.stdout.is_empty(), "no escape codes on a pipe");
}

#[test]
fn stats_of_a_pipe_prints_a_running_report_while_the_pipe_is_still_open() {
    // Regression: `candump -L can0 | srxcan stats -` printed nothing until
    // candump ended.
    let d = scratch("monitor-stats");
    let log = gen_log(&d, 2000);
    let body = std::fs::read_to_string(&log).unwrap();
    let lines: Vec<&str> = body.lines().collect();
    let (mut child, mut stdin, rx) = spawn_fed(&["stats", "-", "--every", "0.2"]);
    for l in &lines[..1000] {
        writeln!(stdin, "{l}").unwrap();
    }
    stdin.flush().unwrap();
    // A running report of the first 1000 frames, with the pipe still open
    // (earlier ones may have caught the reader half-way).
    let t0 = Instant::now();
    loop {
        let l = rx
            .recv_timeout(PATIENCE)
            .expect("no running report while the pipe is open");
        if l.starts_with("<stdin> (running): 1000 frames over") {
            break;
        }
        assert!(
            t0.elapsed() < PATIENCE,
            "no running report of 1000 frames: last line {l:?}"
        );
    }
    for l in &lines[1000..] {
        writeln!(stdin, "{l}").unwrap();
    }
    drop(stdin);
    assert!(child.wait().unwrap().success());
    let rest: Vec<String> = rx.iter().collect();
    let finals: Vec<&String> = rest.iter().filter(|l| l.starts_with("<stdin>: ")).collect();
    assert_eq!(finals.len(), 1, "{rest:?}");
    assert!(finals[0].contains(": 2000 frames over"), "{}", finals[0]);
    assert!(rest.last().unwrap().starts_with("bus load: "), "{rest:?}");
}

#[test]
fn stats_json_of_a_pipe_is_one_report_a_line_the_last_one_final() {
    let d = scratch("monitor-statsjson");
    let log = gen_log(&d, 500);
    let mut child = Command::new(BIN)
        .args(["stats", "-", "--json"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(&std::fs::read(&log).unwrap())
        .unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    let reports: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(reports.last().unwrap()["frames"], 500, "{text}");
}
