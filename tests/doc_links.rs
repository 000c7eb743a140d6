//! The documentation's links: every relative link and image in README.md and docs/**/*.md
//! names a file or folder of the repository, and every figure under docs/ is shown or linked
//! by some page (a figure no page names is one no reader finds).

use std::collections::BTreeSet;
use std::path::{Component, Path, PathBuf};

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            walk(&p, out);
        } else {
            out.push(p);
        }
    }
}

/// The pages: README.md and every Markdown file under docs/.
fn pages() -> Vec<PathBuf> {
    let mut files = Vec::new();
    walk(&repo().join("docs"), &mut files);
    let mut pages: Vec<PathBuf> = files
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    pages.push(repo().join("README.md"));
    pages.sort();
    pages
}

/// Text outside fenced code blocks and inline code spans, where a link is a link.
fn prose(text: &str) -> String {
    let mut out = String::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            out.push('\n');
            continue;
        }
        if fenced {
            out.push('\n');
            continue;
        }
        let mut in_code = false;
        for c in line.chars() {
            if c == '`' {
                in_code = !in_code;
            } else if !in_code {
                out.push(c);
            }
        }
        out.push('\n');
    }
    out
}

/// Every link target of a page: `[text](target)`, `![alt](target)`, `[name]: target` and
/// `<img src="target">`, with its title dropped.
fn targets(text: &str) -> Vec<String> {
    let text = prose(text);
    let mut out = Vec::new();
    for (i, _) in text.match_indices("](") {
        let rest = &text[i + 2..];
        // `(` inside the target (a file named `a (b).png`) is not used by these pages.
        if let Some(end) = rest.find(')') {
            out.push(rest[..end].to_string());
        }
    }
    for line in text.lines() {
        let l = line.trim_start();
        if l.starts_with('[') {
            if let Some(at) = l.find("]: ") {
                out.push(l[at + 3..].to_string());
            }
        }
    }
    for (i, _) in text.match_indices("src=\"") {
        let rest = &text[i + 5..];
        if let Some(end) = rest.find('"') {
            out.push(rest[..end].to_string());
        }
    }
    out.into_iter()
        .map(|t| {
            let t = t.trim();
            let t = t.split_once(" \"").map_or(t, |(a, _)| a);
            t.trim_start_matches('<').trim_end_matches('>').to_string()
        })
        .filter(|t| !t.is_empty())
        .collect()
}

/// A relative target's path (None for a web address, a mail address or an anchor on the page).
fn relative(target: &str) -> Option<&str> {
    if target.contains("://") || target.starts_with("mailto:") || target.starts_with('#') {
        return None;
    }
    let path = target.split('#').next().unwrap();
    let path = path.split('?').next().unwrap();
    (!path.is_empty()).then_some(path)
}

/// `a/b/../c` as `a/c`, so that two spellings of one file compare equal.
fn normal(p: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            c => out.push(c),
        }
    }
    out
}

fn percent_decoded(s: &str) -> String {
    let mut out = Vec::new();
    let b = s.as_bytes();
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() && b[i + 1..i + 3].iter().all(u8::is_ascii_hexdigit) {
            let hex = std::str::from_utf8(&b[i + 1..i + 3]).expect("ASCII");
            out.push(u8::from_str_radix(hex, 16).expect("two hex digits"));
            i += 3;
            continue;
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8(out).unwrap_or_else(|_| s.to_string())
}

#[test]
fn every_relative_link_resolves() {
    let mut broken = Vec::new();
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        let dir = page.parent().unwrap();
        for t in targets(&text) {
            let Some(rel) = relative(&t) else { continue };
            let p = normal(&dir.join(percent_decoded(rel)));
            if !p.exists() || !p.starts_with(repo()) {
                broken.push(format!(
                    "{}: ({t})",
                    page.strip_prefix(repo()).unwrap().display()
                ));
            }
        }
    }
    assert!(
        broken.is_empty(),
        "{} links name no file of the repository:\n{}",
        broken.len(),
        broken.join("\n")
    );
}

#[test]
fn every_figure_is_shown_or_linked() {
    let mut linked = BTreeSet::new();
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        let dir = page.parent().unwrap();
        for t in targets(&text) {
            if let Some(rel) = relative(&t) {
                linked.insert(normal(&dir.join(percent_decoded(rel))));
            }
        }
    }
    let mut files = Vec::new();
    walk(&repo().join("docs"), &mut files);
    let unlinked: Vec<String> = files
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .filter(|p| !linked.contains(&normal(p)))
        .map(|p| p.strip_prefix(repo()).unwrap().display().to_string())
        .collect();
    assert!(
        unlinked.is_empty(),
        "{} figures under docs/ that no page shows or links:\n{}",
        unlinked.len(),
        unlinked.join("\n")
    );
}

/// The link reader finds what a page links, and only that.
#[test]
fn the_link_reader_reads_links() {
    let page = "See [the report](results/README.md#table-1) and ![fig](a%20b.png \"t\").\n\
                `[code](not-a-link.md)`\n```\n[fenced](nor-this.md)\n```\n\
                [ref]: cli.md\n<img src=\"x.png\" width=\"50%\">\n[web](https://example.org)\n";
    let t = targets(page);
    assert_eq!(
        t,
        [
            "results/README.md#table-1",
            "a%20b.png",
            "https://example.org",
            "cli.md",
            "x.png"
        ]
    );
    assert_eq!(relative(&t[0]), Some("results/README.md"));
    assert_eq!(relative(&t[2]), None);
    assert_eq!(percent_decoded("a%20b.png"), "a b.png");
    assert_eq!(
        normal(Path::new("docs/results/../cli.md")),
        Path::new("docs/cli.md")
    );
}
