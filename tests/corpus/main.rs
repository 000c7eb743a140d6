//! The bad-input corpus: every subcommand and the global flags, fed malformed,
//! truncated, mistyped, out-of-range, missing, misplaced or corrupted input. Each case must end
//! with exit status 2, exactly one line on stderr that names the problem, no panic, and no file
//! created, removed or changed under the working directory (so a rejected `train` makes no run
//! directory, and a rejected `eval` writes no half of its results).
//!
//! Every case runs in a fresh copy of one fixture tree: a tiny trained LQR run (`runs/lqr`) and a
//! valid walker2d replay input (`state.json`, `actions.csv`), which the case's setup then breaks.
//! The fixture is built once per run of this binary and shared by all cases. Each case is its own
//! test, named after it (`cargo test --test corpus eval_bit_flipped` runs the cases whose name
//! contains that; `cargo test --test corpus rollout::` one subcommand's), so the harness runs
//! them in parallel and reports every failing case. The cases live in one file per subcommand;
//! what they share (the fixture, the helpers that break it, the checks) is in `harness.rs`.

#[path = "../common/mod.rs"]
mod common;
mod harness;

/// One `#[test]` per case, named by its identifier, and the module's list of case names.
/// `name: case(args, expected words)`, `name: with(case(..), setup)`, or a `Case { .. }`.
macro_rules! corpus {
    ($($name:ident: $case:expr,)+) => {
        $(
            #[test]
            fn $name() {
                crate::harness::run(stringify!($name), $case);
            }
        )+

        /// This module's case names, for the whole-corpus check in main.rs.
        pub const NAMES: &[&str] = &[$(stringify!($name)),+];
    };
}

mod ablate;
mod eval;
mod fluctuation;
mod global;
mod plot;
mod rollout;
mod train;

use common::copy_tree;
use harness::{LAST, fixture, smode};

/// The case names are unique across the subcommands' files and the corpus stays large.
#[test]
fn the_corpus_holds_every_case_once() {
    let all: Vec<&str> = [
        global::NAMES,
        train::NAMES,
        eval::NAMES,
        ablate::NAMES,
        fluctuation::NAMES,
        plot::NAMES,
        rollout::NAMES,
    ]
    .concat();
    let mut names = std::collections::HashSet::new();
    for n in &all {
        assert!(names.insert(*n), "duplicate case name {n}");
    }
    assert!(all.len() >= 30, "the corpus holds {} cases", all.len());
}

/// The checksum is an addition: a checkpoint written before it existed (no `checksum` entry in
/// its header) still loads, and an intact one with it loads too.
#[test]
fn checkpoints_without_a_checksum_still_load() {
    let work = tempfile::tempdir().unwrap();
    copy_tree(fixture(), work.path());
    let path = work.path().join(LAST);
    let meta = smode::checkpoint::verify(&path).expect("an intact checkpoint verifies");
    assert!(meta.contains_key(smode::checkpoint::CHECKSUM_KEY));

    // Rewrite the header without the checksum: 8-byte little-endian length, JSON, data.
    let bytes = std::fs::read(&path).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    header["__metadata__"]
        .as_object_mut()
        .unwrap()
        .remove(smode::checkpoint::CHECKSUM_KEY)
        .expect("checksum entry");
    let mut json = serde_json::to_vec(&header).unwrap();
    // safetensors pads the header with spaces to keep the data 8-byte aligned.
    while !json.len().is_multiple_of(8) {
        json.push(b' ');
    }
    let mut old = (json.len() as u64).to_le_bytes().to_vec();
    old.extend_from_slice(&json);
    old.extend_from_slice(&bytes[8 + n..]);
    std::fs::write(&path, old).unwrap();

    let loaded = smode::checkpoint::load(&path).expect("a checkpoint without checksum loads");
    assert!(!loaded.meta.contains_key(smode::checkpoint::CHECKSUM_KEY));
    let r = smode(
        &["eval", "--run", "runs/lqr", "--episodes", "1"],
        work.path(),
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
}
