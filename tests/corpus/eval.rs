//! `eval`: missing and misplaced runs, bad flags, damaged, edited and mismatched checkpoints
//! and configs, a read-only run directory.

use crate::harness::*;

corpus! {
    eval_run_missing: case(
        &["eval", "--run", "runs/nope"],
        &["runs/nope does not exist"],
    ),
    eval_run_is_a_file: case(
        &["eval", "--run", CONFIG],
        &["is not a directory"],
    ),
    eval_not_a_run_dir: case(
        &["eval", "--run", "runs"],
        &["not an smode run directory"],
    ),
    eval_no_run_under_out: with(
        case(
            &["eval", "--out", "empty"],
            &["no finished run under empty"],
        ),
        |w| std::fs::create_dir(w.join("empty")).unwrap(),
    ),
    eval_newest_run_corrupted: with(
        // No --run: the newest run is picked, and its failure is still the only line.
        case(
            &["eval"],
            &["the newest run under runs", "checksum mismatch"],
        ),
        |w| flip_bit(w, LAST),
    ),
    eval_zero_episodes: case(
        &["eval", "--run", "runs/lqr", "--episodes", "0"],
        &["--episodes"],
    ),
    eval_bad_checkpoint_name: case(
        &["eval", "--run", "runs/lqr", "--checkpoint", "middle"],
        &["use last or best"],
    ),
    eval_stateless_mlp: case(
        &["eval", "--run", "runs/lqr", "--stateless"],
        &["--stateless", "mlp run", "drop --stateless"],
    ),
    eval_negative_noise: case(
        &["eval", "--run", "runs/lqr", "--noise=-1"],
        &["noise level"],
    ),
    eval_newest_negative_noise: case(
        // The newest run under --out: the "evaluating the newest run" note must not come
        // before the error (one stderr line).
        &["eval", "--out", "runs", "--noise=-1"],
        &["noise level"],
    ),
    eval_unknown_noise_kind: case(
        &["eval", "--run", "runs/lqr", "--noise-kind", "pink"],
        &["unknown noise kind 'pink'"],
    ),
    eval_mpc_without_a_model: case(
        &["eval", "--controller", "mpc", "--env", "walker2d"],
        &["walker2d has none (these do: lqr, vehicle-dlc, vehicle-sine)"],
    ),
    // The checkpoints gone from a run that has evaluated: a removed file, not a young run.
    eval_checkpoint_removed: with(
        case(
            &["eval", "--run", "runs/lqr"],
            &["last.safetensors is missing; though progress.csv has rows"],
        ),
        |w| std::fs::remove_file(w.join(LAST)).unwrap(),
    ),
    eval_unknown_controller: case(
        &["eval", "--controller", "pid"],
        &["unknown controller 'pid'"],
    ),
    eval_mpc_without_env: case(
        &["eval", "--controller", "mpc"],
        &["needs --env"],
    ),
    eval_truncated_checkpoint: with(
        case(
            &["eval", "--run", "runs/lqr"],
            &[
                "last.safetensors",
                "truncated or corrupted",
                "best.safetensors",
            ],
        ),
        |w| edit(w, LAST, |b| b[..b.len() / 2].to_vec()),
    ),
    eval_empty_checkpoint: with(
        case(
            &["eval", "--run", "runs/lqr"],
            &["last.safetensors", "truncated or corrupted"],
        ),
        |w| write(w, LAST, ""),
    ),
    eval_results_folder_is_a_file: with(
        case(
            &["eval", "--run", "runs/lqr"],
            &["runs/lqr/eval is a file, not a directory; move it out of the way"],
        ),
        |w| write(w, "runs/lqr/eval", "not a folder"),
    ),
    eval_garbage_checkpoint: with(
        case(
            &["eval", "--run", "runs/lqr"],
            &["truncated or corrupted"],
        ),
        |w| write(w, LAST, "hello world, not tensors"),
    ),
    eval_bit_flipped_checkpoint: with(
        case(
            &["eval", "--run", "runs/lqr"],
            &[
                "last.safetensors is corrupted (checksum mismatch)",
                "best.safetensors is usually intact: use it with eval or fluctuation (--checkpoint best)",
            ],
        ),
        |w| flip_bit(w, LAST),
    ),
    eval_bit_flipped_best: with(
        case(
            &["eval", "--run", "runs/lqr", "--checkpoint", "best"],
            &[
                "best.safetensors is corrupted (checksum mismatch)",
                "use last.safetensors instead (--checkpoint last with eval or fluctuation)",
            ],
        ),
        |w| flip_bit(w, BEST),
    ),
    eval_edited_checkpoint_header: with(
        // Same length, so the file still parses: only the checksum notices the edit.
        case(
            &["eval", "--run", "runs/lqr"],
            &["checksum mismatch"],
        ),
        |w| {
            edit(w, LAST, |b| {
                let (from, to) = (b"\"env\":\"lqr\"", b"\"env\":\"lqx\"");
                let i = b
                    .windows(from.len())
                    .position(|x| x == from)
                    .expect("env in header");
                let mut b = b;
                b[i..i + to.len()].copy_from_slice(to);
                b
            })
        },
    ),
    eval_checkpoint_is_a_directory: with(
        case(
            &["eval", "--run", "runs/lqr"],
            &["is a directory, not a checkpoint"],
        ),
        |w| {
            std::fs::remove_file(w.join(LAST)).unwrap();
            std::fs::create_dir(w.join(LAST)).unwrap();
        },
    ),
    eval_checkpoint_missing: with(
        case(
            &["eval", "--run", "runs/lqr"],
            &["last.safetensors is missing"],
        ),
        |w| std::fs::remove_file(w.join(LAST)).unwrap(),
    ),
    eval_checkpoint_of_another_net: with(
        case(
            &["eval", "--run", "runs/lqr"],
            &["was made for net = mlp", "net = smode"],
        ),
        |w| replace_in(w, CONFIG, "net: mlp", "net: smode"),
    ),
    eval_checkpoint_of_another_env: with(
        case(
            &["eval", "--run", "runs/lqr"],
            &["was made for env = lqr", "env = vehicle-dlc"],
        ),
        |w| replace_in(w, CONFIG, "env: lqr", "env: vehicle-dlc"),
    ),
    eval_checkpoint_of_another_shape: with(
        case(
            &["eval", "--run", "runs/lqr"],
            &["has shape [64] in the checkpoint but [32] in the network"],
        ),
        |w| {
            replace_in(
                w,
                CONFIG,
                "hidden:\n    - 64\n    - 64",
                "hidden:\n    - 32\n    - 64",
            )
        },
    ),
    eval_config_infinite_init_box: with(
        case(
            &["eval", "--run", "runs/lqr"],
            &["config.yaml", "init_low and init_high"],
        ),
        |w| set_init_box(w, "-1.0e308", "1.0e308"),
    ),
    eval_nan_observations: with(
        // A finite but huge start: the state overflows, the observations and then the
        // policy's action turn NaN on the first step.
        case(
            &["eval", "--run", "runs/lqr"],
            &["physics fault in lqr", "non-finite action"],
        ),
        |w| set_init_box(w, "1.0e200", "1.0e200"),
    ),
    eval_config_cut_short: with(
        // Cut at a line, the YAML still parses: every key after the cut would take the task's
        // default.
        case(
            &["eval", "--run", "runs/lqr"],
            &["config.yaml lacks `infadp`", "cut short", "restore the run's config.yaml"],
        ),
        |w| {
            edit(w, CONFIG, |b| {
                let t = String::from_utf8(b).unwrap();
                t.as_bytes()[..t.find("\ninfadp:").unwrap() + 1].to_vec()
            })
        },
    ),
    eval_config_is_a_directory: with(
        case(
            &["eval", "--run", "runs/lqr"],
            &["config.yaml is not a file (a directory?)"],
        ),
        |w| {
            std::fs::remove_file(w.join(CONFIG)).unwrap();
            std::fs::create_dir(w.join(CONFIG)).unwrap();
        },
    ),
    eval_absurd_noise: case(
        // Finite, but every observation and then the action would overflow.
        &["eval", "--run", "runs/lqr", "--noise", "1e300"],
        &["noise level 1e300 is beyond any observation's scale"],
    ),
    eval_malformed_config: with(
        case(
            &["eval", "--run", "runs/lqr"],
            &["config.yaml", "malformed YAML", "restore the run's config.yaml or retrain"],
        ),
        |w| edit(w, CONFIG, |b| [&b[..], b"\nnets: [\n"].concat()),
    ),
    eval_config_not_a_mapping: with(
        case(
            &["eval", "--run", "runs/lqr"],
            &["a scenario must be a YAML mapping", "restore the run's config.yaml or retrain"],
        ),
        |w| write(w, CONFIG, "step,reward\n0,1\n"),
    ),
    eval_run_dir_read_only: Case {
        access: read_only_access,
        ..with(
            case(
                &["eval", "--run", "ro"],
                &["cannot create ro/eval", "writable"],
            ),
            read_only_run,
        )
    },
}
