//! Running a command on a real `vcan0` from a test, through the VM harness.
//!
//! The host kernel (here and in CI) has no CAN, so [`run_on_vcan`] boots a stock
//! Debian kernel in qemu with `tests/vm/run-in-vm.sh`: the guest loads the CAN
//! modules, creates `vcan0`, chroots into the host's root (read-only; `/tmp` is the
//! guest's own tmpfs) and runs the command in the same working directory, with the
//! host's binaries (the workspace's, can-utils, python3). Output and exit status
//! come back as a [`VcanOutput`]; a guest that never reports is a [`VmError`], never
//! a hang.
//!
//! Tests that use this are `#[ignore = "needs the VM harness: bash tests/vm/run-tests.sh"]`:
//! `tests/vm/run-tests.sh` sets the harness up (`tests/vm/setup.sh`) and runs them
//! with `--ignored`.
//!
//! ```no_run
//! use std::time::Duration;
//! use srx_tests::vm::{run_on_vcan, run_on_vcan_with, VmOptions};
//!
//! let out = run_on_vcan(&["ip", "link", "show", "vcan0"], Duration::from_secs(120))?;
//! assert!(out.success(), "{}", out.stderr);
//!
//! // A writable dir for recordings, reachable at the same path inside.
//! let rec = std::path::PathBuf::from("/some/target/dir");
//! let opts = VmOptions::new(Duration::from_secs(120)).out_dir(&rec).env("RUST_LOG", "debug");
//! let out = run_on_vcan_with(&["sh", "-c", "candump -L -n 1 vcan0 > /some/target/dir/log"], &opts)?;
//! # Ok::<(), srx_tests::vm::VmError>(())
//! ```

use std::ffi::OsString;
use std::fs;
use std::io::{self, Read};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::thread;
use std::time::{Duration, Instant};

/// Exit status of `run-in-vm.sh` when the VM did not finish in time.
pub const EXIT_TIMEOUT: i32 = 124;
/// Exit status of `run-in-vm.sh` when the harness itself failed.
pub const EXIT_HARNESS: i32 = 125;
/// The skip reason that tests needing the VM carry in `#[ignore = ...]`.
pub const IGNORE_REASON: &str = "needs the VM harness: bash tests/vm/run-tests.sh";

/// How long past the harness's own timeout this side waits before killing the script.
const GRACE: Duration = Duration::from_secs(30);

