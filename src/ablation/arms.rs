//! An ablation's arms: each one's name, scenario overrides and the cells it applies to, and
//! the built-in arm lists the grids share (the paper's four nets, the smoothing methods).

use crate::algos::AlgoKind;
use crate::envs::mujoco::Task;
use crate::nets::NetKind;
use crate::scenario::Scenario;

/// The paper's four networks, in its tables' order.
pub(super) const PAPER_NETS: [NetKind; 4] =
    [NetKind::Mlp, NetKind::Smode, NetKind::LipsNet, NetKind::Ltc];

/// The smoothing grid's arms (docs/algorithms.md, "Smoothing methods"): each method with the
/// task's algorithm and protocol, a sweep of its strength where it has one. CAPS' weights and
/// σ are assumed (the paper tunes them per task; its values were not reachable here), a decade
/// apart so the frontier shows the trade-off; Grad-CAPS' λ_T = 1 and no spatial term are the
/// ASAP authors' Grad-CAPS baseline (src/algos/caps.rs); the filter's β give time constants of 1.4 and 4.5
/// steps (−1/ln β), with the previous filtered action in the observation; the observation
/// filter's β = 0.5 is where the deployment-only one kept the MLP's return at noise 0.2
/// (docs/results/deploy-filters.md).
pub(super) fn smoothing_arms() -> Vec<Arm> {
    let arm = |name: &str, sets: &[(&'static str, &str)]| Arm::new(name, sets);
    let caps = |name: &str, l: &'static str| {
        arm(
            name,
            &[
                ("net", "mlp"),
                ("caps.lambda_t", l),
                ("caps.lambda_s", l),
                ("caps.sigma", "0.05"),
            ],
        )
    };
    let filter = |name: &str, beta: &str| {
        let v = format!("{{beta: {beta}, in_obs: true}}");
        Arm {
            name: name.to_string(),
            sets: vec![("net", "mlp".into()), ("env_config.action_filter", v)],
            applies: Applies::Always,
        }
    };
    vec![
        arm("mlp", &[("net", "mlp")]),
        caps("mlp-caps0.1", "0.1"),
        caps("mlp-caps1", "1"),
        arm(
            "mlp-gradcaps1",
            &[
                ("net", "mlp"),
                ("caps.lambda_t", "1"),
                ("caps.temporal", "grad_caps"),
            ],
        ),
        filter("mlp-afilter0.5", "0.5"),
        filter("mlp-afilter0.8", "0.8"),
        Arm {
            name: "mlp-ofilter0.5".into(),
            sets: vec![
                ("net", "mlp".into()),
                ("env_config.obs_filter", "{beta: 0.5}".into()),
            ],
            applies: Applies::Always,
        },
        Arm {
            applies: Applies::NoisyInfadp,
            ..arm(
                "mlp-loop1",
                &[("net", "mlp"), ("infadp.loop_noise_penalty", "1")],
            )
        },
        arm("lipsnet", &[("net", "lipsnet")]),
        arm("lipsnet-pp", &[("net", "lipsnet-pp")]),
        arm("smode", &[("net", "smode")]),
        loop_motion("mlp-loop1-motion1", "mlp"),
        loop_motion("smode-loop1-motion1", "smode"),
    ]
}

/// A net trained with both of INFADP's loop charges at CAPS' weight, λ_L = λ_M = 1 (the
/// protocol of docs/results/smode-readings.md, the loop charges): the same training for the MLP and for
/// SmODE, so the pair compares the nets under it. λ_L needs noise, so the arm does too.
fn loop_motion(name: &str, net: &str) -> Arm {
    Arm {
        name: name.to_string(),
        sets: vec![
            ("net", net.to_string()),
            ("infadp.loop_noise_penalty", "1".into()),
            ("infadp.loop_motion_penalty", "1".into()),
        ],
        applies: Applies::NoisyInfadp,
    }
}

/// One arm per (task, net), named `<task>-<net>`, each with `extra` overrides.
pub(super) fn tasks_x_nets(tasks: &[Task], extra: &[(&'static str, &str)]) -> Vec<Arm> {
    let mut arms = Vec::new();
    for t in tasks {
        for n in PAPER_NETS {
            let mut sets = vec![
                ("env", t.name().to_string()),
                ("net", n.as_str().to_string()),
            ];
            sets.extend(extra.iter().map(|(k, v)| (*k, v.to_string())));
            arms.push(Arm {
                name: format!("{}-{n}", t.name()),
                sets,
                applies: Applies::Always,
            });
        }
    }
    arms
}

/// One arm of an ablation: its name (the run directories' prefix), scenario overrides, and
/// the grid cells it has a run in.
#[derive(Debug, Clone, PartialEq)]
pub struct Arm {
    pub name: String,
    pub sets: Vec<(&'static str, String)>,
    pub applies: Applies,
}

impl Arm {
    pub(super) fn new(name: &str, sets: &[(&'static str, &str)]) -> Arm {
        Arm {
            name: name.to_string(),
            sets: sets.iter().map(|(k, v)| (*k, v.to_string())).collect(),
            applies: Applies::Always,
        }
    }
}

/// Where an arm's method exists: a grid plans the arm only in the cells (task, noise level)
/// whose run, before the arm's own settings, satisfies this.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Applies {
    /// Every cell.
    Always,
    /// A task trained with INFADP, at a noise level above 0: INFADP's loop noise penalty
    /// (src/algos/infadp/twin.rs) compares the rollout with a noise-free twin, so it needs
    /// INFADP's model and noise to respond to.
    NoisyInfadp,
}

impl Applies {
    /// Whether a run with the settings `base` (the cell's, before the arm's) can take the arm.
    pub fn to(self, base: &Scenario) -> bool {
        match self {
            Applies::Always => true,
            Applies::NoisyInfadp => base.algo() == AlgoKind::Infadp && base.noise.level > 0.0,
        }
    }

    /// What a cell that cannot take the arm lacks, for the error when no cell can.
    pub(super) fn needs(self) -> &'static str {
        match self {
            Applies::Always => "nothing",
            Applies::NoisyInfadp => "a task trained with INFADP and a noise level above 0",
        }
    }
}
