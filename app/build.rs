//! Stamps the build with its git commit (`SRX_COMMIT`), which every row of a
//! sweep's table carries (src/sweep/table.rs): a study whose shards ran on a
//! cluster says which code ran each run. `SRX_COMMIT` set at build time wins
//! (a build from a tarball); outside a git checkout the stamp is "unknown".
//! It is the commit HEAD was at when the crate was built: uncommitted
//! changes are not marked (the script does not rerun on every edit).

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    println!("cargo:rerun-if-env-changed=SRX_COMMIT");
    // A new commit moves HEAD or the branch it points to.
    if let Some(p) = git(&["rev-parse", "--git-path", "HEAD"]) {
        println!("cargo:rerun-if-changed={p}");
    }
    if let Some(head) = git(&["symbolic-ref", "-q", "HEAD"])
        && let Some(p) = git(&["rev-parse", "--git-path", &head])
    {
        println!("cargo:rerun-if-changed={p}");
    }
    let commit = std::env::var("SRX_COMMIT")
        .ok()
        .filter(|c| !c.is_empty())
        .or_else(|| git(&["rev-parse", "HEAD"]))
        .unwrap_or_else(|| "unknown".to_string());
    println!("cargo:rustc-env=SRX_COMMIT={commit}");
}