/// What went wrong running a command through the VM harness (the command's own
/// failure is not an error: it is a non-zero [`VcanOutput::status`]).
#[derive(Debug, thiserror::Error)]
pub enum VmError {
    /// The harness is not installed or its cache is missing.
    #[error("the VM harness is not set up: {0} (run: bash tests/vm/setup.sh)")]
    NotSetUp(String),
    /// The harness script could not be started.
    #[error("cannot start {script}: {source}")]
    Spawn {
        /// The script.
        script: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// Reading or preparing the run's files failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or dir.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// The VM (boot plus command) did not finish within the timeout.
    #[error("the VM did not finish within {} s; stdout so far: {stdout:?}; stderr so far: {stderr:?}; guest console tail:\n{console_tail}", .timeout.as_secs())]
    Timeout {
        /// The timeout that expired.
        timeout: Duration,
        /// The command's stdout up to then.
        stdout: String,
        /// The command's stderr up to then.
        stderr: String,
        /// The last lines of the guest's console.
        console_tail: String,
    },
    /// The harness failed (a module, a mount or vcan0 in the guest, qemu itself, or a
    /// guest that stopped without reporting the command's status).
    #[error("the VM harness failed: {message}; guest console tail:\n{console_tail}")]
    Harness {
        /// What the harness said.
        message: String,
        /// The last lines of the guest's console.
        console_tail: String,
    },
}

/// Where the command ran.
impl VmError {
    /// The error for `bash` failing to start `script`, for `map_err`.
    fn spawn(script: &Path) -> impl FnOnce(io::Error) -> VmError + '_ {
        move |source| VmError::Spawn {
            script: script.to_owned(),
            source,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunMode {
    /// Inside the qemu guest.
    Vm,
    /// Directly on this host's `vcan0` ([`VmOptions::direct_if_possible`] and the host has vcan).
    Direct,
}

/// What a command run on `vcan0` left behind.
#[derive(Debug, Clone)]
pub struct VcanOutput {
    /// The command's exit status (128 + signal if a signal ended it).
    pub status: i32,
    /// Its stdout.
    pub stdout: String,
    /// Its stderr.
    pub stderr: String,
    /// The guest's console (kernel and harness messages); empty in [`RunMode::Direct`].
    pub console: String,
    /// Where it ran.
    pub mode: RunMode,
    /// Wall time of the whole run, boot and poweroff included.
    pub wall: Duration,
}

impl VcanOutput {
    /// Whether the command exited with status 0.
    pub fn success(&self) -> bool {
        self.status == 0
    }

    /// The lines of stdout.
    pub fn stdout_lines(&self) -> impl Iterator<Item = &str> {
        self.stdout.lines()
    }
}

/// Options of one run (see `tests/vm/run-in-vm.sh --help`).
#[derive(Debug, Clone)]
pub struct VmOptions {
    /// Whole run, boot included.
    pub timeout: Duration,
    /// Guest memory in MiB.
    pub mem_mib: u32,
    /// Guest CPUs.
    pub cpus: u32,
    /// Writable host dirs, mounted at the same paths inside (created if missing).
    pub out_dirs: Vec<PathBuf>,
    /// Host dirs under /tmp to keep visible inside despite the guest's tmpfs on /tmp.
    pub share_dirs: Vec<PathBuf>,
    /// Extra environment of the command (besides what the script passes: PATH, HOME,
    /// RUST_*, CARGO_*, SRX_* ...).
    pub env: Vec<(String, String)>,
    /// Working dir of the command (default: the workspace root).
    pub cwd: Option<PathBuf>,
    /// Run directly on this host's vcan0 when the host can create vcan devices.
    pub direct_if_possible: bool,
}

impl VmOptions {
    /// Defaults: 1024 MiB, 2 CPUs, no out dirs, the workspace root (the working dir)
    /// and the target dir shared, direct mode where the host has vcan.
    pub fn new(timeout: Duration) -> Self {
        VmOptions {
            timeout,
            mem_mib: 1024,
            cpus: 2,
            out_dirs: Vec::new(),
            share_dirs: default_shares(),
            env: Vec::new(),
            cwd: None,
            direct_if_possible: true,
        }
    }

    /// Adds a writable dir.
    pub fn out_dir(mut self, dir: impl AsRef<Path>) -> Self {
        self.out_dirs.push(dir.as_ref().to_path_buf());
        self
    }

    /// Adds an environment variable of the command.
    pub fn env(mut self, name: &str, value: &str) -> Self {
        self.env.push((name.to_owned(), value.to_owned()));
        self
    }

    /// Sets the working dir.
    pub fn cwd(mut self, dir: impl AsRef<Path>) -> Self {
        self.cwd = Some(dir.as_ref().to_path_buf());
        self
    }

    /// Always boot the VM, even where the host has vcan.
    pub fn always_vm(mut self) -> Self {
        self.direct_if_possible = false;
        self
    }
}

/// The workspace root and the cargo target dir of the running test (from its
/// executable, `<target>/<profile>/deps/<test>`): kept visible if they are under /tmp.
fn default_shares() -> Vec<PathBuf> {
    let mut dirs = vec![workspace_root()];
    if let Some(target) = std::env::current_exe()
        .ok()
        .and_then(|exe| exe.ancestors().nth(3).map(Path::to_path_buf))
    {
        if target.is_dir() && !dirs.contains(&target) {
            dirs.push(target);
        }
    }
    dirs
}

/// The workspace root (the parent of the `srx-tests` crate).
pub fn workspace_root() -> PathBuf {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest.parent().unwrap_or(manifest).to_path_buf()
}

/// The dir holding the workspace binaries a VM test runs: `SRX_BIN_DIR`
/// (run-tests.sh sets it to the release dir; relative to the workspace root),
/// else this test binary's profile dir. Panics, saying how to build them, when
/// one of `bins` is missing there; `packages` are the cargo packages that build them.
pub fn bin_dir(bins: &[&str], packages: &[&str]) -> PathBuf {
    let dir = match std::env::var_os("SRX_BIN_DIR") {
        Some(d) => {
            let d = PathBuf::from(d);
            if d.is_absolute() { d } else { workspace_root().join(d) }
        }
        None => std::env::current_exe()
            .ok()
            .and_then(|exe| exe.ancestors().nth(2).map(Path::to_path_buf))
            .unwrap_or_else(|| workspace_root().join("target/debug")),
    };
    let build: String = packages.iter().map(|p| format!(" -p {p}")).collect();
    for b in bins {
        assert!(
            dir.join(b).is_file(),
            "{} is missing: build it (cargo build --release{build}, then SRX_BIN_DIR=target/release), \
             or run bash tests/vm/run-tests.sh",
            dir.join(b).display()
        );
    }
    dir
}

/// `tests/vm/run-in-vm.sh`.
pub fn harness_script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("vm").join("run-in-vm.sh")
}

/// Checks, without installing anything, that the harness is set up
/// (`tests/vm/setup.sh --check`).
pub fn check_ready() -> Result<(), VmError> {
    let setup = Path::new(env!("CARGO_MANIFEST_DIR")).join("vm").join("setup.sh");
    let out = Command::new("bash")
        .arg(&setup)
        .arg("--check")
        .stdin(Stdio::null())
        .output()
        .map_err(VmError::spawn(&setup))?;
    if out.status.success() {
        Ok(())
    } else {
        let msg = String::from_utf8_lossy(&out.stderr).trim().to_owned();
        Err(VmError::NotSetUp(if msg.is_empty() {
            format!("{} --check failed", setup.display())
        } else {
            msg
        }))
    }
}

/// Runs `cmd` on a real `vcan0` (in the VM, or directly where the host has vcan)
/// with default [`VmOptions`].
pub fn run_on_vcan(cmd: &[&str], timeout: Duration) -> Result<VcanOutput, VmError> {
    run_on_vcan_with(cmd, &VmOptions::new(timeout))
}

/// Runs `cmd` on a real `vcan0` with the given options.
pub fn run_on_vcan_with(cmd: &[&str], opts: &VmOptions) -> Result<VcanOutput, VmError> {
    if cmd.is_empty() {
        return Err(VmError::Harness {
            message: "no command given".into(),
            console_tail: String::new(),
        });
    }
    let script = harness_script();
    if !script.is_file() {
        return Err(VmError::NotSetUp(format!("{} is missing", script.display())));
    }
    let results = ResultsDir::create()?;
    let secs = opts.timeout.as_secs().max(1);

    let mut args: Vec<OsString> = vec![script.clone().into()];
    args.extend(["--quiet".into(), "--timeout".into(), secs.to_string().into()]);
    args.extend(["--mem".into(), opts.mem_mib.to_string().into()]);
    args.extend(["--cpus".into(), opts.cpus.to_string().into()]);
    args.extend(["--results".into(), results.path().as_os_str().to_owned()]);
    for d in &opts.out_dirs {
        args.extend(["--out".into(), d.clone().into_os_string()]);
    }
    for d in &opts.share_dirs {
        args.extend(["--share".into(), d.clone().into_os_string()]);
    }
    for (k, v) in &opts.env {
        args.extend(["--env".into(), format!("{k}={v}").into()]);
    }
    if opts.direct_if_possible {
        args.push("--direct-if-possible".into());
    }
    args.push("--".into());
    args.extend(cmd.iter().map(OsString::from));

    let started = Instant::now();
    let mut child = Command::new("bash")
        .args(&args)
        .current_dir(opts.cwd.clone().unwrap_or_else(workspace_root))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(VmError::spawn(&script))?;
    // The script prints only its own messages here (--quiet); drain them on a thread
    // so a chatty failure cannot block it on a full pipe.
    let stderr_reader = child.stderr.take().map(|mut pipe| {
        thread::spawn(move || {
            let mut buf = Vec::new();
            let _ = pipe.read_to_end(&mut buf);
            String::from_utf8_lossy(&buf).into_owned()
        })
    });
    let deadline = opts.timeout + GRACE;
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break Some(status),
            Ok(None) if started.elapsed() > deadline => {
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            Ok(None) => thread::sleep(Duration::from_millis(100)),
            Err(source) => {
                return Err(VmError::Io {
                    path: script.clone(),
                    source,
                });
            }
        }
    };
    let wall = started.elapsed();
    let script_stderr = stderr_reader.and_then(|h| h.join().ok()).unwrap_or_default();
    results.collect(status, &script_stderr, opts.timeout, wall)
}

/// A per-run dir for the script's `--results`, removed afterwards unless
/// `SRX_VM_KEEP_RESULTS` is set.
struct ResultsDir {
    dir: tempfile::TempDir,
}

impl ResultsDir {
    fn create() -> Result<Self, VmError> {
        use std::os::unix::fs::PermissionsExt;
        let keep = std::env::var_os("SRX_VM_KEEP_RESULTS").is_some();
        // 0755 as a plain create_dir would make it (tempfile's default is
        // 0700): the guest writes into it through the VM's file share.
        let dir = tempfile::Builder::new()
            .prefix("srx-vm-")
            .permissions(fs::Permissions::from_mode(0o755))
            .disable_cleanup(keep)
            .tempdir()
            .map_err(|source| VmError::Io {
                path: std::env::temp_dir(),
                source,
            })?;
        Ok(ResultsDir { dir })
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }

