//! DSAC-T, SAC and TD3: the loss formulas against hand-computed values on 2-sample batches,
//! the update schedule, a smoke run of every algorithm with every network through the binary,
//! `smode eval` on a DSAC-T run, and learning tests on InvertedPendulum that can fail.

mod common;
use common::smode;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor, Var};
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use smode::algos::dsac::{self, Dsac, DsacConfig};
use smode::algos::offpolicy::tanh_gauss;
use smode::algos::replay::Replay;
use smode::algos::{sac, td3};
use smode::nets::NetsConfig;
use smode::params::vars_with_prefix;

fn t2(rows: &[[f64; 2]]) -> Tensor {
    let v: Vec<f64> = rows.iter().flatten().copied().collect();
    Tensor::from_vec(v, (rows.len(), 2), &Device::Cpu).unwrap()
}

fn t1(v: &[f64]) -> Tensor {
    Tensor::from_vec(v.to_vec(), v.len(), &Device::Cpu).unwrap()
}

fn vals(t: &Tensor) -> Vec<f64> {
    t.flatten_all()
        .unwrap()
        .to_dtype(DType::F64)
        .unwrap()
        .to_vec1::<f64>()
        .unwrap()
}

fn close(got: &[f64], want: &[f64], tol: f64, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!((g - w).abs() <= tol, "{what}[{i}]: got {g}, want {w}");
    }
}

// The shared 2-sample batch: rewards, dones, next-state values of the two target critics
// ([critic][sample]), their samples z', the target policy's log-probabilities.
const GAMMA: f64 = 0.9;
const ALPHA: f64 = 0.2;

fn batch() -> (Tensor, Tensor, Tensor, Tensor, Tensor) {
    let rew = t1(&[1.0, -1.0]);
    let done = t1(&[0.0, 1.0]);
    let q_next = t2(&[[1.0, 3.0], [2.0, 0.5]]);
    let z_next = t2(&[[1.5, 2.5], [2.2, 0.1]]);
    let logp_next = t1(&[0.5, -0.2]);
    (rew, done, q_next, z_next, logp_next)
}

#[test]
fn dsac_targets_take_the_min_mean_critic_for_both() {
    let (rew, done, q_next, z_next, logp_next) = batch();
    let (y_q, y_z) =
        dsac::targets(&rew, &done, GAMMA, &q_next, &z_next, &logp_next, ALPHA).unwrap();
    // Sample 0: critic 1 has the smaller mean (1 < 2): Q' = 1, z' = 1.5 (critic 1's sample).
    //   y_q = 1 + 0.9 (1 − 0.2·0.5) = 1.81,  y_z = 1 + 0.9 (1.5 − 0.1) = 2.26.
    // Sample 1: terminal, both targets are the reward −1.
    close(&vals(&y_q), &[1.81, -1.0], 1e-12, "y_q");
    close(&vals(&y_z), &[2.26, -1.0], 1e-12, "y_z");
    // Sample 1 not terminal: critic 2 (0.5 < 3) supplies Q' = 0.5 and z' = 0.1.
    let (y_q, y_z) = dsac::targets(
        &rew,
        &t1(&[0.0, 0.0]),
        GAMMA,
        &q_next,
        &z_next,
        &logp_next,
        ALPHA,
    )
    .unwrap();
    // y = −1 + 0.9 (0.5 + 0.04) = −0.514; −1 + 0.9 (0.1 + 0.04) = −0.874.
    close(&vals(&y_q), &[1.81, -0.514], 1e-12, "y_q");
    close(&vals(&y_z), &[2.26, -0.874], 1e-12, "y_z");
}

#[test]
fn dsac_target_clip_is_three_running_sigmas_per_critic() {
    let q = t2(&[[1.0, 0.0], [2.0, -0.5]]);
    let y_z = t1(&[2.26, -1.0]);
    let y_b = dsac::clip_target(&q, &y_z, [0.2, 1.0], 3.0).unwrap();
    // Critic 1: bound 0.6; y_z − Q = [1.26, −1] → [0.6, −0.6]; y_b = [1.6, −0.6].
    // Critic 2: bound 3;   y_z − Q = [0.26, −0.5] unclipped; y_b = y_z.
    close(&vals(&y_b), &[1.6, -0.6, 2.26, -1.0], 1e-12, "y_b");
}

