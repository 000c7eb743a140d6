//! INFADP's unit tests: the K network's learning rate, rollout noise, the penalty warm-up,
//! the stored rollout state, the state-reading critic and the closed-loop noise penalty.
use super::*;
use crate::algos::settings::ActorState;
use crate::envs::lqr::{LqrConfig, LqrModel};
use candle_core::Device;

fn agent(lambda: f64, warmup: f64) -> Infadp {
    let cfg = InfadpConfig {
        penalty_warmup: warmup,
        ..InfadpConfig::default()
    };
    let mut nets = NetsConfig::default();
    nets.smode.lambda1 = lambda;
    nets.smode.lambda2 = lambda;
    let model = Box::new(LqrModel::new(LqrConfig::default()));
    Infadp::new(
        &cfg,
        crate::nets::NetKind::Smode,
        &nets,
        2,
        1,
        model,
        &NoiseSpec::default(),
        7,
        8,
    )
    .expect("agent")
}

fn lqr_agent(cfg: &InfadpConfig, net: NetKind, nets: &NetsConfig, noise: &NoiseSpec) -> Infadp {
    let model = Box::new(LqrModel::new(LqrConfig::default()));
    Infadp::new(cfg, net, nets, 2, 1, model, noise, 7, 8).expect("agent")
}

fn actor_vars(a: &Infadp, prefix: &str) -> Vec<f32> {
    let mut v = vars_with_prefix(&a.vars, prefix);
    v.sort_by(|x, y| x.0.cmp(&y.0));
    v.iter()
        .flat_map(|(_, t)| t.flatten_all().unwrap().to_vec1::<f32>().unwrap())
        .collect()
}

/// LipsNet's K network learns at nets.lipsnet.k_lr under INFADP too (GOPS
/// `lips_learning_rate`), not at the actor's rate: Adam's first step moves every parameter
/// by about its group's learning rate, so the K network may move by ~k_lr only.
#[test]
fn lipsnet_k_network_gets_its_own_learning_rate() {
    let mut nets = NetsConfig::default();
    nets.lipsnet.k_lr = 1e-7;
    let mut a = lqr_agent(
        &InfadpConfig::default(),
        crate::nets::NetKind::LipsNet,
        &nets,
        &NoiseSpec::default(),
    );
    let rates = a.actor_opt.learning_rates();
    assert!(rates.contains(&("opt.actor_k.", 1e-7)), "{rates:?}");
    let (k0, main0) = (
        actor_vars(&a, "actor.k_net."),
        actor_vars(&a, "actor.f_net."),
    );
    a.update(&batch()).unwrap();
    a.update(&batch()).unwrap();
    let (k1, main1) = (
        actor_vars(&a, "actor.k_net."),
        actor_vars(&a, "actor.f_net."),
    );
    let max_step = |x: &[f32], y: &[f32]| {
        x.iter()
            .zip(y)
            .map(|(p, q)| (p - q).abs())
            .fold(0f32, f32::max)
    };
    assert!(!k0.is_empty() && !main0.is_empty());
    let dk = max_step(&k0, &k1);
    assert!(
        dk > 0.0 && dk < 1e-6,
        "K network moved by {dk}, expected ~1e-7"
    );
    let dm = max_step(&main0, &main1);
    assert!(
        dm > 1e-4,
        "the controller moved by only {dm} at actor_lr 1e-3"
    );
}

