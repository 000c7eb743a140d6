//! Step-for-step parity with Gymnasium 1.4.0 (mujoco 3.17.0) v5 MuJoCo tasks.
//!
//! The fixtures in tests/fixtures/gym/<task>.json come from `python3 tools/record_gym.py`: each
//! segment is a seeded Gymnasium reset (state stored bit-exact), an action sequence in the task's
//! units, and Gymnasium's observation, reward, terminated and truncated after every step. Here
//! each segment is replayed with `set_state` + `step_raw`; observations and rewards must agree to
//! 1e-8 relative (1e-10 absolute floor), the flags exactly. No Python is needed.

use serde::Deserialize;
use smode::envs::Env;
use smode::envs::mujoco::{MjEnv, Task};

#[derive(Deserialize)]
struct Trace {
    task: String,
    env_id: String,
    segments: Vec<Segment>,
}

#[derive(Deserialize)]
struct Segment {
    seed: u64,
    pattern: String,
    qpos_bits: Vec<String>,
    qvel_bits: Vec<String>,
    obs0: Vec<f64>,
    actions_bits: Vec<Vec<String>>,
    obs: Vec<Vec<f64>>,
    reward: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
}

/// Keep MuJoCo's default log handler from writing MUJOCO_LOG.TXT into the checkout (loading
/// half_cheetah.xml logs a compiler deprecation warning). Every test calls this before touching
/// MuJoCo, so the global is set while no other thread uses MuJoCo.
fn quiet_mujoco() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        use mujoco_rs::prelude::{log_config, set_log_config};
        // SAFETY: `call_once` blocks every other test until this returns, and each test calls it
        // before any other MuJoCo call.
        unsafe { set_log_config(log_config().with_logto_file(false)) };
    });
}

fn from_bits(v: &[String]) -> Vec<f64> {
    v.iter()
        .map(|s| f64::from_bits(u64::from_str_radix(s, 16).expect("16 hex digits")))
        .collect()
}

fn close(got: f64, want: f64) -> bool {
    (got - want).abs() <= f64::max(1e-10, 1e-8 * want.abs())
}

fn check_vec(what: &str, got: &[f64], want: &[f64]) -> Result<(), String> {
    if got.len() != want.len() {
        return Err(format!(
            "{what}: length {} vs Gymnasium {}",
            got.len(),
            want.len()
        ));
    }
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        if !close(*g, *w) {
            return Err(format!(
                "{what}[{i}]: {g:e} vs Gymnasium {w:e} (diff {:e})",
                g - w
            ));
        }
    }
    Ok(())
}

fn parity(task_name: &str) {
    quiet_mujoco();
    let path = format!(
        "{}/tests/fixtures/gym/{task_name}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let trace: Trace = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"));
    assert_eq!(trace.task, task_name);
    let task = Task::from_name(&trace.env_id).expect("known Gymnasium id");
    assert_eq!(task.name(), task_name);
    let mut env = MjEnv::new(task).expect("model loads (run tools/setup.sh)");
    let mut steps = 0;
    let mut terminations = 0;
    for (k, seg) in trace.segments.iter().enumerate() {
        let ctx = format!(
            "{task_name} segment {k} (seed {}, {})",
            seg.seed, seg.pattern
        );
        env.set_state(&from_bits(&seg.qpos_bits), &from_bits(&seg.qvel_bits))
            .unwrap();
        if let Err(e) = check_vec("obs0", &env.observe(), &seg.obs0) {
            panic!("{ctx}: {e}");
        }
        assert_eq!(env.obs_dim(), seg.obs0.len(), "{ctx}: obs_dim");
        for (t, a) in seg.actions_bits.iter().enumerate() {
            let s = env.step_raw(&from_bits(a)).unwrap();
            let at = format!("{ctx} step {t}");
            if let Err(e) = check_vec("obs", &s.obs, &seg.obs[t]) {
                panic!("{at}: {e}");
            }
            assert!(
                close(s.reward, seg.reward[t]),
                "{at}: reward {:e} vs Gymnasium {:e}",
                s.reward,
                seg.reward[t]
            );
            assert_eq!(s.terminated, seg.terminated[t], "{at}: terminated");
            assert_eq!(s.truncated, seg.truncated[t], "{at}: truncated");
            steps += 1;
            terminations += usize::from(s.terminated);
        }
    }
    assert_eq!(env.faults(), 0, "{task_name}: no physics faults expected");
    eprintln!("{task_name}: {steps} steps, {terminations} terminations match Gymnasium");
}

