//! The scenarios in `scenarios/`: every task's built-in scenario loads and validates,
//! the MuJoCo ones carry the paper's App. E settings (Table 10 for DSAC-T, Table 11 per task), and
//! every YAML file in the directory is either a built-in, an ablation grid that plans, or a
//! scenario that loads on its own.

use std::path::{Path, PathBuf};

use smode::ablation::{AblationConfig, Applies, What};
use smode::algos::AlgoKind;
use smode::envs::{EnvKind, LevelArg, make_env};
use smode::kind::Kind;
use smode::nets::NetKind;
use smode::scenario::{EnvConfig, Scenario, builtin};

fn env(name: &str) -> EnvKind {
    name.parse().unwrap()
}

/// Paper App. E, Table 11 (λ1, λ2, SmODE neurons per layer), with each task's action dimension
/// (Gymnasium v5), which the last two layers must equal: the extracted neuron column read
/// "[201717]", "[1077]", … and is split here as [n1, act_dim, act_dim].
const TABLE11: &[(&str, f64, f64, [usize; 3], usize)] = &[
    ("humanoid", 1e-2, 1e-2, [20, 17, 17], 17),
    ("pusher", 1e-3, 1e-2, [10, 7, 7], 7),
    ("hopper", 1e-3, 1e-2, [6, 3, 3], 3),
    ("reacher", 1e-2, 1e-2, [4, 2, 2], 2),
    ("walker2d", 1e-2, 1e-2, [10, 6, 6], 6),
    ("ant", 1e-5, 1e-3, [10, 8, 8], 8),
    ("inverted-double-pendulum", 1e-2, 1e-2, [2, 1, 1], 1),
];

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn by_env(env: EnvKind) -> Scenario {
    Scenario::load(None, &[("env".into(), env.to_string())])
        .unwrap_or_else(|e| panic!("built-in scenario of {env}: {e}"))
}

#[test]
fn every_builtin_scenario_loads_and_validates() {
    let mut n = 0;
    for &env in EnvKind::all() {
        let Some((name, text)) = builtin(env) else {
            continue;
        };
        n += 1;
        // The name is the file it was embedded from.
        let path = repo().join(name);
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            text,
            "{env}: {name}"
        );
        let sc = by_env(env);
        assert_eq!(sc.env, env, "{name} is not for {env}");
        sc.validate().unwrap();
        // And as a scenario file, on top of itself, it is the same scenario.
        assert_eq!(Scenario::load(Some(&path), &[]).unwrap(), sc, "{name}");
    }
    // LQR, the two vehicle tasks and the seven MuJoCo tasks of paper Table 11.
    assert_eq!(n, 3 + TABLE11.len());
}

#[test]
fn mujoco_builtins_have_table11_values_and_matching_action_dims() {
    let walker = by_env(env("walker2d"));
    for &(name, lambda1, lambda2, neurons, act_dim) in TABLE11 {
        let env = self::env(name);
        let sc = by_env(env);
        let s = &sc.nets.smode;
        assert_eq!(
            (s.lambda1, s.lambda2, s.neurons.as_slice()),
            (lambda1, lambda2, neurons.as_slice()),
            "{env}: Table 11"
        );
        assert_eq!(
            make_env(env, &EnvConfig::default()).unwrap().act_dim(),
            act_dim,
            "{env}"
        );
        assert_eq!(
            (neurons[1], neurons[2]),
            (act_dim, act_dim),
            "{env}: the last two ODE layers are act_dim wide"
        );
        // Table 10 is one table for every MuJoCo task: apart from the task and Table 11's three
        // values, each scenario is walker2d's.
        let mut same = sc.clone();
        same.env = walker.env;
        same.nets.smode.lambda1 = walker.nets.smode.lambda1;
        same.nets.smode.lambda2 = walker.nets.smode.lambda2;
        same.nets.smode.neurons = walker.nets.smode.neurons.clone();
        assert_eq!(same, walker, "{env} differs from walker2d beyond Table 11");
        assert_eq!(sc.algo(), AlgoKind::Dsac);
        assert_eq!(sc.net, NetKind::Smode);
    }
}

/// A file that is a built-in ablation grid, with the (env, what) it is built in for.
fn grid_of(name: &str) -> Option<(EnvKind, What)> {
    EnvKind::all().iter().find_map(|&env| {
        What::all().iter().find_map(|&what| {
            what.builtin_grid(env)
                .filter(|(n, _)| *n == name)
                .map(|_| (env, what))
        })
    })
}