/// With rollout noise the model rollout's predicted observations carry the run's noise, and
/// the noise generator advances; without it (or at level 0) the rollout is noise-free.
#[test]
fn rollout_noise_perturbs_predicted_observations_only_when_on() {
    let noise = NoiseSpec {
        level: 0.3,
        ..NoiseSpec::default()
    };
    let on = InfadpConfig {
        rollout_noise: true,
        ..InfadpConfig::default()
    };
    let nets = NetsConfig::default();
    let b = batch();
    let g = |cfg: &InfadpConfig, noise: &NoiseSpec| {
        let mut a = lqr_agent(cfg, crate::nets::NetKind::Mlp, &nets, noise);
        let g1 = a.rollout(&b.state, &b.obs, None, false).unwrap().g;
        let g2 = a.rollout(&b.state, &b.obs, None, false).unwrap().g;
        (g1.to_vec1::<f32>().unwrap(), g2.to_vec1::<f32>().unwrap())
    };
    let off = InfadpConfig {
        rollout_noise: false,
        ..InfadpConfig::default()
    };
    let (off1, off2) = g(&off, &noise);
    assert_eq!(
        off1, off2,
        "without rollout noise the rollout is deterministic"
    );
    let (on1, on2) = g(&on, &noise);
    assert_ne!(on1, off1, "rollout noise changed nothing");
    assert_ne!(on1, on2, "the noise generator did not advance");
    let (z1, _) = g(&on, &NoiseSpec::default());
    assert_eq!(z1, off1, "noise level 0 must leave the rollout unchanged");
}

fn batch() -> Batch {
    let s = Tensor::new(&[[0.5f32, -0.2], [-1.0, 0.3], [0.1, 0.8]], &Device::Cpu).unwrap();
    Batch {
        obs: s.clone(),
        state: s.clone(),
        act: Tensor::zeros((3, 1), DType::F32, &Device::Cpu).unwrap(),
        rew: Tensor::zeros(3, DType::F32, &Device::Cpu).unwrap(),
        next_obs: s,
        done: Tensor::zeros(3, DType::F32, &Device::Cpu).unwrap(),
        hid: None,
        next_hid: None,
        prev: None,
    }
}

/// Critic step then actor step; the actor's weights afterwards, flattened.
fn actor_after_one_iteration(a: &mut Infadp, progress: f64) -> Vec<f32> {
    a.set_progress(progress);
    a.update(&batch()).unwrap();
    a.update(&batch()).unwrap();
    let mut names: Vec<_> = vars_with_prefix(&a.vars, "actor.");
    names.sort_by(|x, y| x.0.cmp(&y.0));
    names
        .iter()
        .flat_map(|(_, v)| v.flatten_all().unwrap().to_vec1::<f32>().unwrap())
        .collect()
}

#[test]
fn penalty_warmup_ramps_linearly_then_holds() {
    let c = InfadpConfig {
        penalty_warmup: 0.25,
        ..InfadpConfig::default()
    };
    assert_eq!(c.penalty_scale(0.0), 0.0);
    assert!((c.penalty_scale(0.125) - 0.5).abs() < 1e-12);
    assert_eq!(c.penalty_scale(0.25), 1.0);
    assert_eq!(c.penalty_scale(0.9), 1.0);
    assert_eq!(InfadpConfig::default().penalty_scale(0.0), 1.0);
}

#[test]
fn at_the_start_of_the_warmup_the_penalty_does_not_move_the_actor() {
    let plain = actor_after_one_iteration(&mut agent(0.0, 0.0), 0.0);
    let ramped = actor_after_one_iteration(&mut agent(10.0, 0.5), 0.0);
    let full = actor_after_one_iteration(&mut agent(10.0, 0.0), 0.0);
    assert_eq!(
        plain, ramped,
        "a zero-weight penalty changed the actor step"
    );
    assert_ne!(
        plain, full,
        "λ = 10 without warm-up should change the actor step"
    );
    let later = actor_after_one_iteration(&mut agent(10.0, 0.5), 0.6);
    assert_eq!(
        full, later,
        "past the warm-up the penalty has its full weight"
    );
}

