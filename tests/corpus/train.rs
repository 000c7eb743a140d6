//! `train`: scenario files, flags and `--set`, settings of another env.

use crate::harness::*;

corpus! {
    train_malformed_yaml: with(
        case(
            &["train", "--scenario", "bad.yaml"],
            &["bad.yaml", "malformed YAML"],
        ),
        |w| write(w, "bad.yaml", "env: lqr\nnet: [mlp\n"),
    ),
    train_truncated_yaml: with(
        case(
            &["train", "--scenario", "cut.yaml"],
            &["cut.yaml", "malformed YAML"],
        ),
        |w| write(w, "cut.yaml", &truncated_scenario()),
    ),
    train_wrong_type: with(
        case(
            &["train", "--scenario", "type.yaml"],
            &["type.yaml", "steps", "invalid type"],
        ),
        |w| write(w, "type.yaml", "steps: many\n"),
    ),
    // serde's words for a wrong type are put in a scenario's: null, a section, a number.
    train_set_null_number: case(
        &["train", "--set", "infadp.actor_lr=null"],
        &["infadp.actor_lr", "invalid type: null, expected a number"],
    ),
    train_set_number_for_a_section: case(
        &["train", "--set", "infadp=3"],
        &["infadp", "expected a section of key: value pairs"],
    ),
    train_set_number_beyond_64_bits: case(
        &["train", "--set", "infadp.batch_size=99999999999999999999"],
        &["--set infadp.batch_size=99999999999999999999: the number is beyond what any setting holds"],
    ),
    train_set_empty_key: case(
        &["train", "--set", "=3"],
        &["empty key segment; give KEY=VALUE with a dotted key"],
    ),
    train_wrong_nested_type: with(
        case(
            &["train", "--scenario", "type.yaml"],
            &["nets.mlp.hidden"],
        ),
        |w| write(w, "type.yaml", "nets:\n  mlp:\n    hidden: 64\n"),
    ),
    train_unknown_key: with(
        case(
            &["train", "--scenario", "unknown.yaml"],
            &["unknown.yaml", "unknown field `gama`"],
        ),
        |w| write(w, "unknown.yaml", "infadp:\n  gamma: 0.9\n  gama: 0.9\n"),
    ),
    train_not_a_mapping: with(
        case(
            &["train", "--scenario", "list.yaml"],
            &["list.yaml", "mapping"],
        ),
        |w| write(w, "list.yaml", "- env\n- lqr\n"),
    ),
    train_nan_in_yaml: with(
        case(
            &["train", "--scenario", "nan.yaml"],
            &["nan.yaml", "infadp.actor_lr", "NaN"],
        ),
        |w| write(w, "nan.yaml", "infadp:\n  actor_lr: .nan\n"),
    ),
    train_scenario_missing: case(
        &["train", "--scenario", "missing.yaml"],
        &["cannot read missing.yaml"],
    ),
    train_scenario_is_a_directory: case(
        &["train", "--scenario", "runs"],
        &["cannot read runs"],
    ),
    train_unknown_set_key: case(
        &["train", "--set", "infadp.gama=0.9"],
        &["unknown field `gama`"],
    ),
    train_set_without_equals: case(
        &["train", "--set", "noequals"],
        &["--set noequals", "KEY=VALUE"],
    ),
    train_negative_noise: case(
        &["train", "--noise=-0.1"],
        &["noise level must be a finite number >= 0"],
    ),
    train_nan_noise: case(
        &["train", "--noise", "NaN"],
        &["noise level"],
    ),
    train_zero_steps: case(
        &["train", "--steps", "0"],
        &["steps must be at least 1"],
    ),
    train_negative_steps: case(
        &["train", "--steps", "-5"],
        &["'-5'", "cannot be negative"],
    ),
    train_zero_layer: case(
        &["train", "--set", "nets.mlp.hidden=[0,64]"],
        &["nets.mlp.hidden"],
    ),
    train_absurd_layer: case(
        &["train", "--set", "nets.mlp.hidden=[100000000,100000000]"],
        &["nets.mlp.hidden", "100000000"],
    ),
    train_zero_batch: case(
        &["train", "--set", "infadp.batch_size=0"],
        &["infadp.batch_size"],
    ),
    train_absurd_buffer: case(
        &["train", "--set", "infadp.buffer_size=100000000000"],
        &["infadp.buffer_size"],
    ),
    train_absurd_eval_episodes: case(
        &["train", "--set", "eval.episodes=1000000000000"],
        &["eval.episodes", "1000000000000"],
    ),
    train_gamma_above_one: case(
        &["train", "--set", "infadp.gamma=2"],
        &["infadp.gamma"],
    ),
    train_nan_init_box: case(
        &["train", "--set", "env_config.init_low=[.nan,0]"],
        &["init_low"],
    ),
    train_infinite_init_box: case(
        &[
            "train",
            "--set",
            "env_config.init_low=[-1e308,-1e308]",
            "--set",
            "env_config.init_high=[1e308,1e308]",
        ],
        &["init_low and init_high", "finite width"],
    ),
    train_unknown_env: case(
        &["train", "--env", "cartpole"],
        &["unknown env 'cartpole'; valid: lqr"],
    ),
    train_unknown_net: case(
        &["train", "--net", "transformer"],
        &["unknown net 'transformer'"],
    ),
    train_algo_needs_model: case(
        &["train", "--env", "walker2d", "--algo", "infadp"],
        &["infadp needs a differentiable model"],
    ),
    train_name_with_slash: case(
        &["train", "--name", "../escape"],
        &["--name \"../escape\""],
    ),
    train_out_is_a_file: with(
        case(
            &["train", "--steps", "10", "--out", "afile/runs"],
            &["afile/runs", "--out"],
        ),
        |w| write(w, "afile", "x"),
    ),
    train_out_read_only: Case {
        access: read_only_access,
        ..with(
            case(
                &["train", "--steps", "10", "--out", "ro/runs"],
                &["ro/runs", "--out"],
            ),
            read_only_dir,
        )
    },
    train_lqr_setting_on_vehicle: case(
        &[
            "train",
            "--env",
            "vehicle-dlc",
            "--set",
            "env_config.init_low=[0.5,0.5]",
        ],
        &["env_config.init_low", "vehicle-dlc does not use"],
    ),
    train_vehicle_setting_on_lqr: case(
        &[
            "train",
            "--env",
            "lqr",
            "--set",
            "env_config.vehicle.mass=1500",
        ],
        &["env_config.vehicle", "lqr does not use"],
    ),
}