#[test]
fn walker2d() {
    parity("walker2d");
}

#[test]
fn hopper() {
    parity("hopper");
}

#[test]
fn half_cheetah() {
    parity("half-cheetah");
}

#[test]
fn inverted_pendulum() {
    parity("inverted-pendulum");
}

#[test]
fn inverted_double_pendulum() {
    parity("inverted-double-pendulum");
}

#[test]
fn swimmer() {
    parity("swimmer");
}

#[test]
fn reacher() {
    parity("reacher");
}

#[test]
fn pusher() {
    parity("pusher");
}

#[test]
fn ant() {
    parity("ant");
}

#[test]
fn humanoid() {
    parity("humanoid");
}

/// One Gymnasium XML straight through mujoco-rs: load, step, and check time and finiteness.
#[test]
fn gym_xml_loads_and_steps_through_mujoco_rs() {
    quiet_mujoco();
    use mujoco_rs::prelude::{MjData, MjModel};
    let path = smode::envs::mujoco::assets_dir().join("walker2d_v5.xml");
    let model = MjModel::from_xml(&path).expect("walker2d_v5.xml loads (run tools/setup.sh)");
    assert_eq!((model.nq(), model.nv(), model.nu()), (9, 9, 6));
    assert_eq!(model.opt().timestep, 0.002);
    let mut data = MjData::new(&model);
    data.ctrl_mut().fill(0.5);
    for _ in 0..100 {
        data.step();
    }
    data.rne_post_constraint();
    assert!((data.time() - 0.2).abs() < 1e-12);
    assert!(data.qpos().iter().chain(data.qvel()).all(|v| v.is_finite()));
    // The torso has moved under gravity and the motors.
    assert!(data.qpos()[1] != 0.0);
}

#[test]
fn gymnasium_ids_and_registration() {
    quiet_mujoco();
    use smode::algos::AlgoKind;
    use smode::envs::{EnvKind, make_model};
    let cfg = smode::scenario::EnvConfig::default();
    let parse = |s: &str| s.parse::<EnvKind>();
    for task in Task::ALL {
        let kind = EnvKind::Mujoco(task);
        assert_eq!(parse(task.gym_id()).unwrap(), kind);
        assert_eq!(parse(&task.gym_id().to_ascii_uppercase()).unwrap(), kind);
        assert_eq!(parse(task.name()).unwrap(), kind);
        assert_eq!(kind.as_str(), task.name());
        assert_eq!(AlgoKind::default_for(kind), AlgoKind::Dsac);
        assert!(make_model(kind, &cfg).unwrap().is_none());
    }
    assert!(parse("Walker2d-v4").is_err());
}

#[test]
fn set_state_and_step_raw_reject_bad_input() {
    quiet_mujoco();
    let mut env = MjEnv::new(Task::Hopper).unwrap();
    assert!(env.set_state(&[0.0; 5], &[0.0; 6]).is_err());
    assert!(env.set_state(&[0.0; 6], &[0.0; 7]).is_err());
    let mut q = vec![0.0; 6];
    q[1] = f64::NAN;
    assert!(env.set_state(&q, &[0.0; 6]).is_err());
    assert!(env.step_raw(&[0.0; 2]).is_err());
    assert!(env.step_raw(&[0.0, f64::INFINITY, 0.0]).is_err());
    assert!(env.step(&[0.0, f64::NAN, 0.0]).is_err());
    assert!(env.step(&[0.0; 4]).is_err());
    assert_eq!(env.faults(), 0);
}

/// A state that blows up the integrator: the step ends the episode and is counted, no panic.
#[test]
fn physics_fault_terminates_and_is_counted() {
    quiet_mujoco();
    let mut env = MjEnv::new(Task::InvertedDoublePendulum).unwrap();
    let qpos = vec![0.0, 0.0, 0.0];
    let qvel = vec![1e300, -1e300, 1e300];
    env.set_state(&qpos, &qvel).unwrap();
    let s = env.step_raw(&[0.0]).unwrap();
    assert!(s.terminated);
    assert!(s.obs.iter().all(|v| v.is_finite()));
    assert!(s.reward.is_finite());
    assert_eq!(env.faults(), 1);
}