    fn read(&self, name: &str) -> Result<Option<String>, VmError> {
        let p = self.path().join(name);
        match fs::read(&p) {
            Ok(bytes) => Ok(Some(String::from_utf8_lossy(&bytes).into_owned())),
            Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(None),
            Err(source) => Err(VmError::Io { path: p, source }),
        }
    }

    fn collect(
        &self,
        script_status: Option<ExitStatus>,
        script_stderr: &str,
        timeout: Duration,
        wall: Duration,
    ) -> Result<VcanOutput, VmError> {
        let stdout = self.read("stdout")?.unwrap_or_default();
        let stderr = self.read("stderr")?.unwrap_or_default();
        let console = self.read("console.log")?.unwrap_or_default();
        let harness_error = self
            .read("harness_error")?
            .map(|s| s.trim().to_owned())
            .filter(|s| !s.is_empty());
        let reported = self.read("status")?.and_then(|s| s.trim().parse::<i32>().ok());
        let mode = if self.read("timing")?.is_some_and(|t| t.contains("mode=direct")) {
            RunMode::Direct
        } else {
            RunMode::Vm
        };
        let console_tail = tail(&console, 25);
        if let (Some(status), None) = (reported, &harness_error) {
            return Ok(VcanOutput {
                status,
                stdout,
                stderr,
                console,
                mode,
                wall,
            });
        }
        match script_status.and_then(|s| s.code()) {
            // None: killed here after the grace period, or by a signal
            None | Some(EXIT_TIMEOUT) => Err(VmError::Timeout {
                timeout,
                stdout,
                stderr,
                console_tail,
            }),
            Some(code) => {
                let message = harness_error.unwrap_or_else(|| {
                    format!(
                        "run-in-vm.sh exited with {code} and no report; it said: {}",
                        script_stderr.trim()
                    )
                });
                if message.contains("not set up") {
                    Err(VmError::NotSetUp(message))
                } else {
                    Err(VmError::Harness { message, console_tail })
                }
            }
        }
    }
}

/// The last `n` lines of `text`.
fn tail(text: &str, n: usize) -> String {
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tail_keeps_the_last_lines() {
        assert_eq!(tail("a\nb\nc\n", 2), "b\nc");
        assert_eq!(tail("a", 5), "a");
        assert_eq!(tail("", 3), "");
    }

    #[test]
    fn harness_script_lives_beside_the_crate() {
        assert!(harness_script().ends_with("tests/vm/run-in-vm.sh"));
        assert!(harness_script().is_file());
    }
}
