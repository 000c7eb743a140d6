//! Environment throughput, random actions:
//!   env_steps_per_s episodes <task> <m>     smode's `Env::step` as training uses it (one thread),
//!                                           resetting on termination/truncation (what
//!                                           tools/bench/gym_steps.py measures)
//!   env_steps_per_s smode <task> <m>        `MjEnv::step_raw` (reward, termination, observation,
//!                                           fault checks) on a prerecorded trajectory
//!   env_steps_per_s raw <task> <m>          a bare mujoco-rs loop on the same trajectory: write
//!                                           the reset state, mj_forward; then per step ctrl,
//!                                           frame_skip × mj_step, mj_rnePostConstraint (the limit)
//!   env_steps_per_s parallel-<n> <task> <m> `--num-envs n` as training steps it (worker threads)
//!
//! `smode` and `raw` integrate the identical trajectory: the same reset states (Gymnasium's reset
//! noise, drawn once beforehand), the same actions, resets at the same steps (every episode
//! length, whatever the robot does); the bench checks the final states agree bit for bit, so
//! the difference between the two lines is the wrapper's cost and nothing else.
//! Run: cargo bench --bench envs      (compare: python3 tools/bench/gym_steps.py --env Walker2d-v5)

use std::time::Instant;

use mujoco_rs::prelude::{MjData, MjModel};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha12Rng;
use smode::envs::Env;
use smode::envs::mujoco::{MjEnv, Task, assets_dir};

const STEPS: usize = 20_000;
const REPEATS: usize = 5;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

/// Reset states (one per episode) and controls (ctrlrange units) for STEPS steps.
struct Trajectory {
    resets: Vec<(Vec<f64>, Vec<f64>)>,
    ctrl: Vec<Vec<f64>>,
}

fn record(task: Task, env: &mut MjEnv, rng: &mut ChaCha12Rng) -> Trajectory {
    let episodes = STEPS.div_ceil(task.max_steps());
    let resets = (0..episodes)
        .map(|_| {
            env.reset(rng);
            (env.qpos().to_vec(), env.qvel().to_vec())
        })
        .collect();
    let (lo, hi) = env.ctrl_range();
    let ctrl = (0..STEPS)
        .map(|_| {
            lo.iter()
                .zip(hi)
                .map(|(l, h)| rng.random_range(*l..*h))
                .collect()
        })
        .collect();
    Trajectory { resets, ctrl }
}

fn main() -> anyhow::Result<()> {
    // SAFETY: before any thread exists.
    unsafe {
        use mujoco_rs::prelude::{log_config, set_log_config};
        set_log_config(log_config().with_logto_file(false));
    }
    for name in ["walker2d", "humanoid"] {
        let task = Task::from_name(name).expect("known task");
        let mut rng = ChaCha12Rng::seed_from_u64(0);

        // smode's env through the Env trait, as training uses it.
        let mut env =
            smode::envs::make_env(smode::envs::EnvKind::Mujoco(task), &Default::default())?;
        let act_dim = env.act_dim();
        let mut runs = Vec::new();
        for _ in 0..REPEATS {
            env.reset(&mut rng);
            let t = Instant::now();
            for _ in 0..STEPS {
                let a: Vec<f64> = (0..act_dim).map(|_| rng.random_range(-1.0..1.0)).collect();
                let st = env.step(&a)?;
                if st.terminated || st.truncated {
                    env.reset(&mut rng);
                }
            }
            runs.push(STEPS as f64 / t.elapsed().as_secs_f64());
        }
        println!("env_steps_per_s episodes {name} {:.0}", median(runs));

        // The wrapper and the bare loop on one prerecorded trajectory.
        let mut mj = MjEnv::new(task)?;
        let traj = record(task, &mut mj, &mut rng);
        let len = task.max_steps();
        let mut runs = Vec::new();
        let mut smode_final = Vec::new();
        for _ in 0..REPEATS {
            let t = Instant::now();
            for (i, c) in traj.ctrl.iter().enumerate() {
                if i % len == 0 {
                    let (q, v) = &traj.resets[i / len];
                    mj.set_state(q, v)?;
                }
                std::hint::black_box(mj.step_raw(c)?);
            }
            runs.push(STEPS as f64 / t.elapsed().as_secs_f64());
            smode_final = mj.qpos().to_vec();
        }
        println!("env_steps_per_s smode {name} {:.0}", median(runs));

        let model = MjModel::from_xml(assets_dir().join(task.xml()))
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let mut data = MjData::new(&model);
        let mut runs = Vec::new();
        for _ in 0..REPEATS {
            let t = Instant::now();
            for (i, c) in traj.ctrl.iter().enumerate() {
                if i % len == 0 {
                    let (q, v) = &traj.resets[i / len];
                    data.reset();
                    data.qpos_mut().copy_from_slice(q);
                    data.qvel_mut().copy_from_slice(v);
                    data.forward();
                }
                data.ctrl_mut().copy_from_slice(c);
                for _ in 0..task.frame_skip() {
                    data.step();
                }
                data.rne_post_constraint();
            }
            runs.push(STEPS as f64 / t.elapsed().as_secs_f64());
        }
        println!("env_steps_per_s raw {name} {:.0}", median(runs));
        anyhow::ensure!(
            data.qpos() == smode_final.as_slice(),
            "{name}: the wrapper and the bare loop did not integrate the same trajectory"
        );

        // Several environments on worker threads, as `--num-envs` steps them in training.
        let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
        for n in [2usize, 4] {
            let sc = smode::scenario::Scenario {
                env: name.parse()?,
                num_envs: n,
                ..Default::default()
            };
            let mut envs = smode::algos::collect::Envs::new(
                sc.env,
                &sc.env_config,
                &sc.noise,
                sc.seed,
                sc.num_envs,
            )?;
            let mut runs = Vec::new();
            for _ in 0..REPEATS {
                let iters = STEPS / n;
                let t = Instant::now();
                for _ in 0..iters {
                    let a: Vec<Vec<f64>> = (0..n)
                        .map(|_| (0..act_dim).map(|_| rng.random_range(-1.0..1.0)).collect())
                        .collect();
                    std::hint::black_box(envs.step(&a, n, false)?);
                }
                runs.push((iters * n) as f64 / t.elapsed().as_secs_f64());
            }
            println!(
                "env_steps_per_s parallel-{n} {name} {:.0}  ({} worker threads)",
                median(runs),
                n.min(cores)
            );
        }
    }
    Ok(())
}