#[test]
fn dsac_critic_loss_has_the_variance_adjusted_gradient() {
    let qv = Var::from_tensor(&t2(&[[1.0, 0.0], [2.0, -0.5]])).unwrap();
    let sv = Var::from_tensor(&t2(&[[0.5, 1.0], [2.0, 0.1]])).unwrap();
    let y_q = t1(&[1.81, -1.0]);
    let y_b = t2(&[[1.6, -0.6], [2.26, -1.0]]);
    let sigma_bar = [0.2, 1.0];
    let eps = 0.1;
    let loss =
        dsac::critic_loss(qv.as_tensor(), sv.as_tensor(), &y_q, &y_b, sigma_bar, eps).unwrap();
    let grads = loss.backward().unwrap();
    let gq = vals(grads.get(qv.as_tensor()).unwrap());
    let gs = vals(grads.get(sv.as_tensor()).unwrap());

    // By hand, entry (critic 1, sample 0): scale σ̄² + ε = 0.14, B = 2,
    //   ∂L/∂Q = −0.14/2 · (1.81 − 1)/(0.25 + 0.1) = −0.162,
    //   ∂L/∂σ = −0.14/2 · ((1 − 1.6)² − 0.25)/(0.125 + 0.1) = −0.07 · 0.11/0.225.
    assert!((gq[0] + 0.162).abs() < 1e-12, "dL/dQ[0,0] = {}", gq[0]);
    assert!(
        (gs[0] + 0.07 * 0.11 / 0.225).abs() < 1e-12,
        "dL/dσ[0,0] = {}",
        gs[0]
    );
    // Every entry, and the loss value, from the formula written out in f64.
    let q = [[1.0, 0.0], [2.0, -0.5]];
    let s = [[0.5, 1.0], [2.0, 0.1]];
    let yq = [1.81, -1.0];
    let yb = [[1.6, -0.6], [2.26, -1.0]];
    let (mut want_gq, mut want_gs, mut want_loss) = (vec![], vec![], 0.0);
    for i in 0..2 {
        let scale = sigma_bar[i] * sigma_bar[i] + eps;
        for j in 0..2 {
            let a = (yq[j] - q[i][j]) / (s[i][j] * s[i][j] + eps);
            let b = ((q[i][j] - yb[i][j]).powi(2) - s[i][j] * s[i][j]) / (s[i][j].powi(3) + eps);
            want_gq.push(-scale * a / 2.0);
            want_gs.push(-scale * b / 2.0);
            want_loss += scale * (-a * q[i][j] - b * s[i][j]) / 2.0;
        }
    }
    close(&gq, &want_gq, 1e-12, "dL/dQ");
    close(&gs, &want_gs, 1e-12, "dL/dσ");
    close(&vals(&loss), &[want_loss], 1e-12, "loss");
}

#[test]
fn dsac_running_sigma_starts_at_the_first_batch_mean() {
    assert_eq!(dsac::running_sigma(None, [0.3, 0.7], 0.005), [0.3, 0.7]);
    let s = dsac::running_sigma(Some([1.0, 2.0]), [3.0, 0.0], 0.1);
    close(&s, &[1.2, 1.8], 1e-12, "σ̄");
}

#[test]
fn tanh_gauss_log_prob_matches_the_formula() {
    let params = Tensor::from_vec(vec![0.3, -0.4, -0.5, 0.2], (1, 4), &Device::Cpu).unwrap();
    let eps = Tensor::from_vec(vec![0.7, -1.2], (1, 2), &Device::Cpu).unwrap();
    let (a, logp) = tanh_gauss(&params, &eps).unwrap();
    let mut want_a = vec![];
    let mut want_logp = 0.0;
    for (m, ls, e) in [(0.3f64, -0.5f64, 0.7f64), (-0.4, 0.2, -1.2)] {
        let u = m + ls.exp() * e;
        let t = u.tanh();
        want_a.push(t);
        want_logp +=
            -0.5 * e * e - ls - 0.5 * (2.0 * std::f64::consts::PI).ln() - (1.0 + 1e-6 - t * t).ln();
    }
    close(&vals(&a), &want_a, 1e-12, "action");
    close(&vals(&logp), &[want_logp], 1e-12, "log π");
}