/// Under `rollout_state: stored` the rollout starts from the batch's stored actor state (its
/// first action is the actor's at o_0 from that state) and the buffer is asked to store states;
/// `carry` starts from zero whatever is stored, and stores nothing.
#[test]
fn a_stored_rollout_starts_from_the_stored_state() {
    let stored = InfadpConfig {
        rollout_state: RolloutState::Stored,
        ..InfadpConfig::default()
    };
    assert_eq!(stored.loop_config().actor_state, ActorState::Stored);
    assert_eq!(
        InfadpConfig::default().loop_config().actor_state,
        ActorState::Zero
    );
    let nets = NetsConfig::default();
    let noise = NoiseSpec::default();
    let mut a = lqr_agent(&stored, NetKind::Smode, &nets, &noise);
    let b = batch();
    // A state the actor reached over two earlier observations.
    let h1 = a.actor.forward(&b.obs, None, false).unwrap().state;
    let h = a.actor.forward(&b.obs, h1.as_ref(), false).unwrap().state;
    let h = h.expect("SmODE has a state").detach();
    let want = a.actor.forward(&b.obs, Some(&h), true).unwrap().params;
    let flat = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let from_stored = a.rollout(&b.state, &b.obs, Some(&h), false).unwrap();
    assert_eq!(flat(&from_stored.first_params), flat(&want));
    let from_zero = a.rollout(&b.state, &b.obs, None, false).unwrap();
    assert_ne!(flat(&from_zero.first_params), flat(&want));
    assert_ne!(flat(&from_zero.g), flat(&from_stored.g));
    // The same weights under `carry` ignore the stored state.
    let mut c = lqr_agent(&InfadpConfig::default(), NetKind::Smode, &nets, &noise);
    let carried = c.rollout(&b.state, &b.obs, Some(&h), false).unwrap();
    assert_eq!(flat(&carried.first_params), flat(&from_zero.first_params));
}

#[test]
fn burn_in_is_refused_with_the_stored_state() {
    let c = InfadpConfig {
        rollout_state: RolloutState::Stored,
        burn_in: 2,
        ..InfadpConfig::default()
    };
    let e = c.validate().unwrap_err();
    assert!(e.contains("infadp.burn_in applies to"), "{e}");
    let carry = InfadpConfig {
        burn_in: 2,
        ..InfadpConfig::default()
    };
    assert!(carry.validate().is_ok());
}

#[test]
fn a_state_reading_critic_needs_the_stored_state() {
    let c = InfadpConfig {
        value_input: ValueInput::ObsAndActorState,
        ..InfadpConfig::default()
    };
    let e = c.validate().unwrap_err();
    assert!(e.contains("infadp.value_input"), "{e}");
    let stored = InfadpConfig {
        rollout_state: RolloutState::Stored,
        ..c
    };
    assert!(stored.validate().is_ok());
}

fn state_reading(rollout_state: RolloutState, value_input: ValueInput) -> InfadpConfig {
    InfadpConfig {
        rollout_state,
        value_input,
        ..InfadpConfig::default()
    }
}

/// V(o, h) reads the actor's state: its input is [o | h], two states at one observation get two
/// values, and the critic step takes h_0 from the batch's stored states.
#[test]
fn a_state_reading_critic_values_the_actor_state() {
    let cfg = state_reading(RolloutState::Stored, ValueInput::ObsAndActorState);
    let nets = NetsConfig::default();
    let mut a = lqr_agent(&cfg, NetKind::Smode, &nets, &NoiseSpec::default());
    let s = a.actor.state_dim();
    assert!(s > 0);
    assert_eq!(a.critic.state_dim, s);
    let b = batch();
    let h1 = a.actor.forward(&b.obs, None, false).unwrap().state.unwrap();
    let h2 = a
        .actor
        .forward(&b.obs, Some(&h1), false)
        .unwrap()
        .state
        .unwrap();
    let flat = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let v1 = flat(&a.critic.forward(&b.obs, Some(&h1)).unwrap());
    let v2 = flat(&a.critic.forward(&b.obs, Some(&h2)).unwrap());
    assert_ne!(v1, v2, "V(o, h) ignores h");
    let e = a.critic.forward(&b.obs, None).unwrap_err().to_string();
    assert!(e.contains("needs the actor's state"), "{e}");
    // The critic step reads the batch's stored states; without them it says so, not panics.
    assert!(a.update(&b).is_err());
    let with_states = Batch {
        hid: Some(h1.detach()),
        ..batch()
    };
    assert!(a.update(&with_states).is_ok());
    assert!(a.update(&with_states).is_ok());
    // A critic of observations alone, same weights elsewhere, has no state input.
    let plain = lqr_agent(
        &state_reading(RolloutState::Stored, ValueInput::Obs),
        NetKind::Smode,
        &nets,
        &NoiseSpec::default(),
    );
    assert_eq!(plain.critic.state_dim, 0);
}

