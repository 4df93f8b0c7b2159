//! Every relative link and every repository path named in `README.md` and in
//! `docs/**/*.md` exists, so a reader who follows one lands on a file.
//!
//! What counts as named:
//! - the target of a markdown link `[text](target)` that is not a URL or an
//!   anchor, resolved from the folder of the page it is on;
//! - a word in backticks (an inline code span, or a line of a fenced code
//!   block) that looks like a repository path: it has a `/`, starts with a
//!   top-level entry of the repository (`controller/src/law/region.rs`,
//!   `bash scripts/soak.sh`), and holds no placeholder (`fuzz/seeds/TARGET`,
//!   `run-*.log`), resolved from the repository's root.
//!
//! Paths under a folder the repository ignores (`.gitignore`: `target/`,
//! `fuzz/corpus`, `tests/vm/cache`) are made by running things, not shipped,
//! and are not checked. The failure lists every missing path with the page
//! and line that names it.

use std::collections::BTreeSet;
use std::fs;
use std::path::{Component, Path, PathBuf};

/// Where a path is named and how.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Named {
    /// The page, relative to the repository root (`docs/logs.md`).
    page: String,
    /// 1-based line of the page.
    line: usize,
    /// The path as the page writes it.
    written: String,
    /// The path relative to the repository root, `.` and `..` resolved.
    resolved: String,
    /// A link (`[x](y)`) or a path in backticks.
    kind: Kind,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Link,
    Backticks,
}

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `README.md` and every `.md` file under `docs/`, relative to the root, sorted.
fn pages(root: &Path) -> Vec<String> {
    let mut found = vec!["README.md".to_string()];
    let mut folders = vec![PathBuf::from("docs")];
    while let Some(folder) = folders.pop() {
        let entries =
            fs::read_dir(root.join(&folder)).unwrap_or_else(|e| panic!("cannot list {}: {e}", folder.display()));
        for entry in entries {
            let entry = entry.unwrap_or_else(|e| panic!("cannot list {}: {e}", folder.display()));
            let relative = folder.join(entry.file_name());
            let kind = entry
                .file_type()
                .unwrap_or_else(|e| panic!("cannot stat {}: {e}", relative.display()));
            if kind.is_dir() {
                folders.push(relative);
            } else if relative.extension().is_some_and(|ext| ext == "md") {
                found.push(relative.to_string_lossy().into_owned());
            }
        }
    }
    found.sort();
    found
}

/// Top-level entries of the repository that are shipped (not ignored).
fn top_level_names(root: &Path) -> BTreeSet<String> {
    fs::read_dir(root)
        .unwrap_or_else(|e| panic!("cannot list the repository root: {e}"))
        .filter_map(|entry| entry.ok())
        .map(|entry| entry.file_name().to_string_lossy().into_owned())
        .filter(|name| !name.starts_with('.') && !is_ignored(root, name))
        .collect()
}

/// Whether a literal entry of a `.gitignore` on the path's way from the root
/// ignores it: enough for this repository's (`/target`, `/corpus`,
/// `/tests/vm/cache`); glob rules (`*.swp`) are not read.
fn is_ignored(root: &Path, relative: &str) -> bool {
    let parts: Vec<&str> = relative.split('/').filter(|p| !p.is_empty()).collect();
    for depth in 0..parts.len() {
        let folder: PathBuf = parts[..depth].iter().collect();
        let Ok(rules) = fs::read_to_string(root.join(&folder).join(".gitignore")) else {
            continue;
        };
        let below = parts[depth..].join("/");
        for rule in rules.lines().map(str::trim) {
            if rule.is_empty() || rule.starts_with('#') || rule.starts_with('!') {
                continue;
            }
            let rule = rule.trim_start_matches('/').trim_end_matches('/');
            if rule.contains(['*', '?', '[']) {
                continue;
            }
            if below == rule || below.starts_with(&format!("{rule}/")) {
                return true;
            }
        }
    }
    false
}

/// `a/./b/../c` -> `a/c`; `None` when it climbs out of the repository.
fn normalize(path: &Path) -> Option<String> {
    let mut parts: Vec<String> = Vec::new();
    for component in path.components() {
        match component {
            Component::CurDir => {}
            Component::ParentDir => {
                parts.pop()?;
            }
            Component::Normal(part) => parts.push(part.to_string_lossy().into_owned()),
            Component::RootDir | Component::Prefix(_) => return None,
        }
    }
    let mut joined = parts.join("/");
    if path.to_string_lossy().ends_with('/') {
        joined.push('/');
    }
    Some(joined)
}

