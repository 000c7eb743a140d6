//! The training-mode action filter (`env_config.action_filter`): the task receives the
//! filtered action, computed by hand here; the filter's model twin steps exactly like the task;
//! a snapshot taken mid-episode continues the filter; noise never reaches the appended action.

use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use smode::envs::filtered::{ActionFilterConfig, FilteredEnv};
use smode::envs::vehicle::RefPath;
use smode::envs::{Env, EnvConfig, EnvKind, NoiseKind, NoiseSpec, NoisyEnv, make_env, make_model};

fn with_filter(beta: f64, in_obs: bool) -> EnvConfig {
    EnvConfig {
        action_filter: Some(ActionFilterConfig { beta, in_obs }),
        ..EnvConfig::default()
    }
}

fn actions(n: usize, dims: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|t| {
            (0..dims)
                .map(|d| ((t * 7 + d * 3) as f64 * 0.9).sin() * 1.2)
                .collect()
        })
        .collect()
}

#[test]
fn the_task_receives_the_hand_filtered_action() {
    for env in [EnvKind::Lqr, EnvKind::Vehicle(RefPath::DoubleLaneChange)] {
        let beta = 0.7;
        let mut filtered = make_env(env, &with_filter(beta, true)).unwrap();
        let mut plain = make_env(env, &EnvConfig::default()).unwrap();
        let a_dim = plain.act_dim();
        assert_eq!(filtered.obs_dim(), plain.obs_dim() + a_dim);
        assert_eq!(filtered.state_dim(), plain.state_dim() + a_dim + 1);
        let o_f = filtered.reset(&mut ChaCha12Rng::seed_from_u64(3));
        let o_p = plain.reset(&mut ChaCha12Rng::seed_from_u64(3));
        assert_eq!(
            o_f,
            [o_p.clone(), vec![0.0; a_dim]].concat(),
            "{env}: reset"
        );
        let mut prev: Option<Vec<f64>> = None;
        for a in actions(20, a_dim) {
            let clipped: Vec<f64> = a.iter().map(|x| x.clamp(-1.0, 1.0)).collect();
            // ā_t = β·ā_{t−1} + (1 − β)·clip(a_t), and ā_0 = clip(a_0).
            let want: Vec<f64> = match &prev {
                Some(p) => p
                    .iter()
                    .zip(&clipped)
                    .map(|(p, x)| beta * p + (1.0 - beta) * x)
                    .collect(),
                None => clipped.clone(),
            };
            let sf = filtered.step(&a).unwrap();
            let sp = plain.step(&want).unwrap();
            assert_eq!(sf.obs, [sp.obs.clone(), want.clone()].concat(), "{env}");
            assert_eq!(sf.reward, sp.reward);
            assert_eq!(filtered.last_applied_action(), Some(want.clone()));
            prev = Some(want);
            if sp.terminated || sp.truncated {
                break;
            }
        }
    }
}

#[test]
fn the_model_twin_steps_like_the_task() {
    let env = EnvKind::Lqr;
    let cfg = with_filter(0.5, true);
    let mut task = make_env(env, &cfg).unwrap();
    let model = make_model(env, &cfg).unwrap().unwrap();
    assert_eq!(model.state_dim(), task.state_dim());
    assert_eq!(model.clean_obs_tail(), 1);
    task.reset(&mut ChaCha12Rng::seed_from_u64(1));
    for a in actions(12, 1) {
        let s = task.true_state();
        let st = Tensor::from_vec(
            s.iter().map(|&v| v as f32).collect::<Vec<_>>(),
            (1, s.len()),
            &Device::Cpu,
        )
        .unwrap();
        let at = Tensor::from_vec(vec![a[0] as f32], (1, 1), &Device::Cpu).unwrap();
        let step = task.step(&a).unwrap();
        let next = model.step(&st, &at).unwrap();
        let got = next.state.squeeze(0).unwrap().to_vec1::<f32>().unwrap();
        let obs = model
            .observe(&next.state)
            .unwrap()
            .squeeze(0)
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        for (g, w) in got.iter().zip(task.true_state()) {
            assert!(
                (*g as f64 - w).abs() < 1e-4 * (1.0 + w.abs()),
                "state {got:?} vs {:?}",
                task.true_state()
            );
        }
        for (g, w) in obs.iter().zip(&step.obs) {
            assert!(
                (*g as f64 - w).abs() < 1e-4 * (1.0 + w.abs()),
                "obs {obs:?} vs {:?}",
                step.obs
            );
        }
    }
}

#[test]
fn a_snapshot_mid_episode_continues_the_filter() {
    let cfg = with_filter(0.8, true);
    let env = EnvKind::Vehicle(RefPath::DoubleLaneChange);
    let mut a = make_env(env, &cfg).unwrap();
    a.reset(&mut ChaCha12Rng::seed_from_u64(5));
    let acts = actions(30, a.act_dim());
    for x in &acts[..10] {
        a.step(x).unwrap();
    }
    let snap = a.snapshot();
    let mut b = make_env(env, &cfg).unwrap();
    b.reset(&mut ChaCha12Rng::seed_from_u64(9));
    b.restore(&snap).unwrap();
    for x in &acts[10..] {
        let (sa, sb) = (a.step(x).unwrap(), b.step(x).unwrap());
        assert_eq!(sa.obs, sb.obs);
        assert_eq!(sa.reward, sb.reward);
    }
    // A snapshot of the plain task is too short for the filtered one.
    let plain = make_env(env, &EnvConfig::default()).unwrap();
    let short = &plain.snapshot()[..1];
    assert!(b.restore(short).is_err());
}