#[test]
fn sac_target_and_twin_loss() {
    let (rew, done, q_next, _, logp_next) = batch();
    let y = sac::soft_target(&rew, &done, GAMMA, &q_next, &logp_next, ALPHA).unwrap();
    // min_j Q' = [1, 0.5]; y = [1 + 0.9 (1 − 0.1), −1].
    close(&vals(&y), &[1.81, -1.0], 1e-12, "y");
    let q = t2(&[[1.0, 0.0], [2.0, -0.5]]);
    let l = sac::twin_mse(&q, &y).unwrap();
    // ((1 − 1.81)² + 1²)/2 + ((2 − 1.81)² + 0.5²)/2 = 0.82805 + 0.14305.
    close(&vals(&l), &[0.9711], 1e-12, "L_Q");
}

#[test]
fn td3_smoothing_and_target() {
    let a = t2(&[[0.9, -0.2]]);
    let e = t2(&[[2.0, -4.0]]);
    // noise 0.2·ε = [0.4, −0.8] → clip ±0.5 → [0.4, −0.5]; a' = clip([1.3, −0.7], ±1).
    let s = td3::smoothed_action(&a, &e, 0.2, 0.5).unwrap();
    close(&vals(&s), &[1.0, -0.7], 1e-12, "a'");
    let (rew, done, q_next, _, _) = batch();
    let y = td3::td_target(&rew, &done, GAMMA, &q_next).unwrap();
    close(&vals(&y), &[1.9, -1.0], 1e-12, "y");
}

fn snapshot(vars: &candle_nn::VarMap, prefix: &str) -> Vec<f64> {
    vars_with_prefix(vars, prefix)
        .iter()
        .flat_map(|(_, v)| vals(v.as_tensor()))
        .collect()
}

#[test]
fn dsac_steps_the_actor_and_targets_every_second_update() {
    let cfg = DsacConfig {
        critic_hidden: vec![8],
        ..DsacConfig::default()
    };
    let mut nets = NetsConfig::default();
    nets.mlp.hidden = vec![8];
    let mut agent = Dsac::new(&cfg, "mlp".parse().unwrap(), &nets, 3, 2, 1, 2).unwrap();
    let mut replay = Replay::new(16, 3, 2, 0);
    for i in 0..8 {
        let x = i as f64 / 8.0;
        replay.push(&[x, -x, 0.5], &[], &[0.1, -0.2], x, &[x, x, 0.0], i == 7);
    }
    let mut rng = ChaCha12Rng::seed_from_u64(0);
    let mut last = (
        snapshot(&agent.vars, "actor."),
        snapshot(&agent.vars, "critic."),
        snapshot(&agent.vars, "critic_target."),
        snapshot(&agent.vars, "actor_target."),
    );
    for it in 0..4 {
        let m = agent.update(&replay.sample(4, &mut rng).unwrap()).unwrap();
        let now = (
            snapshot(&agent.vars, "actor."),
            snapshot(&agent.vars, "critic."),
            snapshot(&agent.vars, "critic_target."),
            snapshot(&agent.vars, "actor_target."),
        );
        let policy_step = it % 2 == 0;
        assert_ne!(now.1, last.1, "critic steps every update ({it})");
        assert_eq!(now.0 != last.0, policy_step, "actor step at update {it}");
        assert_eq!(now.2 != last.2, policy_step, "critic target at update {it}");
        assert_eq!(now.3 != last.3, policy_step, "actor target at update {it}");
        assert_eq!(
            m.actor_loss.is_nan(),
            !policy_step,
            "actor_loss metric at {it}"
        );
        last = now;
    }
    // σ̄ is a running mean of positive stds.
    let sb = agent.sigma_bar().unwrap();
    assert!(sb[0] > 0.0 && sb[1] > 0.0, "{sb:?}");
}