/// Every task (the ten MuJoCo tasks, and LQR and the vehicle tasks beside them), 2,000 random
/// agent steps with Gaussian observation noise at the task's `level2`, resetting at episode
/// ends: no errors, finite observations of the right size.
#[test]
fn random_action_smoke_all_tasks_with_noise() {
    quiet_mujoco();
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha12Rng;
    use smode::envs::{NoiseKind, NoiseSpec, NoisyEnv, make_env};
    let cfg = smode::scenario::EnvConfig::default();
    let start = std::time::Instant::now();
    for &task in <smode::envs::EnvKind as smode::kind::Kind>::all() {
        // Each task's stronger default level (docs/envs.md).
        let mut spec = NoiseSpec {
            kind: NoiseKind::Gaussian,
            ..NoiseSpec::default()
        };
        spec.set_level("level2", task).unwrap();
        assert_eq!(spec.level, task.noise_levels()[1]);
        let mut env = NoisyEnv::new(make_env(task, &cfg).unwrap(), spec, 3);
        let (obs_dim, act_dim) = (env.inner.obs_dim(), env.inner.act_dim());
        let mut rng = ChaCha12Rng::seed_from_u64(11);
        let mut obs = env.reset(&mut rng);
        let mut episodes = 0;
        for _ in 0..2000 {
            assert_eq!(obs.len(), obs_dim);
            assert!(obs.iter().all(|v| v.is_finite()), "{task}");
            let a: Vec<f64> = (0..act_dim).map(|_| rng.random_range(-1.0..=1.0)).collect();
            let s = env.step(&a).unwrap();
            assert!(s.reward.is_finite());
            obs = s.obs;
            if s.terminated || s.truncated {
                obs = env.reset(&mut rng);
                episodes += 1;
            }
        }
        assert_eq!(env.inner.true_state().len(), env.inner.state_dim());
        eprintln!("{task}: 2000 steps, {episodes} episode ends");
    }
    eprintln!("smoke: {:.1} s", start.elapsed().as_secs_f64());
}

/// Reset noise follows each task's `reset_model`: bounded uniform offsets around the XML
/// defaults, Reacher's goal inside the 0.2 disc, Pusher's object away from the goal.
#[test]
fn reset_distributions() {
    quiet_mujoco();
    use rand::SeedableRng;
    use rand_chacha::ChaCha12Rng;
    let mut rng = ChaCha12Rng::seed_from_u64(5);
    for task in Task::ALL {
        let mut env = MjEnv::new(task).unwrap();
        let (q0, v0) = (env.qpos().to_vec(), env.qvel().to_vec());
        for _ in 0..20 {
            let obs = env.reset(&mut rng);
            assert_eq!(obs.len(), env.obs_dim());
            assert_eq!(obs, env.observe());
            let (q, v) = (env.qpos(), env.qvel());
            let dq: Vec<f64> = q.iter().zip(&q0).map(|(a, b)| a - b).collect();
            let dv: Vec<f64> = v.iter().zip(&v0).map(|(a, b)| a - b).collect();
            let max = |d: &[f64]| d.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            match task {
                Task::Walker2d | Task::Hopper => {
                    assert!(max(&dq) <= 5e-3 && max(&dv) <= 5e-3 && max(&dq) > 0.0)
                }
                Task::Humanoid | Task::InvertedPendulum => {
                    assert!(max(&dq) <= 0.01 && max(&dv) <= 0.01 && max(&dv) > 0.0)
                }
                Task::Swimmer => assert!(max(&dq) <= 0.1 && max(&dv) <= 0.1),
                // Normal qvel noise: unbounded, only bounded qpos noise to check.
                Task::HalfCheetah | Task::Ant | Task::InvertedDoublePendulum => {
                    assert!(max(&dq) <= 0.1 && max(&dv) > 0.0)
                }
                Task::Reacher => {
                    assert!(max(&dq[..2]) <= 0.1);
                    assert!(q[2].hypot(q[3]) < 0.2);
                    assert!(max(&dv[..2]) <= 0.005 && v[2] == 0.0 && v[3] == 0.0);
                }
                Task::Pusher => {
                    let n = q.len();
                    assert_eq!(&q[..n - 4], &q0[..n - 4]);
                    assert!(q[n - 4].hypot(q[n - 3]) > 0.17);
                    assert!((-0.3..0.0).contains(&q[n - 4]) && (-0.2..0.2).contains(&q[n - 3]));
                    assert_eq!(&q[n - 2..], &[0.0, 0.0]);
                    assert!(max(&dv) <= 0.005 && v[v.len() - 4..].iter().all(|x| *x == 0.0));
                }
            }
        }
        eprintln!(
            "| {} | {} | {} | {} | {} | {} | {} |",
            task.name(),
            task.gym_id(),
            env.obs_dim(),
            env.act_dim(),
            task.frame_skip(),
            env.dt(),
            env.max_steps()
        );
    }
}
