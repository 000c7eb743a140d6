//! Documents, code and scenarios describe the software and its results, not the work that made
//! them: no text file under README.md, docs/, src/, tests/, scenarios/, tools/, benches/ or
//! examples/ may match `session [0-9]|sessions [0-9]|plan [0-9]|stop [0-9]|issue #?[0-9]|this
//! session` (case-insensitive). Binary files (a NUL byte or invalid UTF-8) are skipped; so is this
//! file, which has to spell the words out.

use std::path::{Path, PathBuf};

const ROOTS: &[&str] = &[
    "README.md",
    "docs",
    "src",
    "tests",
    "scenarios",
    "tools",
    "benches",
    "examples",
];

/// Directories that hold no sources: build output, caches, version control.
const SKIP_DIRS: &[&str] = &["target", ".git", "__pycache__", "node_modules", ".venv"];

/// The byte offset of the first match of the pattern in `line`, already lower-cased.
fn find_process_word(line: &str) -> Option<usize> {
    let b = line.as_bytes();
    let digit_at = |i: usize| b.get(i).is_some_and(u8::is_ascii_digit);
    for (i, _) in line.char_indices() {
        let rest = &line[i..];
        for word in ["session ", "sessions ", "plan ", "stop "] {
            if rest.starts_with(word) && digit_at(i + word.len()) {
                return Some(i);
            }
        }
        if let Some(after) = rest.strip_prefix("issue ") {
            let j = i + "issue ".len() + usize::from(after.starts_with('#'));
            if digit_at(j) {
                return Some(i);
            }
        }
        if rest.starts_with("this session") {
            return Some(i);
        }
    }
    None
}

/// Every `file:line: text` in `text` that matches.
fn offending_lines(name: &str, text: &str) -> Vec<String> {
    text.lines()
        .enumerate()
        .filter(|(_, line)| find_process_word(&line.to_lowercase()).is_some())
        .map(|(n, line)| format!("{name}:{}: {}", n + 1, line.trim()))
        .collect()
}

fn walk(path: &Path, files: &mut Vec<PathBuf>) {
    if path.is_dir() {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if SKIP_DIRS.contains(&name) {
            return;
        }
        let mut entries: Vec<PathBuf> = std::fs::read_dir(path)
            .unwrap_or_else(|e| panic!("cannot list {}: {e}", path.display()))
            .map(|e| e.expect("directory entry").path())
            .collect();
        entries.sort();
        for entry in entries {
            walk(&entry, files);
        }
    } else if path.is_file() {
        files.push(path.to_path_buf());
    }
}

#[test]
fn the_pattern_matches_what_it_should_and_nothing_else() {
    for hit in [
        "as in session 12",
        "sessions 9-11",
        "Plan 4 found",
        "at stop 29",
        "issue #21",
        "Issue 3, test 6",
        "in this session's runs",
    ] {
        assert!(
            find_process_word(&hit.to_lowercase()).is_some(),
            "{hit:?} should match"
        );
    }
    for miss in [
        "a session of training",
        "plan the grid",
        "stop the run",
        "an issue with the file",
        "issue #x",
        "replan 4",
    ] {
        let lower = miss.to_lowercase();
        // "replan 4" contains "plan 4": the pattern has no word boundary, as the regex has none.
        let expected = miss == "replan 4";
        assert_eq!(
            find_process_word(&lower).is_some(),
            expected,
            "{miss:?}: expected match = {expected}"
        );
    }
    assert_eq!(
        offending_lines("f.md", "ok\nsee Session 3 here\n"),
        vec!["f.md:2: see Session 3 here".to_string()]
    );
}

#[test]
fn no_document_or_source_speaks_of_how_it_was_made() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let me = root.join(file!());
    let mut files = Vec::new();
    for r in ROOTS {
        walk(&root.join(r), &mut files);
    }
    assert!(
        files.iter().any(|f| f.ends_with("src/lib.rs")),
        "the walk found no src/lib.rs under {}",
        root.display()
    );
    let mut found = Vec::new();
    for file in files.iter().filter(|f| **f != me) {
        let Ok(bytes) = std::fs::read(file) else {
            continue;
        };
        if bytes.contains(&0) {
            continue;
        }
        let Ok(text) = String::from_utf8(bytes) else {
            continue;
        };
        let name = file
            .strip_prefix(root)
            .unwrap_or(file)
            .display()
            .to_string();
        found.extend(offending_lines(&name, &text));
    }
    assert!(
        found.is_empty(),
        "{} line(s) speak of sessions, plans, stops or issue numbers; state the finding instead:\n{}",
        found.len(),
        found.join("\n")
    );
}
