//! The stored-state protocol (R2D2-style replay of the recurrent actor state): what the buffer
//! stores is the state the acting policy really held, and burn-in reproduces it.

use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;
use smode::algos::collect::Envs;
use smode::algos::offpolicy::burn_in;
use smode::algos::replay::{Record, Replay};
use smode::nets::{Actor, Head, build_actor};
use smode::params::seeded_var_builder;
use smode::scenario::Scenario;

fn row(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

fn close(a: &[f32], b: &[f32], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= 1e-5 * (1.0 + y.abs()),
            "{what}[{i}]: {x} vs {y}"
        );
    }
}

/// Each episode's environment index and observations.
type Episodes = Vec<(usize, Vec<Vec<f64>>)>;

/// Collect `steps` steps on two LQR environments (interleaved in the buffer) with a SmODE actor,
/// keeping every episode's observations on the side, independent of the buffer.
fn collect(net: &str, steps: usize) -> (Box<dyn Actor>, Replay, Episodes) {
    let over = |k: &str, v: &str| (k.to_string(), v.to_string());
    let sc = Scenario::load(
        None,
        &[
            over("env", "lqr"),
            over("net", net),
            over("num_envs", "2"),
            over("noise.level", "0.1"),
        ],
    )
    .unwrap();
    let mut envs = Envs::new(sc.env, &sc.env_config, &sc.noise, sc.seed, sc.num_envs).unwrap();
    let vars = VarMap::new();
    let actor = build_actor(
        net.parse().unwrap(),
        &sc.nets,
        envs.obs_dim(),
        envs.act_dim(),
        Head::Gaussian,
        seeded_var_builder(&vars, 5, DType::F32).pp("actor"),
    )
    .unwrap();
    let mut replay =
        Replay::with_hidden(10_000, envs.obs_dim(), envs.act_dim(), 0, actor.state_dim());
    // Per slot: (env, the observations of its episode up to and including its own).
    let mut episode_of_slot = Vec::new();
    let mut running: Vec<Vec<Vec<f64>>> = vec![Vec::new(); 2];
    for _ in 0..steps {
        let params = envs.policy_params(actor.as_ref()).unwrap();
        let actions: Vec<Vec<f64>> = params
            .iter()
            .map(|p| p[..p.len() / 2].iter().map(|m| m.tanh()).collect())
            .collect();
        for (env, tr) in envs.step(&actions, 2, false).unwrap().iter().enumerate() {
            if tr.episode_start {
                running[env].clear();
            }
            running[env].push(tr.obs.clone());
            episode_of_slot.push((env, running[env].clone()));
            replay.push_record(&Record {
                obs: &tr.obs,
                state: &[],
                act: &tr.action,
                rew: tr.reward,
                next_obs: &tr.next_obs,
                done: tr.terminated,
                hid: &tr.hid,
                next_hid: &tr.next_hid,
                env,
                episode_start: tr.episode_start,
            });
        }
    }
    (actor, replay, episode_of_slot)
}

fn obs_tensor(o: &[f64]) -> Tensor {
    Tensor::from_vec(
        o.iter().map(|&v| v as f32).collect::<Vec<_>>(),
        (1, o.len()),
        &Device::Cpu,
    )
    .unwrap()
}

/// With unchanged weights, the actor started from a transition's stored state gives the same
/// output and next state as the actor run from zero over the whole episode up to it.
fn stored_state_equals_the_sequence(net: &str) {
    // LQR episodes are 200 steps: 230 steps on 2 environments cross one episode boundary each.
    let (actor, replay, episodes) = collect(net, 230);
    assert!(replay.hid_dim() > 0);
    let mut slots: Vec<usize> = vec![7, 40, 120, 397, 398, 399, 459];
    // Every episode start (the zero stored state) and the step after each.
    for (i, (_, seq)) in episodes.iter().enumerate() {
        if seq.len() == 1 {
            slots.extend([i, i + 2].into_iter().filter(|&j| j < episodes.len()));
        }
    }
    let batch = replay.gather(&slots).unwrap();
    let hid = batch.hid.as_ref().unwrap();
    let next_hid = batch.next_hid.as_ref().unwrap();
    let from_stored = actor.forward(&batch.obs, Some(hid), false).unwrap();
    let mut starts = 0;
    for (b, &slot) in slots.iter().enumerate() {
        let (_, seq) = &episodes[slot];
        starts += usize::from(seq.len() == 1);
        let mut state: Option<Tensor> = None;
        let mut last = None;
        for o in seq {
            let out = actor
                .forward(&obs_tensor(o), state.as_ref(), false)
                .unwrap();
            state = out.state;
            last = Some(out.params);
        }
        let what = format!("{net} slot {slot} (step {} of its episode)", seq.len());
        close(
            &row(&from_stored.params.get(b).unwrap()),
            &row(last.as_ref().unwrap()),
            &what,
        );
        close(
            &row(&next_hid.get(b).unwrap()),
            &row(state.as_ref().unwrap()),
            &what,
        );
        close(
            &row(&from_stored.state.as_ref().unwrap().get(b).unwrap()),
            &row(state.as_ref().unwrap()),
            &what,
        );
    }
    assert!(
        starts >= 4,
        "the slots should include episode starts (zero stored state)"
    );
}

#[test]
fn smode_stored_state_equals_running_the_whole_sequence() {
    stored_state_equals_the_sequence("smode");
}

#[test]
fn ltc_stored_state_equals_running_the_whole_sequence() {
    stored_state_equals_the_sequence("ltc");
}

/// With unchanged weights, burn-in from the state stored k steps back over the k observations in
/// between recovers the stored state, for any k, and never reaches into another episode (it
/// would then start from a state the sequence never produced and differ).
#[test]
fn burn_in_reproduces_the_stored_state_within_the_episode() {
    let (actor, replay, _) = collect("smode", 230);
    let mut slots: Vec<usize> = (0..460).step_by(7).collect();
    slots.extend(396..410);
    let stored = replay.gather(&slots).unwrap();
    for k in [1, 3, 12, 40] {
        let mut batch = replay.gather(&slots).unwrap();
        batch.hid = None;
        batch.next_hid = None;
        burn_in(
            actor.as_ref(),
            &mut batch,
            &replay.history(&slots, k).unwrap(),
        )
        .unwrap();
        close(
            &row(batch.hid.as_ref().unwrap()),
            &row(stored.hid.as_ref().unwrap()),
            &format!("hid after burn-in {k}"),
        );
        close(
            &row(batch.next_hid.as_ref().unwrap()),
            &row(stored.next_hid.as_ref().unwrap()),
            &format!("next_hid after burn-in {k}"),
        );
    }
}