// ---------------------------------------------------------------------------------------------
// Through the binary
// ---------------------------------------------------------------------------------------------

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read_csv(path: &Path) -> (Vec<String>, Vec<BTreeMap<String, String>>) {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let h: Vec<String> = r.headers().unwrap().iter().map(str::to_string).collect();
    let rows = r
        .records()
        .map(|rec| {
            h.iter()
                .cloned()
                .zip(rec.unwrap().iter().map(str::to_string))
                .collect()
        })
        .collect();
    (h, rows)
}

fn num(row: &BTreeMap<String, String>, k: &str) -> f64 {
    row[k]
        .parse()
        .unwrap_or_else(|_| panic!("column {k} = {:?}", row[k]))
}

fn train(args: &[&str], cwd: &Path) -> String {
    let o = smode(args, cwd);
    assert!(
        o.status.success(),
        "smode {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Every algorithm with every network: 400 Walker2d steps (scenarios/ci-smoke-walker2d.yaml),
/// evaluated at 200 and 400; progress.csv has the algorithm's columns and both checkpoints exist.
#[test]
fn smoke_every_algorithm_with_every_net() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("runs");
    let scen = root().join("scenarios/ci-smoke-walker2d.yaml");
    let metric = [("dsac", "sigma_bar1"), ("sac", "alpha"), ("td3", "q_mean")];
    for (algo, col) in metric {
        for &kind in <smode::nets::NetKind as smode::kind::Kind>::all() {
            let net = kind.as_str();
            let name = format!("{algo}-{net}");
            train(
                &[
                    "train",
                    "--scenario",
                    scen.to_str().unwrap(),
                    "--algo",
                    algo,
                    "--net",
                    net,
                    "--quiet",
                    "--out",
                    out.to_str().unwrap(),
                    "--name",
                    &name,
                ],
                tmp.path(),
            );
            let dir = out.join(&name);
            let (header, rows) = read_csv(&dir.join("progress.csv"));
            assert!(header.iter().any(|h| h == col), "{name}: {header:?}");
            assert!(header.iter().any(|h| h == "critic_loss"), "{name}");
            assert_eq!(rows.len(), 2, "{name}: two evaluations");
            assert_eq!(num(&rows[1], "step"), 400.0);
            assert!(num(&rows[1], "updates") > 0.0, "{name}: no update ran");
            assert!(num(&rows[1], col).is_finite(), "{name}: {col}");
            assert!(num(&rows[1], "eval_tar").is_finite(), "{name}");
            // Nets with an ODE state also log the memoryless evaluation; the others do not.
            let stateful = kind.has_ode_state();
            assert_eq!(
                header.iter().any(|h| h == "eval_tar_stateless"),
                stateful,
                "{name}: {header:?}"
            );
            if stateful {
                assert!(num(&rows[1], "eval_tar_stateless").is_finite(), "{name}");
            }
            for ck in ["last", "best"] {
                let p = dir.join(format!("checkpoints/{ck}.safetensors"));
                let l = smode::checkpoint::load(&p).unwrap();
                assert_eq!(l.meta["algo"], algo);
                assert_eq!(l.meta["net"], net);
                assert!(l.tensors.contains_key("opt.critic.step"), "{name}");
            }
        }
    }
    // `smode eval` on a DSAC-T run: the Gaussian head's mean action, the trainer's evaluation
    // seeds, one episode, so it reproduces the last progress row exactly.
    let dir = out.join("dsac-smode");
    let (_, rows) = read_csv(&dir.join("progress.csv"));
    train(
        &[
            "eval",
            "--run",
            dir.to_str().unwrap(),
            "--episodes",
            "1",
            "--quiet",
        ],
        tmp.path(),
    );
    let (_, ev) = read_csv(&dir.join("eval/gaussian-0/eval.csv"));
    let (a, b) = (num(&ev[0], "tar_mean"), num(&rows[1], "eval_tar"));
    assert!((a - b).abs() < 1e-9, "smode eval {a} vs training eval {b}");
    // `--stateless` zeroes SmODE's ODE state at every step: the same weights act differently,
    // and the result lands beside the carried-state one instead of over it.
    train(
        &[
            "eval",
            "--run",
            dir.to_str().unwrap(),
            "--episodes",
            "1",
            "--stateless",
            "--quiet",
        ],
        tmp.path(),
    );
    let (_, st) = read_csv(&dir.join("eval/gaussian-0-stateless/eval.csv"));
    let (_, ev2) = read_csv(&dir.join("eval/gaussian-0/eval.csv"));
    assert_eq!(
        num(&ev2[0], "tar_mean"),
        a,
        "the carried-state result was overwritten"
    );
    let s = num(&st[0], "tar_mean");
    assert!(
        s.is_finite() && (s - a).abs() > 1e-9,
        "stateless {s} vs carried {a}"
    );
    // ... and it is the training loop's stateless column, episode for episode.
    let t = num(&rows[1], "eval_tar_stateless");
    assert!(
        (s - t).abs() < 1e-9,
        "eval --stateless {s} vs progress.csv {t}"
    );
}

/// A SmODE actor driven into a shutdown on purpose (eq. 16's λ at 1e3, where the penalty
/// outweighs the actor loss and closes the synapses within a few hundred updates) is warned of
/// once, naming the setting to change, also under --quiet; the same run at λ = 0 stays quiet.
/// progress.csv records the observation sensitivity the warning reads.
#[test]
fn an_actor_that_stops_reading_its_observation_is_warned_of_once() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("runs");
    let scen = root().join("scenarios/ci-smoke-walker2d.yaml");
    let run = |lambda: &str, name: &str| {
        let l1 = format!("nets.smode.lambda1={lambda}");
        let l2 = format!("nets.smode.lambda2={lambda}");
        let args = [
            "--quiet",
            "--out",
            out.to_str().unwrap(),
            "train",
            "--scenario",
            scen.to_str().unwrap(),
            "--net",
            "smode",
            "--steps",
            "3000",
            "--set",
            "dsac.env_steps_per_update=1",
            "--set",
            "eval.interval=500",
            "--set",
            "eval.episodes=2",
            "--set",
            &l1,
            "--set",
            &l2,
            "--name",
            name,
        ];
        let o = smode(&args, tmp.path());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (header, rows) = read_csv(&out.join(name).join("progress.csv"));
        assert!(
            header.iter().any(|h| h == "eval_obs_sensitivity"),
            "{header:?}"
        );
        let s: Vec<f64> = rows
            .iter()
            .map(|r| num(r, "eval_obs_sensitivity"))
            .collect();
        (String::from_utf8_lossy(&o.stderr).into_owned(), s)
    };
    let (stderr, s) = run("1e3", "absurd");
    let warnings: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("stopped reading its observation"))
        .collect();
    assert_eq!(warnings.len(), 1, "stderr: {stderr}");
    assert!(
        warnings[0].contains("nets.smode.lambda1") && warnings[0].contains("eval_obs_sensitivity"),
        "{}",
        warnings[0]
    );
    assert!(*s.last().unwrap() < 1e-5, "sensitivity {s:?}");
    let (stderr, s) = run("0", "unpenalised");
    assert!(
        !stderr.contains("stopped reading"),
        "λ = 0 warned: {stderr} (sensitivity {s:?})"
    );
    assert!(s.iter().all(|&v| v > 1e-5), "sensitivity {s:?}");
}