#[test]
fn observation_noise_skips_the_appended_action() {
    let noise = NoiseSpec {
        kind: NoiseKind::Gaussian,
        level: 0.5,
        ..NoiseSpec::default()
    };
    let inner = make_env(EnvKind::Lqr, &EnvConfig::default()).unwrap();
    let cfg = ActionFilterConfig {
        beta: 0.5,
        in_obs: true,
    };
    let mut env = NoisyEnv::new(Box::new(FilteredEnv::new(inner, cfg)), noise, 11);
    let o = env.reset(&mut ChaCha12Rng::seed_from_u64(2));
    assert_eq!(o[2], 0.0, "the appended action starts at exactly zero");
    let st = env.step(&[0.25]).unwrap();
    assert_eq!(
        st.obs[2], 0.25,
        "the appended action is the applied one, noise-free"
    );
    assert_ne!(st.obs[0], 0.0);
}

#[test]
fn beta_outside_the_unit_interval_is_refused() {
    for b in [-0.5, 1.0] {
        let e = with_filter(b, false)
            .check_used_by(EnvKind::Lqr)
            .unwrap_err();
        assert!(
            e.starts_with("env_config.action_filter.beta must be in [0, 1)"),
            "{e}"
        );
    }
}

fn with_obs_filter(beta: f64) -> EnvConfig {
    EnvConfig {
        obs_filter: Some(smode::envs::filtered::ObsFilterConfig { beta }),
        ..EnvConfig::default()
    }
}

#[test]
fn the_observation_filter_smooths_the_noisy_observation() {
    let noise = NoiseSpec {
        kind: NoiseKind::Gaussian,
        level: 0.3,
        ..NoiseSpec::default()
    };
    let env = EnvKind::Vehicle(RefPath::DoubleLaneChange);
    let cfg = with_obs_filter(0.6);
    let mut filtered = cfg.noisy(make_env(env, &cfg).unwrap(), noise.clone(), 21);
    let mut plain = NoisyEnv::new(make_env(env, &EnvConfig::default()).unwrap(), noise, 21);
    assert_eq!(filtered.state_dim(), plain.state_dim() + plain.obs_dim());
    let mut by_hand = smode::lowpass::LowPass::new(0.6);
    let o = filtered.reset(&mut ChaCha12Rng::seed_from_u64(4));
    assert_eq!(
        o,
        by_hand.apply(&plain.reset(&mut ChaCha12Rng::seed_from_u64(4)))
    );
    for a in actions(15, 2) {
        let (sf, sp) = (filtered.step(&a).unwrap(), plain.step(&a).unwrap());
        let want = by_hand.apply(&sp.obs);
        assert_eq!(sf.obs, want);
        // The true state carries the filter's memory, the observation just returned.
        let ts = filtered.true_state();
        assert_eq!(ts[ts.len() - want.len()..], want[..]);
    }
}

#[test]
fn the_observation_filter_model_twin_and_snapshot_agree_with_the_task() {
    // Both filters at once: the observation filter leaves the appended action alone.
    let mut cfg = with_filter(0.5, true);
    cfg.obs_filter = with_obs_filter(0.7).obs_filter;
    let kind = EnvKind::Lqr;
    let mut task = cfg.noisy(make_env(kind, &cfg).unwrap(), NoiseSpec::default(), 0);
    let model = make_model(kind, &cfg).unwrap().unwrap();
    assert_eq!(model.state_dim(), task.state_dim());
    task.reset(&mut ChaCha12Rng::seed_from_u64(8));
    let acts = actions(12, 1);
    let mut restored: Option<NoisyEnv> = None;
    for (i, a) in acts.iter().enumerate() {
        let s = task.true_state();
        let st = Tensor::from_vec(
            s.iter().map(|&v| v as f32).collect::<Vec<_>>(),
            (1, s.len()),
            &Device::Cpu,
        )
        .unwrap();
        let at = Tensor::from_vec(vec![a[0] as f32], (1, 1), &Device::Cpu).unwrap();
        let step = task.step(a).unwrap();
        let next = model.step(&st, &at).unwrap();
        let clean = model.observe(&next.state).unwrap();
        let (state, obs) = model.filter_observation(&next.state, clean).unwrap();
        let got_s = state.squeeze(0).unwrap().to_vec1::<f32>().unwrap();
        let got_o = obs.squeeze(0).unwrap().to_vec1::<f32>().unwrap();
        for (g, w) in got_s.iter().zip(task.true_state()) {
            assert!(
                (*g as f64 - w).abs() < 1e-4 * (1.0 + w.abs()),
                "step {i} state"
            );
        }
        for (g, w) in got_o.iter().zip(&step.obs) {
            assert!(
                (*g as f64 - w).abs() < 1e-4 * (1.0 + w.abs()),
                "step {i} obs"
            );
        }
        // The appended previous action is the applied one, unfiltered.
        assert_eq!(step.obs[2], task.last_applied_action().unwrap()[0]);
        match &mut restored {
            // From a snapshot after step 5, a fresh task continues exactly as this one.
            Some(other) => assert_eq!(other.step(a).unwrap().obs, step.obs, "step {i}"),
            None if i == 5 => {
                let mut other = cfg.noisy(make_env(kind, &cfg).unwrap(), NoiseSpec::default(), 0);
                other.reset(&mut ChaCha12Rng::seed_from_u64(99));
                other.restore(&task.snapshot()).unwrap();
                restored = Some(other);
            }
            None => {}
        }
    }
}

#[test]
fn observation_filter_beta_is_checked() {
    let e = with_obs_filter(1.0)
        .check_used_by(EnvKind::Lqr)
        .unwrap_err();
    assert!(
        e.starts_with("env_config.obs_filter.beta must be in [0, 1)"),
        "{e}"
    );
}
