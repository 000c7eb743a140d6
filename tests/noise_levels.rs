//! The stored noise-level constants still agree with the observation scale they were derived
//! from, and the level names resolve. The derivation itself (20k random steps per task) is a
//! measurement, not a test: `cargo run --release --example noise_levels_table` prints it.

#[path = "common/noise_scale.rs"]
mod noise_scale;

use noise_scale::{derived, obs_scale, quiet_mujoco};
use smode::envs::EnvKind;
use smode::envs::mujoco::Task;
use smode::kind::Kind;
use smode::scenario::Scenario;

/// The stored constants of a few cheap tasks agree, within 2×, with a quick re-measurement
/// (2,000 steps, another seed; the 20k-step derivation differs from it by under 15 %), so an
/// edit that breaks the derivation fails here.
#[test]
fn stored_levels_track_the_observation_scale() {
    quiet_mujoco();
    let walker = obs_scale("walker2d", 2_000, 1);
    for task in [
        Task::Hopper,
        Task::InvertedPendulum,
        Task::Reacher,
        Task::Swimmer,
    ] {
        let (r, derived) = derived(task.name(), walker, 2_000, 1);
        let stored = task.noise_levels();
        for (s, d) in stored.iter().zip(derived) {
            assert!(
                (0.5..=2.0).contains(&(s / d)),
                "{}: stored levels {stored:?}, re-derived {derived:?} (scale ratio {r:.3})",
                task.name()
            );
        }
    }
    // The paper's own numbers (Table 7) for the two tasks it states them for.
    assert_eq!(Task::Walker2d.noise_levels(), [0.05, 0.1]);
    assert_eq!(Task::Ant.noise_levels(), [0.05, 0.1]);
}

/// Every task has two levels, level1 < level2, and `--env` names and Gymnasium ids agree.
#[test]
fn every_task_has_two_increasing_levels() {
    for env in EnvKind::all() {
        let [l1, l2] = env.noise_levels();
        assert!(0.0 < l1 && l1 < l2, "{env}: {l1} {l2}");
    }
    for task in Task::ALL {
        assert_eq!(
            task.gym_id().parse::<EnvKind>().unwrap().noise_levels(),
            task.noise_levels()
        );
    }
    assert_eq!(EnvKind::Lqr.noise_levels(), [0.1, 0.3]);
    assert_eq!(
        "vehicle-sine".parse::<EnvKind>().unwrap().noise_levels(),
        [0.05, 0.2]
    );
}

fn load(file: Option<&std::path::Path>, sets: &[(&str, &str)]) -> smode::Result<Scenario> {
    let o: Vec<(String, String)> = sets
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    Scenario::load(file, &o)
}

#[test]
fn level_names_resolve_against_the_final_task() {
    for env in EnvKind::all() {
        let levels = env.noise_levels();
        for (i, name) in ["level1", "Level2"].iter().enumerate() {
            let sc = load(None, &[("env", env.as_str()), ("noise.level", name)]).unwrap();
            assert_eq!(sc.noise.level, levels[i], "{env} {name}");
            assert_eq!(
                sc.noise.level_name.as_deref(),
                Some(["level1", "level2"][i])
            );
        }
    }
    // The task set after the level still decides what the name means.
    let sc = load(None, &[("noise.level", "level2"), ("env", "hopper")]).unwrap();
    assert_eq!(sc.noise.level, Task::Hopper.noise_levels()[1]);
    // A number, also quoted (as `smode train --noise` passes it), records no name.
    for v in ["0.25", "'0.25'"] {
        let sc = load(None, &[("env", "swimmer"), ("noise.level", v)]).unwrap();
        assert_eq!((sc.noise.level, sc.noise.level_name), (0.25, None));
    }
}

#[test]
fn config_yaml_records_the_number_and_the_name_and_loads_back() {
    let t = tempfile::tempdir().unwrap();
    let sc = load(None, &[("env", "walker2d"), ("noise.level", "level2")]).unwrap();
    let yaml = sc.to_yaml();
    assert!(
        yaml.contains("level: 0.1\n") && yaml.contains("level_name: level2\n"),
        "{yaml}"
    );
    let path = t.path().join("config.yaml");
    std::fs::write(&path, &yaml).unwrap();
    assert_eq!(load(Some(&path), &[]).unwrap(), sc);
    // A later number wins and drops the name; so does reusing the config for another task.
    let sc3 = load(Some(&path), &[("noise.level", "0.3")]).unwrap();
    assert_eq!((sc3.noise.level, sc3.noise.level_name), (0.3, None));
    let hop = load(Some(&path), &[("env", "hopper")]).unwrap();
    assert_eq!((hop.noise.level, hop.noise.level_name), (0.1, None));
    // A run directory written before level names existed loads unchanged.
    let old = yaml.replace("  level_name: level2\n", "");
    std::fs::write(&path, &old).unwrap();
    let sc_old = load(Some(&path), &[]).unwrap();
    assert_eq!((sc_old.noise.level, sc_old.noise.level_name), (0.1, None));
    // A recorded name that is no level name is an error, not silently dropped.
    std::fs::write(
        &path,
        yaml.replace("level_name: level2", "level_name: level3"),
    )
    .unwrap();
    let e = load(Some(&path), &[]).unwrap_err().to_string();
    assert!(
        e.contains("noise.level_name 'level3' must be level1 or level2"),
        "{e}"
    );
}

#[test]
fn bad_levels_name_the_valid_choices() {
    for bad in ["level3", "-1", "'nan'", ".nan", "'-0.5'", "''", "[1]"] {
        let e = load(None, &[("env", "walker2d"), ("noise.level", bad)])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("noise level must be a finite number >= 0") && e.contains("level1"),
            "{bad}: {e}"
        );
        assert!(!e.contains('\n'), "{bad}: {e}");
    }
    // Through the binary: one line on stderr, exit status 2.
    let t = tempfile::tempdir().unwrap();
    for bad in ["level3", "-1", "nan"] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_smode"))
            .args([
                "--out", "runs", "--quiet", "train", "--env", "hopper", "--noise", bad,
            ])
            .current_dir(t.path())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{bad}: {err}");
        assert_eq!(err.lines().count(), 1, "{bad}: {err}");
        assert!(
            err.starts_with("smode: error:")
                && err.contains(&format!("(got '{bad}')"))
                && err.contains("level1 (0.026 for hopper) or level2 (0.052 for hopper)"),
            "{err}"
        );
    }
}