/// `smode train --env walker2d --net smode` starts from scenarios/walker2d-dsac.yaml.
#[test]
fn walker2d_builtin_scenario_is_the_paper_dsac_setup() {
    let sc = smode::scenario::Scenario::load(
        None,
        &[
            ("env".into(), "walker2d".into()),
            ("net".into(), "smode".into()),
        ],
    )
    .unwrap();
    assert_eq!(sc.algo(), smode::algos::AlgoKind::Dsac);
    assert_eq!(sc.dsac.initial_alpha, 0.27);
    // 1M updates within the 1M environment steps (docs/algorithms.md).
    assert_eq!(
        (sc.steps, sc.dsac.loop_.env_steps_per_update),
        (1_000_000, 1)
    );
    assert_eq!(sc.dsac.critic_hidden, vec![256, 256, 256]);
    assert_eq!(sc.nets.smode.neurons, vec![10, 6, 6]);
    assert_eq!(sc.nets.smode.input_hidden, vec![256, 256, 256]);
    assert_eq!((sc.nets.smode.lambda1, sc.nets.smode.lambda2), (1e-2, 1e-2));

    // Table 10's literal ratio: 1M iterations of 8 environment steps and one update, over the
    // same built-in settings.
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join("walker2d-dsac-table10.yaml");
    let t10 = smode::scenario::Scenario::load(Some(&path), &[]).unwrap();
    assert_eq!(
        (t10.steps, t10.dsac.loop_.env_steps_per_update),
        (8_000_000, 8)
    );
    assert_eq!(t10.eval.interval, 20_000);
    assert_eq!(t10.nets.smode.neurons, sc.nets.smode.neurons);
    assert_eq!(t10.dsac.actor_lr, sc.dsac.actor_lr);
}