/// A word from backticks as a repository path, if it looks like one.
fn as_repo_path(word: &str, top_level: &BTreeSet<String>) -> Option<String> {
    let word = word.trim_start_matches(['(', '[', '"', '\'', '<']);
    let word = word.trim_end_matches([')', ']', '"', '\'', ',', ';', ':', '.', '>']);
    // `NAME=path` (an environment variable, `--opt=path`): the path is the value.
    let word = word.rsplit('=').next().unwrap_or(word);
    if word.contains("://") || !word.contains('/') || word.starts_with(['/', '.', '~', '-']) {
        return None;
    }
    if word.contains(['*', '?', '<', '>', '{', '}', '$', '|', '\\', '…']) || word.contains("...") {
        return None;
    }
    let components: Vec<&str> = word.split('/').filter(|c| !c.is_empty()).collect();
    let first = components.first()?;
    if !top_level.contains(*first) {
        return None;
    }
    // `TARGET`, `fuzz_targets/TARGET.rs`, `D`: an upper-case word stands for a name.
    let placeholder = |c: &&str| {
        let stem = c.split('.').next().unwrap_or(c);
        stem.chars().any(|ch| ch.is_ascii_uppercase())
            && stem
                .chars()
                .all(|ch| ch.is_ascii_uppercase() || ch.is_ascii_digit() || ch == '_')
            && !["README", "LICENSE", "CHANGELOG"].contains(&stem)
    };
    if components.iter().any(placeholder) {
        return None;
    }
    Some(word.to_string())
}

/// The target of a markdown link as a path relative to the root, or `None`
/// for a URL, an anchor of the same page or a target outside the repository.
fn link_target(page: &str, target: &str) -> Option<String> {
    let target = target.trim().trim_start_matches('<');
    // `[x](path "title")`: the path is the first word.
    let target = target.split_whitespace().next()?.trim_end_matches('>');
    if target.is_empty() || target.starts_with('#') || target.contains(':') {
        return None;
    }
    let target = target.split(['#', '?']).next()?;
    let folder = Path::new(page).parent().unwrap_or(Path::new(""));
    normalize(&folder.join(target))
}

/// Everything `text` (the page `page`) names: links and paths in backticks.
fn named_in(page: &str, text: &str, top_level: &BTreeSet<String>) -> Vec<Named> {
    let mut named = Vec::new();
    let push_word = |line: usize, word: &str, named: &mut Vec<Named>| {
        if let Some(path) = as_repo_path(word, top_level) {
            let resolved = normalize(Path::new(&path)).unwrap_or_else(|| path.clone());
            named.push(Named {
                page: page.to_string(),
                line,
                written: path,
                resolved,
                kind: Kind::Backticks,
            });
        }
    };
    let mut in_fence = false;
    // An inline code span may run over a line break: (its first line, its text).
    let mut span: Option<(usize, String)> = None;
    for (index, line) in text.lines().enumerate() {
        let number = index + 1;
        let trimmed = line.trim_start();
        if trimmed.starts_with("```") || trimmed.starts_with("~~~") {
            in_fence = !in_fence;
            span = None;
            continue;
        }
        if in_fence {
            for word in line.split_whitespace() {
                push_word(number, word, &mut named);
            }
            continue;
        }
        if trimmed.is_empty() {
            // A code span never crosses a paragraph.
            span = None;
            continue;
        }
        let chars: Vec<char> = line.chars().collect();
        let mut i = 0;
        while i < chars.len() {
            let c = chars[i];
            if c == '`' {
                match span.take() {
                    Some((start, body)) => {
                        for word in body.split_whitespace() {
                            push_word(start, word, &mut named);
                        }
                    }
                    None => span = Some((number, String::new())),
                }
            } else if let Some((_, body)) = span.as_mut() {
                body.push(c);
            } else if c == ']' && chars.get(i + 1) == Some(&'(') {
                let rest: String = chars[i + 2..].iter().collect();
                if let Some(end) = rest.find(')') {
                    let written = &rest[..end];
                    if let Some(resolved) = link_target(page, written) {
                        named.push(Named {
                            page: page.to_string(),
                            line: number,
                            written: written.to_string(),
                            resolved,
                            kind: Kind::Link,
                        });
                    }
                    i += 2 + rest[..end].chars().count();
                }
            }
            i += 1;
        }
        if let Some((_, body)) = span.as_mut() {
            body.push(' ');
        }
    }
    named
}

