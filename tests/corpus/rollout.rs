//! `rollout`: bad envs, missing flags, bad state and action files, unwritable outputs.

use crate::harness::*;

corpus! {
    rollout_unknown_env: case(
        &[
            "rollout",
            "--env",
            "cartpole",
            "--init-state",
            "state.json",
            "--actions",
            "actions.csv",
            "--out",
            "t.csv",
        ],
        &["unknown MuJoCo env 'cartpole'"],
    ),
    rollout_not_a_mujoco_env: case(
        &[
            "rollout",
            "--env",
            "lqr",
            "--init-state",
            "state.json",
            "--actions",
            "actions.csv",
            "--out",
            "t.csv",
        ],
        &["unknown MuJoCo env 'lqr'"],
    ),
    rollout_missing_flag: case(
        &["rollout", "--env", "walker2d", "--out", "t.csv"],
        &["--init-state", "--actions"],
    ),
    rollout_no_out: case(
        &[
            "rollout",
            "--env",
            "walker2d",
            "--init-state",
            "state.json",
            "--actions",
            "actions.csv",
        ],
        &["--out"],
    ),
    rollout_init_state_missing: case(
        &[
            "rollout",
            "--env",
            "walker2d",
            "--init-state",
            "nope.json",
            "--actions",
            "actions.csv",
            "--out",
            "t.csv",
        ],
        &["init state nope.json", "cannot read"],
    ),
    rollout_init_state_is_a_directory: case(
        &[
            "rollout",
            "--env",
            "walker2d",
            "--init-state",
            "runs",
            "--actions",
            "actions.csv",
            "--out",
            "t.csv",
        ],
        &["init state runs", "cannot read"],
    ),
    rollout_init_state_truncated: with(
        case(
            &[
                "rollout",
                "--env",
                "walker2d",
                "--init-state",
                "s.json",
                "--actions",
                "actions.csv",
                "--out",
                "t.csv",
            ],
            &["init state s.json", "EOF"],
        ),
        |w| {
            write(
                w,
                "s.json",
                r#"{"qpos": [0, 1.25, 0, 0, 0, 0, 0, 0, 0], "qvel": [0, 0, 0"#,
            )
        },
    ),
    rollout_init_state_wrong_length: with(
        case(
            &[
                "rollout",
                "--env",
                "walker2d",
                "--init-state",
                "s.json",
                "--actions",
                "actions.csv",
                "--out",
                "t.csv",
            ],
            &["'qpos' has 3 values, walker2d needs 9"],
        ),
        |w| {
            write(
                w,
                "s.json",
                r#"{"qpos": [0, 1.25, 0], "qvel": [0, 0, 0, 0, 0, 0, 0, 0, 0]}"#,
            )
        },
    ),
    rollout_init_state_nan: with(
        case(
            &[
                "rollout",
                "--env",
                "walker2d",
                "--init-state",
                "s.json",
                "--actions",
                "actions.csv",
                "--out",
                "t.csv",
            ],
            &["init state s.json", "JSON has no NaN"],
        ),
        |w| {
            write(
                w,
                "s.json",
                r#"{"qpos": [NaN, 1.25, 0, 0, 0, 0, 0, 0, 0], "qvel": [0, 0, 0, 0, 0, 0, 0, 0, 0]}"#,
            )
        },
    ),
    rollout_init_state_wrong_type: with(
        case(
            &[
                "rollout",
                "--env",
                "walker2d",
                "--init-state",
                "s.json",
                "--actions",
                "actions.csv",
                "--out",
                "t.csv",
            ],
            &["init state s.json", "invalid type"],
        ),
        |w| {
            write(
                w,
                "s.json",
                r#"{"qpos": "standing", "qvel": [0, 0, 0, 0, 0, 0, 0, 0, 0]}"#,
            )
        },
    ),
    rollout_init_state_unknown_key: with(
        case(
            &[
                "rollout",
                "--env",
                "walker2d",
                "--init-state",
                "s.json",
                "--actions",
                "actions.csv",
                "--out",
                "t.csv",
            ],
            &["unknown field `qacc`"],
        ),
        |w| {
            write(
                w,
                "s.json",
                r#"{"qpos": [0, 1.25, 0, 0, 0, 0, 0, 0, 0], "qvel": [0, 0, 0, 0, 0, 0, 0, 0, 0], "qacc": []}"#,
            )
        },
    ),
    rollout_physics_blows_up: with(
        // The physics blows up on the first step: NaN observations, no trace.
        case(
            &[
                "rollout",
                "--env",
                "walker2d",
                "--init-state",
                "s.json",
                "--actions",
                "actions.csv",
                "--out",
                "t.csv",
            ],
            &["physics fault in walker2d", "unstable", "row 1"],
        ),
        |w| {
            write(
                w,
                "s.json",
                r#"{"qpos": [0, 1.25, 0, 0, 0, 0, 0, 0, 0], "qvel": [1e300, 1e300, 1e300, 1e300, 1e300, 1e300, 1e300, 1e300, 1e300]}"#,
            )
        },
    ),
    rollout_actions_wrong_columns: with(
        case(
            &[
                "rollout",
                "--env",
                "walker2d",
                "--init-state",
                "state.json",
                "--actions",
                "a.csv",
                "--out",
                "t.csv",
            ],
            &["actions CSV a.csv: row 2: has 2 columns, expected 6"],
        ),
        |w| write(w, "a.csv", "0,0,0,0,0,0\n0,0\n"),
    ),
    rollout_actions_not_numbers: with(
        case(
            &[
                "rollout",
                "--env",
                "walker2d",
                "--init-state",
                "state.json",
                "--actions",
                "a.csv",
                "--out",
                "t.csv",
            ],
            &["row 1: column 3: 'x' is not a number"],
        ),
        |w| write(w, "a.csv", "0,0,x,0,0,0\n"),
    ),
    rollout_actions_nan: with(
        case(
            &[
                "rollout",
                "--env",
                "walker2d",
                "--init-state",
                "state.json",
                "--actions",
                "a.csv",
                "--out",
                "t.csv",
            ],
            &["row 2: column 1: 'NaN' is not finite"],
        ),
        |w| write(w, "a.csv", "0,0,0,0,0,0\nNaN,0,0,0,0,0\n"),
    ),
    rollout_actions_empty: with(
        case(
            &[
                "rollout",
                "--env",
                "walker2d",
                "--init-state",
                "state.json",
                "--actions",
                "a.csv",
                "--out",
                "t.csv",
            ],
            &["no action rows"],
        ),
        |w| write(w, "a.csv", ""),
    ),
    rollout_out_is_a_directory: case(
        &[
            "rollout",
            "--env",
            "walker2d",
            "--init-state",
            "state.json",
            "--actions",
            "actions.csv",
            "--out",
            "runs",
        ],
        &["--out runs is a directory", "runs/trace.csv"],
    ),
    rollout_out_dir_missing: case(
        &[
            "rollout",
            "--env",
            "walker2d",
            "--init-state",
            "state.json",
            "--actions",
            "actions.csv",
            "--out",
            "nowhere/t.csv",
        ],
        &["folder nowhere does not exist"],
    ),
    // A trace replaces only an earlier trace: any other file (a run's config.yaml, a figure)
    // is kept, and the case's check finds it unchanged.
    rollout_out_is_not_a_trace: with(
        case(
            &[
                "rollout",
                "--env",
                "walker2d",
                "--init-state",
                "state.json",
                "--actions",
                "actions.csv",
                "--out",
                "notes.yaml",
            ],
            &["--out notes.yaml exists and is not a rollout trace"],
        ),
        |w| write(w, "notes.yaml", "env: lqr\n"),
    ),
    rollout_out_read_only: Case {
        access: read_only_access,
        ..with(
            case(
                &[
                    "rollout",
                    "--env",
                    "walker2d",
                    "--init-state",
                    "state.json",
                    "--actions",
                    "actions.csv",
                    "--out",
                    "ro/t.csv",
                ],
                &["cannot write ro/t.csv"],
            ),
            read_only_dir,
        )
    },
}