#[test]
fn every_scenario_file_is_a_builtin_a_grid_or_loads() {
    let mut files: Vec<PathBuf> = std::fs::read_dir(repo().join("scenarios"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "yaml" || x == "yml"))
        .collect();
    files.sort();
    assert!(files.len() >= 12, "{files:?}");
    let builtins: Vec<&str> = EnvKind::all()
        .iter()
        .filter_map(|&e| builtin(e).map(|(n, _)| n))
        .collect();
    for path in &files {
        let name = format!("scenarios/{}", path.file_name().unwrap().to_string_lossy());
        if builtins.contains(&name.as_str()) {
            continue; // checked above
        }
        if let Some((env, what)) = grid_of(&name) {
            // Grids are not scenarios: `smode ablate` reads them as an AblationConfig
            // (src/commands/ablate.rs), and every run they plan must be a valid scenario.
            let text = std::fs::read_to_string(path).unwrap();
            let mut cfg: AblationConfig =
                serde_yaml_ng::from_str(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
            cfg.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(
                cfg.what.is_none_or(|w| w == what),
                "{name} declares another what"
            );
            cfg.env = env;
            let jobs = smode::ablation::plan(&cfg, what, Path::new("unused"))
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            // Each arm has a run in every cell it applies to: all of them, but for the loop
            // noise penalty, which needs INFADP and noise.
            let infadp = AlgoKind::default_for(env) == AlgoKind::Infadp;
            for arm in what.select(&cfg.variants).unwrap() {
                let cells = match arm.applies {
                    Applies::Always => cfg.levels.len(),
                    Applies::NoisyInfadp if infadp => cfg
                        .levels
                        .iter()
                        .filter(|l| !matches!(l, LevelArg::Value(x) if *x == 0.0))
                        .count(),
                    Applies::NoisyInfadp => 0,
                };
                let runs = jobs.iter().filter(|j| j.variant == arm.name).count();
                assert_eq!(runs, cells * cfg.seeds as usize, "{name}: {}", arm.name);
            }
            assert!(!jobs.is_empty(), "{name}");
            continue;
        }
        let text = std::fs::read_to_string(path).unwrap();
        if text.lines().any(|l| l.starts_with("levels:")) {
            // A grid for `smode ablate --config`: it must plan with its own env and what.
            let cfg: AblationConfig =
                serde_yaml_ng::from_str(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
            cfg.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
            let what = cfg
                .what
                .unwrap_or_else(|| panic!("{name}: a grid file names its what"));
            let jobs = smode::ablation::plan(&cfg, what, Path::new("unused"))
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(!jobs.is_empty(), "{name} plans no run");
            continue;
        }
        Scenario::load(Some(path), &[]).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

/// Paper Table 1's grid: the four networks with INFADP on the double lane change, Gaussian noise
/// at 0, 0.05, 0.1, 0.2, five seeds, the MPC baseline beside.
#[test]
fn table1_grid_is_the_papers() {
    let dlc = env("vehicle-dlc");
    let (name, text) = What::Nets.builtin_grid(dlc).unwrap();
    assert_eq!(name, "scenarios/table1-vehicle.yaml");
    let cfg: AblationConfig = serde_yaml_ng::from_str(text).unwrap();
    assert_eq!(cfg.env, dlc);
    assert_eq!(cfg.what, Some(What::Nets));
    assert_eq!(cfg.noise_kind, smode::envs::NoiseKind::Gaussian);
    assert_eq!(
        cfg.levels,
        [0.0, 0.05, 0.1, 0.2].map(smode::envs::LevelArg::Value)
    );
    assert_eq!(cfg.seeds, 5);
    assert!(cfg.mpc_baseline);
    let jobs = smode::ablation::plan(&cfg, What::Nets, Path::new("unused")).unwrap();
    let mut nets: Vec<&str> = jobs.iter().map(|j| j.scenario.net.as_str()).collect();
    nets.dedup();
    assert_eq!(nets, ["mlp", "smode", "lipsnet", "ltc"]);
    assert!(jobs.iter().all(|j| j.scenario.algo() == AlgoKind::Infadp));
    assert!(What::Regularisers.builtin_grid(dlc).is_none());
    assert!(What::Nets.builtin_grid(EnvKind::Lqr).is_none());
}