/// A stateless net has no h: V(o, h) is V(o), and the agent's updates are the same bit for bit.
#[test]
fn a_state_reading_critic_leaves_a_stateless_net_unchanged() {
    let nets = NetsConfig::default();
    let noise = NoiseSpec::default();
    let mut on = lqr_agent(
        &state_reading(RolloutState::Stored, ValueInput::ObsAndActorState),
        NetKind::Mlp,
        &nets,
        &noise,
    );
    let mut off = lqr_agent(
        &state_reading(RolloutState::Stored, ValueInput::Obs),
        NetKind::Mlp,
        &nets,
        &noise,
    );
    for _ in 0..4 {
        on.update(&batch()).unwrap();
        off.update(&batch()).unwrap();
    }
    assert_eq!(actor_vars(&on, "actor."), actor_vars(&off, "actor."));
    assert_eq!(actor_vars(&on, "critic."), actor_vars(&off, "critic."));
}

fn loop_cfg(lambda: f64, forward_step: usize) -> InfadpConfig {
    InfadpConfig {
        loop_noise_penalty: lambda,
        forward_step,
        rollout_noise: false,
        ..InfadpConfig::default()
    }
}

fn noise(level: f64) -> NoiseSpec {
    NoiseSpec {
        level,
        ..NoiseSpec::default()
    }
}

/// The batch with o_0 moved off the true state (LQR observes the state itself): the noise the
/// twin rollout leaves out.
fn perturbed_batch() -> Batch {
    let mut b = batch();
    let d = Tensor::new(&[[0.3f32, -0.1], [0.2, 0.2], [-0.4, 0.1]], &Device::Cpu).unwrap();
    b.obs = (&b.obs + d).unwrap();
    b
}

/// One model step: L_loop is mean_b ‖π(o_0) − π(o_0^clean)‖₂ with o_0^clean the model's
/// observation of s_0, computed here from the actor directly.
#[test]
fn loop_noise_is_the_action_distance_to_the_clean_twin() {
    let nets = NetsConfig::default();
    let mut a = lqr_agent(&loop_cfg(1.0, 1), NetKind::Mlp, &nets, &noise(0.2));
    let b = perturbed_batch();
    let got = a.rollout(&b.state, &b.obs, None, true).unwrap();
    let got = got
        .twin
        .expect("the twin ran")
        .loop_noise
        .to_scalar::<f32>()
        .unwrap();
    let noisy = a.actor.forward(&b.obs, None, false).unwrap().params;
    let clean = a.actor.forward(&b.state, None, false).unwrap().params;
    let d: Vec<f32> = (noisy - clean)
        .unwrap()
        .to_vec2::<f32>()
        .unwrap()
        .iter()
        .map(|r| r.iter().map(|x| x * x).sum::<f32>().sqrt())
        .collect();
    let want = d.iter().sum::<f32>() / d.len() as f32;
    assert!(
        want > 1e-4,
        "the perturbation should move the action ({want})"
    );
    assert!((got - want).abs() < 1e-5, "L_loop {got}, by hand {want}");
}