#[test]
fn bad_offpolicy_settings_name_the_key() {
    for (k, v, msg) in [
        ("dsac.batch_size", "0", "dsac.batch_size must be"),
        ("dsac.tau", ".nan", "dsac.tau must be"),
        ("dsac.initial_alpha", "-1", "dsac.initial_alpha must be"),
        ("dsac.policy_delay", "0", "dsac.policy_delay must be"),
        ("sac.critic_lr", "0", "sac.critic_lr must be"),
        ("sac.critic_hidden", "[0]", "sac.critic_hidden sizes"),
        ("td3.noise_clip", "-0.5", "td3.noise_clip must be"),
        (
            "td3.env_steps_per_update",
            "0",
            "td3.env_steps_per_update must be",
        ),
        ("dsac.no_such_key", "1", "unknown field"),
    ] {
        let e = smode::scenario::Scenario::load(
            None,
            &[("env".into(), "walker2d".into()), (k.into(), v.into())],
        )
        .err()
        .unwrap_or_else(|| panic!("{k}={v} accepted"));
        assert!(e.to_string().contains(msg), "{k}={v}: {e}");
    }
}

/// A learning test that can fail: SAC/DSAC-T + MLP on InvertedPendulum (random policy: about
/// 5) must reach an evaluation TAR of at least 500 within 16 000 environment steps. With the
/// papers' 3e-4 learning rates InvertedPendulum plateaus near 100 for the first 20 000 steps, so
/// the test uses 1e-3 (measured: TAR 1000 at 10 000–14 000 steps for seeds 0–2, ~25–40 s in
/// the dev profile).
fn learns(algo: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("runs");
    let s = |k: &str, v: &str| format!("{algo}.{k}={v}");
    let sets = [
        s("actor_lr", "1e-3"),
        s("critic_lr", "1e-3"),
        s("alpha_lr", "1e-3"),
        s("critic_hidden", "[64, 64]"),
        s("batch_size", "128"),
        s("buffer_size", "100000"),
        s("warmup_steps", "1000"),
        s("random_steps", "1000"),
        s("env_steps_per_update", "1"),
        "nets.mlp.hidden=[64, 64]".into(),
        "nets.mlp.activation=relu".into(),
        "eval.interval=2000".into(),
        "eval.episodes=3".into(),
    ];
    let mut args = vec![
        "train",
        "--env",
        "inverted-pendulum",
        "--net",
        "mlp",
        "--algo",
        algo,
        "--steps",
        "16000",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--name",
        "ip",
    ];
    for x in &sets {
        args.extend(["--set", x.as_str()]);
    }
    train(&args, tmp.path());
    let (_, rows) = read_csv(&out.join("ip/progress.csv"));
    let first = num(&rows[0], "eval_tar");
    let best = rows
        .iter()
        .map(|r| num(r, "eval_tar"))
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(
        best >= 500.0,
        "{algo}: best eval TAR {best} (first {first}); rows: {:?}",
        rows.iter().map(|r| num(r, "eval_tar")).collect::<Vec<_>>()
    );
}

#[test]
#[ignore = "slow tier: 16k-step SAC learning run, ~1 min"]
fn sac_learns_inverted_pendulum() {
    learns("sac");
}

#[test]
#[ignore = "slow tier: 16k-step DSAC-T learning run, ~40 s"]
fn dsac_learns_inverted_pendulum() {
    learns("dsac");
}
