//! Environment throughput, one thread, random actions:
//!   env_steps_per_s episodes <task> <m>   smode's `Env::step` as training uses it, resetting on
//!                                         termination/truncation (what gym_steps.py measures)
//!   env_steps_per_s smode <task> <m>      `MjEnv::step_raw` (reward, termination, observation,
//!                                         fault checks) on the same trajectory as `raw`: reset
//!                                         only every episode length, whatever the robot does
//!   env_steps_per_s raw <task> <m>        a bare mujoco-rs loop: set ctrl, frame_skip × mj_step,
//!                                         mj_rnePostConstraint (the limit)
//! Run: cargo bench --bench envs      (compare: python3 ../shared/bench/gym_steps.py --env Walker2d-v5)

use std::time::Instant;

use mujoco_rs::prelude::{MjData, MjModel};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use smode::envs::mujoco::{Task, assets_dir};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn main() -> anyhow::Result<()> {
    // SAFETY: before any thread exists.
    unsafe {
        use mujoco_rs::prelude::{log_config, set_log_config};
        set_log_config(log_config().with_logto_file(false));
    }
    let steps = 20_000;
    for name in ["walker2d", "humanoid"] {
        let task = Task::from_name(name).expect("known task");
        let mut rng = StdRng::seed_from_u64(0);
        // smode's env, through the Env trait as training uses it.
        let mut env = smode::envs::make_env(name, &Default::default())?;
        let act_dim = env.act_dim();
        let mut runs = Vec::new();
        for _ in 0..5 {
            env.reset(&mut rng);
            let t = Instant::now();
            for _ in 0..steps {
                let a: Vec<f64> = (0..act_dim).map(|_| rng.random_range(-1.0..1.0)).collect();
                let st = env.step(&a)?;
                if st.terminated || st.truncated {
                    env.reset(&mut rng);
                }
            }
            runs.push(steps as f64 / t.elapsed().as_secs_f64());
        }
        println!("env_steps_per_s episodes {name} {:.0}", median(runs));

        // The wrapper on the raw loop's trajectory (fallen robots included), for the overhead.
        let mut mj = smode::envs::mujoco::MjEnv::new(task)?;
        let (lo, hi): (Vec<f64>, Vec<f64>) = {
            let (l, h) = mj.ctrl_range();
            (l.to_vec(), h.to_vec())
        };
        let mut runs = Vec::new();
        for _ in 0..5 {
            smode::envs::Env::reset(&mut mj, &mut rng);
            let t = Instant::now();
            for _ in 0..steps {
                let c: Vec<f64> = lo.iter().zip(&hi).map(|(l, h)| rng.random_range(*l..*h)).collect();
                let st = mj.step_raw(&c)?;
                if st.truncated {
                    smode::envs::Env::reset(&mut mj, &mut rng);
                }
            }
            runs.push(steps as f64 / t.elapsed().as_secs_f64());
        }
        println!("env_steps_per_s smode {name} {:.0}", median(runs));

        // The bare loop: what any wrapper around mujoco-rs must pay.
        let model = MjModel::from_xml(assets_dir().join(task.xml()))
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let mut data = MjData::new(&model);
        let mut runs = Vec::new();
        for _ in 0..5 {
            data.reset();
            data.forward();
            let mut n = 0usize;
            let t = Instant::now();
            for _ in 0..steps {
                for (c, (l, h)) in data.ctrl_mut().iter_mut().zip(lo.iter().zip(&hi)) {
                    *c = rng.random_range(*l..*h);
                }
                for _ in 0..task.frame_skip() {
                    data.step();
                }
                data.rne_post_constraint();
                n += 1;
                if n % task.max_steps() == 0 {
                    data.reset();
                    data.forward();
                }
            }
            runs.push(steps as f64 / t.elapsed().as_secs_f64());
        }
        println!("env_steps_per_s raw {name} {:.0}", median(runs));
    }
    Ok(())
}
