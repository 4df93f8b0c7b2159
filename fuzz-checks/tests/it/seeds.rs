//! Every fuzz target's checks over its committed seeds (fuzz/seeds/TARGET/,
//! including the crash inputs kept there as regression seeds) and over
//! `MUTATIONS_PER_SEED` deterministic mutations of each: single-byte
//! changes, truncations and byte insertions from a fixed-seed xorshift
//! generator. This is what CI runs of the fuzz targets; the coverage-guided
//! engine is scripts/fuzz.sh.
//!
//! A failing input is written to this test's temporary directory and named
//! in the failure, with the command that replays it through the libFuzzer
//! target.

use std::fs;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

/// Mutations of each seed per run: enough to leave every seed's happy path
/// in every target, few enough for a debug `cargo test` in seconds.
const MUTATIONS_PER_SEED: u64 = 200;

/// xorshift64 (Marsaglia, "Xorshift RNGs", J. Stat. Softw. 8(14), 2003: the
/// 13, 7, 17 triple): deterministic, so a failure reproduces run after run.
struct XorShift(u64);

impl XorShift {
    fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.0 = x;
        x
    }

    /// A value in `0..n` (`n > 0`).
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// One mutation of `seed`: a byte changed to a random value, the input cut
/// at a random length, or a random byte inserted at a random place.
fn mutate(seed: &[u8], rng: &mut XorShift) -> Vec<u8> {
    let mut out = seed.to_vec();
    match rng.next() % 3 {
        0 if !out.is_empty() => {
            let i = rng.below(out.len());
            out[i] = rng.next() as u8;
        }
        1 if !out.is_empty() => {
            out.truncate(rng.below(out.len()));
        }
        _ => {
            let i = rng.below(out.len() + 1);
            out.insert(i, rng.next() as u8);
        }
    }
    out
}

fn seeds_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/seeds")
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    out.sort();
    out
}

/// Runs `check` on `input`; on a panic, writes the input to a file and
/// returns a line naming the target, the origin and that file.
fn run(target: &str, check: fn(&[u8]), input: &[u8], origin: &str) -> Option<String> {
    if catch_unwind(AssertUnwindSafe(|| check(input))).is_ok() {
        return None;
    }
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz-seeds-failures");
    fs::create_dir_all(&dir).unwrap();
    let file = dir.join(format!("{target}-{}", origin.replace(['/', ' ', '#'], "_")));
    fs::write(&file, input).unwrap();
    Some(format!(
        "{target}: {origin} fails; input in {}; replay: bash scripts/fuzz.sh repro {target} {}",
        file.display(),
        file.display()
    ))
}

#[test]
fn every_target_has_seeds_and_every_seed_directory_a_target() {
    let names: Vec<&str> = srx_fuzz_checks::TARGETS.iter().map(|(n, _)| *n).collect();
    for dir in fs::read_dir(seeds_dir()).unwrap() {
        let dir = dir.unwrap().file_name().into_string().unwrap();
        assert!(names.contains(&dir.as_str()), "fuzz/seeds/{dir} belongs to no target");
    }
    for name in names {
        let dir = seeds_dir().join(name);
        assert!(dir.is_dir(), "target {name} has no fuzz/seeds/{name}/");
        assert!(
            !files(&dir).is_empty(),
            "target {name} has no seed in fuzz/seeds/{name}/"
        );
    }
}

#[test]
fn every_target_passes_its_seeds_and_their_mutations() {
    let mut failures = Vec::new();
    let mut runs = 0u64;
    for (target, check) in srx_fuzz_checks::TARGETS {
        for (k, seed_file) in files(&seeds_dir().join(target)).iter().enumerate() {
            let seed = fs::read(seed_file).unwrap();
            let name = seed_file.file_name().unwrap().to_string_lossy().into_owned();
            failures.extend(run(target, *check, &seed, &format!("seed {name}")));
            // A generator per seed, so that adding a seed changes no other
            // seed's mutations.
            let mut rng = XorShift(0x9e37_79b9_7f4a_7c15 ^ (k as u64 + 1).wrapping_mul(0x2545_f491_4f6c_dd1d));
            for m in 0..MUTATIONS_PER_SEED {
                let input = mutate(&seed, &mut rng);
                failures.extend(run(target, *check, &input, &format!("seed {name} mutation #{m}")));
            }
            runs += 1 + MUTATIONS_PER_SEED;
        }
    }
    eprintln!(
        "fuzz checks: {runs} inputs through {} targets",
        srx_fuzz_checks::TARGETS.len()
    );
    assert!(
        failures.is_empty(),
        "{} failing inputs:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn mutations_differ_from_their_seed_and_repeat_run_after_run() {
    let seed = b"(0.000001) can0 123#DEADBEEF\n";
    let (mut a, mut b) = (XorShift(7), XorShift(7));
    let first: Vec<Vec<u8>> = (0..50).map(|_| mutate(seed, &mut a)).collect();
    let again: Vec<Vec<u8>> = (0..50).map(|_| mutate(seed, &mut b)).collect();
    assert_eq!(first, again, "the same generator seed gives other mutations");
    let changed = first.iter().filter(|m| m.as_slice() != seed).count();
    assert!(changed >= 45, "only {changed} of 50 mutations change the seed");
    assert!(first.iter().any(|m| m.len() < seed.len()), "no truncation");
    assert!(first.iter().any(|m| m.len() > seed.len()), "no insertion");
}
