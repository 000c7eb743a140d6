//! Global flags and the command line itself.

use crate::harness::*;

corpus! {
    threads_zero: case(
        &["--threads", "0", "train"],
        &["--threads", "between 1 and 1024"],
    ),
    threads_absurd: case(
        &["--threads", "100000", "eval"],
        &["--threads", "100000"],
    ),
    threads_not_a_number: case(
        &["--threads", "abc", "train"],
        &["'abc'", "--threads"],
    ),
    seed_negative: case(&["--seed", "-1", "train"], &["'-1'"]),
    seed_not_a_number: case(
        &["--seed", "1.5", "train"],
        &["'1.5'", "--seed"],
    ),
    no_command: case(&[], &["a command is required"]),
    unknown_command: case(
        &["frob"],
        &["unrecognized subcommand 'frob'"],
    ),
    unknown_global_flag: case(
        &["--verbose", "train"],
        &["'--verbose'"],
    ),
}