/// Without noise anywhere in the rollout (clean o_0, no rollout noise) the twin is the rollout
/// itself, for a recurrent actor carrying its state too; noise on o_0 alone moves every later
/// step through the model and the carried state.
#[test]
fn loop_noise_vanishes_when_the_rollout_sees_no_noise() {
    let nets = NetsConfig::default();
    for net in [NetKind::Mlp, NetKind::Smode, NetKind::Ltc] {
        let mut a = lqr_agent(&loop_cfg(1.0, 5), net, &nets, &noise(0.2));
        let b = batch();
        let l = |a: &mut Infadp, b: &Batch| {
            a.rollout(&b.state, &b.obs, None, true)
                .unwrap()
                .twin
                .unwrap()
                .loop_noise
                .to_scalar::<f32>()
                .unwrap()
        };
        let none = l(&mut a, &b);
        let one = l(&mut a, &perturbed_batch());
        assert!(
            none <= 1.01e-6,
            "{net:?}: identical rollouts differ by {none}"
        );
        assert!(one > 2e-6, "{net:?}: {one}");
        assert!(
            a.rollout(&b.state, &b.obs, None, false)
                .unwrap()
                .twin
                .is_none()
        );
    }
}

/// The penalty moves the quantity it targets: actor steps weighted on L_loop lower it on a
/// fixed batch, more than the same steps without it; progress.csv has a `loop_noise` column
/// only when it is on.
#[test]
fn the_loop_noise_penalty_lowers_the_loop_noise() {
    let nets = NetsConfig::default();
    let b = perturbed_batch();
    let after = |lambda: f64| {
        let mut a = lqr_agent(&loop_cfg(lambda, 5), NetKind::Mlp, &nets, &noise(0.2));
        let l0 = a
            .rollout(&b.state, &b.obs, None, true)
            .unwrap()
            .twin
            .unwrap()
            .loop_noise
            .to_scalar::<f32>()
            .unwrap();
        for _ in 0..40 {
            a.update(&b).unwrap();
        }
        let l1 = a
            .rollout(&b.state, &b.obs, None, true)
            .unwrap()
            .twin
            .unwrap()
            .loop_noise
            .to_scalar::<f32>()
            .unwrap();
        (l0, l1, a)
    };
    let (l0, on, a) = after(100.0);
    let (_, off, plain) = after(0.0);
    assert!(
        on < 0.5 * l0,
        "40 penalised steps took L_loop from {l0} to {on}"
    );
    assert!(on < off, "with the penalty {on}, without {off}");
    assert!(a.metric_columns().names().contains(&"loop_noise"));
    assert!(!plain.metric_columns().names().contains(&"loop_noise"));
}

#[test]
fn the_loop_noise_penalty_is_refused_where_it_cannot_act() {
    let c = loop_cfg(-1.0, 10);
    assert!(
        c.validate()
            .unwrap_err()
            .contains("infadp.loop_noise_penalty")
    );
    assert!(loop_cfg(f64::NAN, 10).validate().is_err());
    let nets = NetsConfig::default();
    let quiet = Infadp::new(
        &loop_cfg(1.0, 10),
        NetKind::Mlp,
        &nets,
        2,
        1,
        Box::new(LqrModel::new(LqrConfig::default())),
        &noise(0.0),
        7,
        8,
    );
    let e = quiet.err().expect("no noise: refused").to_string();
    assert!(e.contains("set noise.level > 0"), "{e}");
    let model = crate::envs::filtered::FilteredObsModel::new(
        Box::new(LqrModel::new(LqrConfig::default())),
        0.5,
    )
    .unwrap();
    let filtered = Infadp::new(
        &loop_cfg(1.0, 10),
        NetKind::Mlp,
        &nets,
        2,
        1,
        Box::new(model),
        &noise(0.2),
        7,
        8,
    );
    let e = filtered
        .err()
        .expect("an observation filter: refused")
        .to_string();
    assert!(e.contains("env_config.obs_filter"), "{e}");
}