/// Whether a named path is missing: it does not exist and is not a path the
/// repository ignores.
fn missing(root: &Path, named: &Named) -> bool {
    let path = &named.resolved;
    if root.join(path).exists() {
        return false;
    }
    !is_ignored(root, path)
}

#[test]
fn every_link_and_path_in_the_readme_and_docs_exists() {
    let root = repo_root();
    let top_level = top_level_names(&root);
    let pages = pages(&root);
    assert!(
        pages.iter().any(|p| p == "docs/ecu-contract.md") && pages.iter().any(|p| p.starts_with("docs/dev/")),
        "the walk of docs/ found only {pages:?}"
    );
    let mut checked = 0;
    let mut report = Vec::new();
    for page in &pages {
        let text = fs::read_to_string(root.join(page)).unwrap_or_else(|e| panic!("cannot read {page}: {e}"));
        for named in named_in(page, &text, &top_level) {
            checked += 1;
            if missing(&root, &named) {
                let how = match named.kind {
                    Kind::Link => "link",
                    Kind::Backticks => "path in backticks",
                };
                report.push(format!(
                    "  {}:{}: {how} `{}` (-> {})",
                    named.page, named.line, named.written, named.resolved
                ));
            }
        }
    }
    assert!(
        checked > 100,
        "only {checked} links and paths found in {pages:?}: is the parser broken?"
    );
    assert!(
        report.is_empty(),
        "{} of the {checked} links and paths named in README.md and docs/ do not exist:\n{}",
        report.len(),
        report.join("\n")
    );
}

#[test]
fn a_missing_path_is_reported_with_its_page_and_line_and_placeholders_are_not() {
    let root = repo_root();
    let top_level = top_level_names(&root);
    let text = "# A page\n\
        See [the contract](ecu-contract.md) and [gone](gone.md), [web](https://example.org/x),\n\
        [here](#a-page). The law is in `controller/src/law/region.rs`; the\n\
        seeds are in `fuzz/seeds/TARGET` (`fuzz/fuzz_targets/TARGET.rs`), a run in `out/setpoint/bus.log`, a\n\
        long span `bash scripts/no-such-script.sh\n\
        --flag` and `controller/src/nothing.rs`.\n\
        \n\
        ```sh\n\
        SRX_FEED_CORPUS=fuzz/corpus cargo test   # a corpus is never committed\n\
        bash scripts/soak.sh && cat experiments/missing.toml\n\
        ```\n";
    let named = named_in("docs/page.md", text, &top_level);
    let written: Vec<(&str, usize)> = named.iter().map(|n| (n.written.as_str(), n.line)).collect();
    assert_eq!(
        written,
        [
            ("ecu-contract.md", 2),
            ("gone.md", 2),
            ("controller/src/law/region.rs", 3),
            ("scripts/no-such-script.sh", 5),
            ("controller/src/nothing.rs", 6),
            ("fuzz/corpus", 9),
            ("scripts/soak.sh", 10),
            ("experiments/missing.toml", 10),
        ]
    );
    assert_eq!(named[0].resolved, "docs/ecu-contract.md");
    let missing: Vec<&str> = named
        .iter()
        .filter(|n| missing(&root, n))
        .map(|n| n.resolved.as_str())
        .collect();
    assert_eq!(
        missing,
        [
            "docs/gone.md",
            "scripts/no-such-script.sh",
            "controller/src/nothing.rs",
            "experiments/missing.toml"
        ]
    );
}

#[test]
fn a_link_that_climbs_out_of_the_repository_or_to_a_new_crate_is_not_reported() {
    let root = repo_root();
    let top_level = top_level_names(&root);
    let text = "[up](../tests/vm/README.md) [new](../protocol/src/lib.rs) `log/src/lib.rs`\n";
    let named = named_in("docs/page.md", text, &top_level);
    let resolved: Vec<&str> = named.iter().map(|n| n.resolved.as_str()).collect();
    assert_eq!(
        resolved,
        ["tests/vm/README.md", "protocol/src/lib.rs", "log/src/lib.rs"]
    );
    assert!(named.iter().all(|n| !missing(&root, n)), "{named:?}");
    assert_eq!(link_target("README.md", "../outside.md"), None);
}
