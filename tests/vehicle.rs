//! The vehicle tracking task (src/envs/vehicle.rs): one model step against values computed here
//! from the documented equations, the env against its differentiable model over random
//! rollouts, MPC against a hand-tuned controller on the double lane change, and a short INFADP
//! training run through the binary.

use std::f64::consts::PI;
use std::path::PathBuf;
use std::process::Command;

use candle_core::{DType, Device, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha12Rng;
use smode::control::mpc::{Controller, Mpc, MpcConfig, evaluate_controller, evaluate_mpc};
use smode::envs::vehicle::{RefPath, Vehicle, VehicleConfig, VehicleModel};
use smode::envs::{Env, Model, make_env, make_model};
use smode::scenario::EnvConfig;

fn vals(t: &Tensor) -> Vec<f64> {
    t.flatten_all()
        .unwrap()
        .to_dtype(DType::F64)
        .unwrap()
        .to_vec1::<f64>()
        .unwrap()
}

fn row(v: &[f64], dtype: DType) -> Tensor {
    Tensor::from_vec(v.to_vec(), (1, v.len()), &Device::Cpu)
        .unwrap()
        .to_dtype(dtype)
        .unwrap()
}

fn env_cfg(v: VehicleConfig) -> EnvConfig {
    EnvConfig {
        vehicle: Some(v),
        ..EnvConfig::default()
    }
}

/// One step from a state on the first lane-change ramp, by hand from the module's equations.
#[test]
fn one_step_matches_hand_computation() {
    let (x, y, phi, u, v, w, t) = (29.0, 0.6, 0.1, 5.2, 0.2, 0.05, 6.0);
    let action = [0.3, -0.5];
    // Parameters as documented (GOPS VehicleDynamicsData), Δt = 0.1.
    let (kf, kr, lf, lr, m, iz, dt) = (-128915.5, -85943.6, 1.06, 1.85, 1412.0, 1536.7, 0.1);
    let steer = 0.3 * PI / 6.0;
    let accel = -0.5 * 3.0;
    // Reference at t = 6 on the DLC (constant 5 m/s): y_r on the 5–9 s ramp, φ_r from the
    // 1 ms finite difference (both points on the ramp: slope 3.5/4 m/s over 5 m/s).
    let xr = 5.0 * t;
    let yr = 3.5 * (t - 5.0) / 4.0;
    let phir = f64::atan2(3.5 / 4.0 * 0.001, 5.0 * 0.001);
    let ur = 5.0;
    let reward = -(0.04 * (x - xr) * (x - xr)
        + 0.04 * (y - yr) * (y - yr)
        + 0.02 * (phi - phir) * (phi - phir)
        + 0.02 * (u - ur) * (u - ur)
        + 0.01 * w * w
        + 0.01 * steer * steer
        + 0.01 * accel * accel);
    let expect = [
        x + dt * (u * phi.cos() - v * phi.sin()),
        y + dt * (u * phi.sin() + v * phi.cos()),
        phi + dt * w,
        u + dt * accel,
        (m * u * v + dt * (lf * kf - lr * kr) * w - dt * kf * steer * u - dt * m * u * u * w)
            / (m * u - dt * (kf + kr)),
        (iz * u * w + dt * (lf * kf - lr * kr) * v - dt * lf * kf * steer * u)
            / (iz * u - dt * (lf * lf * kf + lr * lr * kr)),
        t + dt,
    ];
    // A few numbers written out, so a change of formula shows up even if both sides moved.
    assert!((expect[0] - 29.515405).abs() < 1e-6, "{}", expect[0]);
    assert!((reward - -0.066704).abs() < 1e-6, "{reward}");

    let cfg = VehicleConfig::default();
    let model = VehicleModel::new(cfg.clone());
    let s = [x, y, phi, u, v, w, t];
    let st = model
        .step(&row(&s, DType::F64), &row(&action, DType::F64))
        .unwrap();
    let next = vals(&st.state);
    for i in 0..7 {
        assert!(
            (next[i] - expect[i]).abs() < 1e-12,
            "state[{i}]: model {} hand {}",
            next[i],
            expect[i]
        );
    }
    assert!((vals(&st.reward)[0] - reward).abs() < 1e-12);
    assert_eq!(vals(&st.done)[0], 0.0);

    let mut env = Vehicle::new(cfg.clone());
    env.set_state(s);
    let es = env.step(&action).unwrap();
    assert!((es.reward - reward).abs() < 1e-12);
    assert_eq!(env.true_state().len(), expect.len());
    for (got, want) in env.true_state().iter().zip(&expect) {
        assert!((got - want).abs() < 1e-12);
    }
    // Observation of the new state: the current reference point in the ego frame, then v, ω.
    let [x2, y2, phi2, u2, v2, w2, t2] = expect;
    let (xr2, yr2) = (5.0 * t2, 3.5 * (t2 - 5.0) / 4.0);
    let dx = (xr2 - x2) * phi2.cos() + (yr2 - y2) * phi2.sin();
    let dy = -(xr2 - x2) * phi2.sin() + (yr2 - y2) * phi2.cos();
    let o = &es.obs;
    assert_eq!(o.len(), 46);
    assert!((o[0] - dx).abs() < 1e-12 && (o[1] - dy).abs() < 1e-12);
    assert!((o[2] - (phir - phi2)).abs() < 1e-12 && (o[3] - (ur - u2)).abs() < 1e-12);
    assert!((o[4] - v2).abs() < 1e-12 && (o[5] - w2).abs() < 1e-12);
    // Preview point 10 (t + 1 s, still on the ramp).
    let t10 = t2 + 10.0 * dt;
    let (xr10, yr10) = (5.0 * t10, 3.5 * (t10 - 5.0) / 4.0);
    let dy10 = -(xr10 - x2) * phi2.sin() + (yr10 - y2) * phi2.cos();
    assert!((o[6 + 4 * 9 + 1] - dy10).abs() < 1e-9);
    let mo = vals(&model.observe(&st.state).unwrap());
    for (a, b) in mo.iter().zip(o) {
        assert!((a - b).abs() < 1e-12);
    }
}

/// Termination: off the track by more than 2 m laterally ends the episode with an extra −100.
#[test]
fn off_track_terminates_with_penalty() {
    let cfg = VehicleConfig::default();
    let model = VehicleModel::new(cfg.clone());
    let mut env = Vehicle::new(cfg.clone());
    // 1.99 m to the side of the reference at t = 0 (y_r = 0), drifting outwards.
    let s = [0.0, 1.99, 0.3, 5.0, 0.0, 0.0, 0.0];
    env.set_state(s);
    let st = env.step(&[0.0, 0.0]).unwrap();
    assert!(st.terminated && !st.truncated);
    let r0 = cfg.reward(s, 0.0, 0.0);
    assert!((st.reward - (r0 - 100.0)).abs() < 1e-12);
    let ms = model
        .step(&row(&s, DType::F64), &row(&[0.0, 0.0], DType::F64))
        .unwrap();
    assert_eq!(vals(&ms.done)[0], 1.0);
    assert!((vals(&ms.reward)[0] - st.reward).abs() < 1e-12);
    // 200 steps on the reference: truncated, not terminated.
    let mut env = Vehicle::new(cfg);
    let mut rng = ChaCha12Rng::seed_from_u64(0);
    env.reset(&mut rng);
    env.set_state([0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0]);
    let mut last = None;
    for _ in 0..200 {
        last = Some(env.step(&[0.0, 0.0]).unwrap());
        if last.as_ref().unwrap().terminated {
            break;
        }
    }
    // Driving straight leaves the lane change (3.5 m > 2 m) before 200 steps.
    assert!(last.unwrap().terminated);
}

/// Env and model agree over random rollouts of both tasks: f64 to 1e-6 (they match to ~1e-12),
/// f32 within 1e-3 relative (the f32 model rounds positions of up to ~200 m).
#[test]
fn env_and_model_agree_on_random_rollouts() {
    let mut rng = ChaCha12Rng::seed_from_u64(7);
    for path in [RefPath::DoubleLaneChange, RefPath::Sine] {
        let cfg = VehicleConfig {
            path,
            ..VehicleConfig::default()
        };
        let model = VehicleModel::new(cfg.clone());
        let mut env = Vehicle::new(cfg.clone());
        let (mut states, mut actions, mut steps) = (vec![], vec![], vec![]);
        for _ in 0..20 {
            env.reset(&mut rng);
            for _ in 0..60 {
                // Some actions outside [−1, 1], which both sides clip.
                let a = vec![rng.random_range(-1.3..1.3), rng.random_range(-1.3..1.3)];
                states.push(env.true_state());
                let st = env.step(&a).unwrap();
                actions.push(a);
                steps.push((st, env.true_state()));
                if steps.last().unwrap().0.terminated {
                    break;
                }
            }
        }
        let n = states.len();
        assert!(n > 300);
        assert!(steps.iter().any(|(s, _)| s.terminated), "no terminal step");
        for dtype in [DType::F64, DType::F32] {
            let s = Tensor::from_vec(states.concat(), (n, 7), &Device::Cpu)
                .unwrap()
                .to_dtype(dtype)
                .unwrap();
            let a = Tensor::from_vec(actions.concat(), (n, 2), &Device::Cpu)
                .unwrap()
                .to_dtype(dtype)
                .unwrap();
            let ms = model.step(&s, &a).unwrap();
            let (next, rew, done) = (vals(&ms.state), vals(&ms.reward), vals(&ms.done));
            let obs = vals(&model.observe(&ms.state).unwrap());
            let close = |a: f64, b: f64| match dtype {
                DType::F64 => (a - b).abs() < 1e-6,
                _ => (a - b).abs() < 1e-3 * (1.0 + b.abs()),
            };
            for (i, (st, ns)) in steps.iter().enumerate() {
                for k in 0..7 {
                    assert!(
                        close(next[i * 7 + k], ns[k]),
                        "{dtype:?} {path:?} sample {i} state[{k}]: {} vs {}",
                        next[i * 7 + k],
                        ns[k]
                    );
                }
                assert!(
                    close(rew[i], st.reward),
                    "{dtype:?} {path:?} reward {i}: {} vs {}",
                    rew[i],
                    st.reward
                );
                if dtype == DType::F64 {
                    assert_eq!(done[i] == 1.0, st.terminated, "done {i}");
                }
                for k in 0..46 {
                    assert!(
                        close(obs[i * 46 + k], st.obs[k]),
                        "{dtype:?} {path:?} obs {i}[{k}]: {} vs {}",
                        obs[i * 46 + k],
                        st.obs[k]
                    );
                }
            }
        }
    }
}

/// The model is differentiable in the action: autodiff matches central differences.
#[test]
fn model_gradient_matches_finite_differences() {
    let model = VehicleModel::new(VehicleConfig::default());
    let s = row(&[30.0, 0.9, 0.15, 5.3, 0.1, -0.05, 6.2], DType::F64);
    let f = |a: &Tensor| -> Tensor {
        let st = model.step(&s, a).unwrap();
        let st2 = model.step(&st.state, a).unwrap();
        let o = model.observe(&st2.state).unwrap();
        ((st.reward + st2.reward).unwrap().sum_all().unwrap() + o.sqr().unwrap().sum_all().unwrap())
            .unwrap()
    };
    let a0 = [0.2, -0.4];
    let var = Var::from_tensor(&row(&a0, DType::F64)).unwrap();
    let g = vals(
        f(var.as_tensor())
            .backward()
            .unwrap()
            .get(var.as_tensor())
            .unwrap(),
    );
    for k in 0..2 {
        let e = 1e-6;
        let (mut p, mut m) = (a0, a0);
        p[k] += e;
        m[k] -= e;
        let fd =
            (vals(&f(&row(&p, DType::F64)))[0] - vals(&f(&row(&m, DType::F64)))[0]) / (2.0 * e);
        assert!(
            (fd - g[k]).abs() < 1e-5 * (1.0 + fd.abs()),
            "d/da[{k}]: autodiff {} fd {fd}",
            g[k]
        );
        assert!(g[k].abs() > 1e-6);
    }
}

/// A hand-tuned tracker on the observation: steer toward the reference a few preview points
/// ahead (lateral and heading error), speed on the speed error. Gains tuned by hand on
/// vehicle-dlc.
struct HandTuned;

impl Controller for HandTuned {
    fn reset(&mut self) {}
    fn act(&mut self, _s: &[f64], o: &[f64]) -> smode::Result<Vec<f64>> {
        let k = 5; // preview point 5 (0.5 s ahead)
        let (dy, dphi) = (o[6 + 4 * (k - 1) + 1], o[6 + 4 * (k - 1) + 2]);
        let steer = 0.35 * dy + 0.8 * dphi - 0.1 * o[5];
        let accel = 0.5 * o[3];
        Ok(vec![steer.clamp(-1.0, 1.0), accel.clamp(-1.0, 1.0)])
    }
}

fn dlc_from_start() -> EnvConfig {
    // The whole manoeuvre: reference time 0 (lane changes at 5–9 s and 14–18 s of the 20 s).
    env_cfg(VehicleConfig {
        ref_time_low: 0.0,
        ref_time_high: 0.0,
        ..VehicleConfig::default()
    })
}

/// MPC tracks the double lane change noise-free: every episode runs its 200 steps, the TAR beats
/// the hand-tuned tracker's on the same initial states, and the lateral error after the initial
/// transient stays small.
#[test]
fn mpc_tracks_double_lane_change() {
    let ec = dlc_from_start();
    let episodes = 3;
    let seed = 0;
    let t0 = std::time::Instant::now();
    let mpc_ev = evaluate_mpc(
        "vehicle-dlc".parse::<smode::envs::EnvKind>().unwrap(),
        &ec,
        episodes,
        seed,
        &MpcConfig::default(),
    )
    .unwrap();
    let mpc_s = t0.elapsed().as_secs_f64();
    let mut env = make_env("vehicle-dlc".parse::<smode::envs::EnvKind>().unwrap(), &ec).unwrap();
    let mut rng =
        ChaCha12Rng::seed_from_u64(smode::params::sub_seed(seed, smode::params::SEED_EVAL_ENV));
    let hand = evaluate_controller(env.as_mut(), &mut HandTuned, episodes, &mut rng).unwrap();
    for (m, h) in mpc_ev.episodes.iter().zip(&hand.episodes) {
        assert_eq!(m.init_state, h.init_state, "same initial states");
    }
    eprintln!(
        "MPC TAR {:.3} ± {:.3} fluct {:.4} ({mpc_s:.1} s); hand-tuned TAR {:.3} ± {:.3} fluct {:.4} \
         (terminated {})",
        mpc_ev.tar,
        mpc_ev.tar_std,
        mpc_ev.fluct,
        hand.tar,
        hand.tar_std,
        hand.fluct,
        hand.episodes.iter().filter(|e| e.terminated).count()
    );
    assert!(
        mpc_ev
            .episodes
            .iter()
            .all(|e| !e.terminated && e.len == 200)
    );
    assert!(
        mpc_ev.tar >= hand.tar,
        "MPC {} worse than hand-tuned {}",
        mpc_ev.tar,
        hand.tar
    );

    // Lateral tracking of one episode from on-reference start, after 2 s.
    let model = make_model("vehicle-dlc".parse::<smode::envs::EnvKind>().unwrap(), &ec)
        .unwrap()
        .unwrap();
    let mut mpc = Mpc::new(model.as_ref(), MpcConfig::default()).unwrap();
    let cfg = VehicleConfig::default();
    let mut veh = Vehicle::new(cfg.clone());
    let mut obs = veh.set_state([0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0]);
    mpc.reset();
    let (mut max_ey, mut sum_ey2, mut count) = (0.0f64, 0.0, 0);
    for k in 0..200 {
        let s = veh.true_state();
        let a = mpc.act(&s, &obs).unwrap();
        let st = veh.step(&a).unwrap();
        assert!(!st.terminated, "left the track at step {k}");
        obs = st.obs;
        let s = veh.true_state();
        let ey = s[1] - cfg.y_ref(s[6]);
        if k >= 20 {
            max_ey = max_ey.max(ey.abs());
            sum_ey2 += ey * ey;
            count += 1;
        }
    }
    let rms = (sum_ey2 / count as f64).sqrt();
    eprintln!("MPC on-reference start: lateral error max {max_ey:.3} m, rms {rms:.3} m");
    assert!(max_ey < 0.5 && rms < 0.2, "max {max_ey} rms {rms}");
}

/// The built-in scenarios carry the paper's Table 8 settings, and vehicle settings can be
/// overridden from the scenario (`env_config.vehicle.*`), unknown keys rejected.
#[test]
fn builtin_scenarios_and_overrides() {
    use smode::scenario::Scenario;
    for env in ["vehicle-dlc", "vehicle-sine"] {
        let sc = Scenario::load(None, &[("env".into(), env.into())]).unwrap();
        assert_eq!(sc.env.as_str(), env);
        assert_eq!(sc.algo(), smode::algos::AlgoKind::Infadp);
        let c = &sc.infadp;
        assert_eq!(
            (c.buffer_size, c.warmup_steps, c.batch_size),
            (1_000_000, 1000, 64)
        );
        assert_eq!((c.gamma, c.tau, c.forward_step), (0.99, 0.2, 10));
        assert_eq!((c.env_steps_per_update, c.explore_std), (8, 0.2));
        assert_eq!((c.actor_lr, c.critic_lr), (1e-3, 1e-3));
        assert_eq!(c.critic_hidden, vec![64, 64]);
        assert_eq!(sc.nets.mlp.hidden, vec![64, 64]);
        assert_eq!(sc.nets.smode.input_hidden, vec![64, 64]);
        assert_eq!(sc.nets.smode.neurons, vec![4, 2, 2]);
        assert_eq!((sc.nets.smode.lambda1, sc.nets.smode.lambda2), (2e-2, 2e-3));
        let e = make_env(sc.env, &sc.env_config).unwrap();
        assert_eq!(
            (e.obs_dim(), e.act_dim(), e.state_dim(), e.max_steps()),
            (46, 2, 7, 200)
        );
    }
    let sc = Scenario::load(
        None,
        &[
            ("env".into(), "vehicle-sine".into()),
            ("env_config.vehicle.max_steer".into(), "0.4".into()),
            ("env_config.vehicle.pre_horizon".into(), "5".into()),
        ],
    )
    .unwrap();
    let v = sc.env_config.vehicle(RefPath::Sine).unwrap();
    assert_eq!(
        (v.max_steer, v.pre_horizon, v.path),
        (0.4, 5, RefPath::Sine)
    );
    assert_eq!(v.max_accel, 3.0);
    assert_eq!(
        make_env(
            "vehicle-sine".parse::<smode::envs::EnvKind>().unwrap(),
            &sc.env_config
        )
        .unwrap()
        .obs_dim(),
        26
    );
    let bad = Scenario::load(
        None,
        &[
            ("env".into(), "vehicle-dlc".into()),
            ("env_config.vehicle.max_stear".into(), "0.4".into()),
        ],
    );
    assert!(bad.is_err());
    // LQR scenarios do not mention the vehicle section.
    let lqr = Scenario::load(None, &[]).unwrap();
    assert!(!lqr.to_yaml().contains("vehicle"));
}

/// `smode train --env vehicle-dlc --net mlp --steps 2000` runs and writes progress.csv.
#[test]
fn train_smoke_through_binary() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("runs");
    let o = Command::new(env!("CARGO_BIN_EXE_smode"))
        .args([
            "train",
            "--env",
            "vehicle-dlc",
            "--net",
            "mlp",
            "--steps",
            "2000",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
            "--name",
            "veh",
        ])
        .current_dir(tmp.path())
        .output()
        .expect("run smode");
    assert!(
        o.status.success(),
        "training failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let progress: PathBuf = out.join("veh").join("progress.csv");
    let text = std::fs::read_to_string(&progress).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<&str> = lines.collect();
    assert!(!rows.is_empty(), "{text}");
    let last: Vec<&str> = rows.last().unwrap().split(',').collect();
    let col = |name: &str| last[header.iter().position(|h| *h == name).unwrap()];
    assert_eq!(col("step"), "2000");
    let tar: f64 = col("eval_tar").parse().unwrap();
    assert!(tar.is_finite(), "{text}");

    // `smode fluctuation --mpc` overlays the noise-free MPC from the same initial state: its
    // trace starts from the policy's initial state.
    let run = out.join("veh");
    let o = Command::new(env!("CARGO_BIN_EXE_smode"))
        .args([
            "fluctuation",
            "--quiet",
            "--episodes",
            "1",
            "--noise",
            "0.05",
            "--mpc",
        ])
        .arg("--run")
        .arg(&run)
        .current_dir(tmp.path())
        .output()
        .expect("run smode");
    assert!(
        o.status.success(),
        "fluctuation failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let fl = run.join("fluctuation");
    let first_state = |csv: PathBuf| {
        let text = std::fs::read_to_string(&csv).unwrap();
        let mut lines = text.lines();
        let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
        let row: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
        (0..7)
            .map(|i| {
                let k = header
                    .iter()
                    .position(|h| *h == format!("state_{i}"))
                    .unwrap();
                row[k].parse::<f64>().unwrap()
            })
            .collect::<Vec<f64>>()
    };
    assert_eq!(
        first_state(fl.join("gaussian-0.05").join("trace.csv")),
        first_state(fl.join("mpc").join("trace.csv")),
        "the MPC episode must start from the policy's initial state"
    );
    assert!(fl.join("gaussian-0.05").join("fluctuation.png").is_file());

    // Runs of tasks that plot different states by default (the vehicle's lateral velocity,
    // LQR's state 0) share one state panel: refused before any trace is written, whichever
    // run comes first, and accepted with --state-index.
    let smode = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_smode"))
            .args(args)
            .current_dir(tmp.path())
            .output()
            .expect("run smode")
    };
    let lqr = [
        "--quiet",
        "--out",
        "runs",
        "train",
        "--env",
        "lqr",
        "--net",
        "mlp",
        "--steps",
        "200",
        "--set",
        "infadp.warmup_steps=50",
        "--name",
        "lqr",
    ];
    assert!(smode(&lqr).status.success());
    for runs in [["runs/veh", "runs/lqr"], ["runs/lqr", "runs/veh"]] {
        let o = smode(&[
            "fluctuation",
            "--episodes",
            "1",
            "--noise",
            "0.1",
            "--run",
            runs[0],
            "--run",
            runs[1],
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("pass --state-index"), "{err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        for r in runs {
            assert!(!tmp.path().join(r).join("fluctuation/gaussian-0.1").exists());
        }
    }
    let o = smode(&[
        "fluctuation",
        "--episodes",
        "1",
        "--noise",
        "0.1",
        "--state-index",
        "0",
        "--run",
        "runs/veh",
        "--run",
        "runs/lqr",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = smode(&[
        "fluctuation",
        "--episodes",
        "1",
        "--noise",
        "0.2",
        "--state-index",
        "4",
        "--run",
        "runs/veh",
        "--run",
        "runs/lqr",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--state-index 4 is out of range: lqr"),
        "{err}"
    );
    assert!(
        !fl.join("gaussian-0.2").exists(),
        "a trace was written before the refusal"
    );
}