fn motion_cfg(lambda: f64, forward_step: usize) -> InfadpConfig {
    InfadpConfig {
        loop_motion_penalty: lambda,
        forward_step,
        rollout_noise: false,
        ..InfadpConfig::default()
    }
}

fn loop_motion(a: &mut Infadp, b: &Batch) -> f32 {
    a.rollout(&b.state, &b.obs, None, true)
        .unwrap()
        .twin
        .expect("the twin ran")
        .loop_motion
        .to_scalar::<f32>()
        .unwrap()
}

/// Two model steps: L_motion is mean_b ‖π(o_1^clean) − π(o_0^clean)‖₂ along the twin's own
/// loop (o_0^clean the model's observation of s_0, s_1 the model's step under π's action),
/// computed here from the actor and the model directly; noise on o_0 does not enter it.
#[test]
fn loop_motion_is_the_clean_loops_action_change() {
    let nets = NetsConfig::default();
    let mut a = lqr_agent(&motion_cfg(1.0, 2), NetKind::Mlp, &nets, &noise(0.2));
    let b = batch();
    let got = loop_motion(&mut a, &b);
    assert_eq!(
        got,
        loop_motion(&mut a, &perturbed_batch()),
        "o_0's noise entered"
    );
    let o0 = a.model.observe(&b.state).unwrap();
    let a0 = a.actor.forward(&o0, None, false).unwrap().params;
    let s1 = a.model.step(&b.state, &a0).unwrap().state;
    let o1 = a.model.observe(&s1).unwrap();
    let a1 = a.actor.forward(&o1, None, false).unwrap().params;
    let d: Vec<f32> = (a1 - a0)
        .unwrap()
        .to_vec2::<f32>()
        .unwrap()
        .iter()
        .map(|r| r.iter().map(|x| x * x).sum::<f32>().sqrt())
        .collect();
    let want = d.iter().sum::<f32>() / d.len() as f32;
    assert!(want > 1e-4, "the loop should move the action ({want})");
    assert!((got - want).abs() < 1e-5, "L_motion {got}, by hand {want}");
}

/// The penalty moves what it targets: actor steps weighted on L_motion lower it on a fixed
/// batch, more than the same steps without it; the `loop_motion` column exists only when it is
/// on; it needs no noise, but a noise-free twin (no observation filter), and a finite weight.
#[test]
fn the_loop_motion_penalty_lowers_the_loop_motion() {
    let nets = NetsConfig::default();
    let b = batch();
    let after = |lambda: f64| {
        let mut a = lqr_agent(&motion_cfg(lambda, 5), NetKind::Mlp, &nets, &noise(0.0));
        let l0 = loop_motion(&mut a, &b);
        for _ in 0..40 {
            a.update(&b).unwrap();
        }
        (l0, loop_motion(&mut a, &b), a)
    };
    let (l0, on, a) = after(100.0);
    let (_, off, plain) = after(0.0);
    assert!(
        on < 0.5 * l0,
        "40 penalised steps took L_motion from {l0} to {on}"
    );
    assert!(on < off, "with the penalty {on}, without {off}");
    assert!(a.metric_columns().names().contains(&"loop_motion"));
    assert!(!a.metric_columns().names().contains(&"loop_noise"));
    assert!(!plain.metric_columns().names().contains(&"loop_motion"));
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        let e = motion_cfg(bad, 5).validate().unwrap_err();
        assert!(e.contains("infadp.loop_motion_penalty"), "{e}");
    }
    let e = check_loop_noise(0.0, 1.0, 0.2, true).unwrap_err();
    assert!(
        e.contains("loop_motion_penalty") && e.contains("env_config.obs_filter"),
        "{e}"
    );
    assert!(check_loop_noise(0.0, 1.0, 0.0, false).is_ok());
}
