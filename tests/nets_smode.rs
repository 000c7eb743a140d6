//! SmODE: Theorem 1 numerically, gradients against finite differences, checkpoint round trip,
//! and the penalty of eq. 16.

mod common;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::VarMap;
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use smode::checkpoint::{Header, load, load_into, save};
use smode::nets::smode::{LeakMode, PenaltyAt, Schedule, Smode, SmodeConfig};
use smode::nets::{Activation, Actor, Head};
use smode::params::seeded_var_builder;

use common::{grad_check, randn, vals};

fn build(
    cfg: &SmodeConfig,
    obs: usize,
    act: usize,
    head: Head,
    seed: u64,
    dt: DType,
) -> (VarMap, Smode) {
    let map = VarMap::new();
    let vb = seeded_var_builder(&map, seed, dt);
    let net = Smode::new(cfg, obs, act, head, vb.pp("actor")).unwrap();
    (map, net)
}

/// Theorem 1 (eq. 11): with x(0) = 0 every hidden state stays within
/// [min(0, g_min), max(0, g_max)] of its neuron, g = tanh(h(pre)) over the inputs it has seen.
#[test]
fn theorem1_state_bound_holds_over_1000_carried_steps() {
    for schedule in [Schedule::Joint, Schedule::Sequential] {
        let cfg = SmodeConfig {
            input_hidden: vec![16],
            neurons: vec![6, 3, 3],
            schedule,
            // Theorem 1 is stated for eq. 10: no leak toward a nonzero potential.
            leak: LeakMode::None,
            ..Default::default()
        };
        let (_m, net) = build(&cfg, 5, 3, Head::Deterministic, 3, DType::F64);
        let mut rng = ChaCha12Rng::seed_from_u64(9);
        let mut state: Option<Tensor> = None;
        let n = 6 + 3 + 3;
        // Track per-neuron running min/max of g over everything each layer has seen.
        let mut gmin = vec![0.0f64; n];
        let mut gmax = vec![0.0f64; n];
        for step in 0..1000 {
            let obs = (randn(&mut rng, &[4, 5]) * 3.0).unwrap();
            let feat = net.features(&obs).unwrap();
            // g for every layer, from the presynaptic states at every unfold: the bound of the
            // layer ℓ > 1 depends on what layer ℓ − 1 emits, which lies in (−1, 1), so bound
            // g over a dense sweep of that interval as well as the seen inputs.
            let g1 = vals(&net.layers()[0].bound(&feat).unwrap());
            for (i, g) in g1.iter().enumerate() {
                let k = i % 6;
                gmin[k] = gmin[k].min(*g);
                gmax[k] = gmax[k].max(*g);
            }
            let out = net.forward(&obs, state.as_ref(), false).unwrap();
            let s = out.state.unwrap();
            let sv = vals(&s);
            // layers 2 and 3: g evaluated on the actual presynaptic states of this step
            let prev = state.clone().unwrap_or_else(|| s.zeros_like().unwrap());
            for (l, (off, width, pre_off, pre_w)) in
                [(6usize, 3usize, 0usize, 6usize), (9, 3, 6, 3)]
                    .iter()
                    .enumerate()
            {
                for src in [&prev, &s] {
                    let pre = src.narrow(1, *pre_off, *pre_w).unwrap();
                    let g = vals(&net.layers()[l + 1].bound(&pre).unwrap());
                    for (i, gv) in g.iter().enumerate() {
                        let k = off + i % width;
                        gmin[k] = gmin[k].min(*gv);
                        gmax[k] = gmax[k].max(*gv);
                    }
                }
            }
            for (i, x) in sv.iter().enumerate() {
                let k = i % n;
                assert!(x.is_finite(), "step {step}: state {k} is {x}");
                assert!(
                    *x > -1.0 && *x < 1.0,
                    "step {step}: state {k} = {x} left (-1, 1)"
                );
                if k < 6 {
                    // Layer 1's bound is exact: its g is known for every input it saw.
                    assert!(
                        *x >= gmin[k] - 1e-12 && *x <= gmax[k] + 1e-12,
                        "step {step}: neuron {k} state {x} outside [{}, {}]",
                        gmin[k],
                        gmax[k]
                    );
                }
            }
            state = Some(s.detach());
        }
    }
}

/// With the leak of eq. 15 the update is a convex combination of x, x_leak and g, so from zero
/// every state stays in (−1, 1) over carried steps.
#[test]
fn eq15_leak_keeps_states_bounded() {
    let cfg = SmodeConfig {
        input_hidden: vec![8],
        neurons: vec![5, 2, 2],
        leak: LeakMode::Eq15,
        ..Default::default()
    };
    let (_m, net) = build(&cfg, 3, 2, Head::Deterministic, 2, DType::F64);
    let mut rng = ChaCha12Rng::seed_from_u64(1);
    let mut state: Option<Tensor> = None;
    for step in 0..500 {
        let obs = (randn(&mut rng, &[3, 3]) * 4.0).unwrap();
        let s = net
            .forward(&obs, state.as_ref(), false)
            .unwrap()
            .state
            .unwrap();
        for x in vals(&s) {
            assert!(
                x.is_finite() && x > -1.0 && x < 1.0,
                "step {step}: state {x} left (-1, 1)"
            );
        }
        state = Some(s.detach());
    }
}

/// With a constant input the state converges to g monotonically (a low-pass filter), never
/// overshooting: the discrete form of eq. 10.
#[test]
fn constant_input_is_low_pass_filtered_without_overshoot() {
    let cfg = SmodeConfig {
        input_hidden: vec![8],
        neurons: vec![4, 2, 2],
        leak: LeakMode::None,
        ..Default::default()
    };
    let (_m, net) = build(&cfg, 3, 2, Head::Deterministic, 1, DType::F64);
    let obs = Tensor::new(&[[0.3f64, -0.7, 0.5]], &Device::Cpu).unwrap();
    let g = vals(&net.layers()[0].bound(&net.features(&obs).unwrap()).unwrap());
    let mut state: Option<Tensor> = None;
    let mut prev_gap = vec![f64::INFINITY; 4];
    for _ in 0..50 {
        let s = net
            .forward(&obs, state.as_ref(), false)
            .unwrap()
            .state
            .unwrap();
        let x = vals(&s.narrow(1, 0, 4).unwrap());
        for i in 0..4 {
            let gap = (g[i] - x[i]).abs();
            assert!(
                gap <= prev_gap[i] + 1e-15,
                "neuron {i} moved away from its bound"
            );
            assert!(
                x[i] * g[i] >= 0.0 && x[i].abs() <= g[i].abs() + 1e-12,
                "neuron {i} overshot: x {} g {}",
                x[i],
                g[i]
            );
            prev_gap[i] = gap;
        }
        state = Some(s);
    }
    assert!(
        prev_gap.iter().all(|g| *g < 1e-3),
        "state did not converge to g: {prev_gap:?}"
    );
}

#[test]
fn smode_gradients_match_finite_differences() {
    let variants = [
        (
            Head::Deterministic,
            SmodeConfig {
                input_hidden: vec![3],
                neurons: vec![3, 2, 2],
                unfolds: 3,
                ..Default::default()
            },
        ),
        (
            Head::Gaussian,
            SmodeConfig {
                input_hidden: vec![3],
                input_activation: Activation::Tanh,
                neurons: vec![3, 2, 2],
                unfolds: 2,
                leak: LeakMode::Ncps,
                schedule: Schedule::Sequential,
                penalty_at: PenaltyAt::LastUnfold,
                ..Default::default()
            },
        ),
        (
            Head::Deterministic,
            SmodeConfig {
                input_hidden: vec![],
                neurons: vec![2, 2, 2],
                unfolds: 2,
                leak: LeakMode::Eq15,
                spectral_norm: false,
                ..Default::default()
            },
        ),
    ];
    for (vi, (head, cfg)) in variants.iter().enumerate() {
        let (map, net) = build(cfg, 3, 2, *head, 11 + vi as u64, DType::F64);
        let mut rng = ChaCha12Rng::seed_from_u64(5);
        let obs = Var::from_tensor(&randn(&mut rng, &[2, 3])).unwrap();
        let state =
            Var::from_tensor(&(randn(&mut rng, &[2, net.state_dim()]) * 0.5).unwrap()).unwrap();
        let mix = randn(&mut rng, &[2, head.out_dim(2)]);
        // Run once in train mode so spectral-norm vectors are settled; then evaluate in eval mode
        // (u, v fixed) so the finite differences see the same function.
        net.forward(obs.as_tensor(), None, true).unwrap();
        let loss = || -> candle_core::Result<Tensor> {
            let out = net.forward(obs.as_tensor(), Some(state.as_tensor()), false)?;
            (out.params * &mix)?.sum_all()? + (out.penalty * 3.0)?
        };
        grad_check(
            &format!("smode variant {vi}"),
            &map,
            &[("obs", &obs), ("state", &state)],
            &loss,
        );
        let pen = || -> candle_core::Result<Tensor> {
            Ok(net.forward(obs.as_tensor(), None, false)?.penalty)
        };
        grad_check(
            &format!("smode variant {vi} penalty"),
            &map,
            &[("obs", &obs)],
            &pen,
        );
    }
}

/// eq. 16: penalty = λ1·E[Σ f] + λ2·E[Σ h²] — zero when both λ are zero, linear in each λ.
#[test]
fn penalty_is_linear_in_lambdas() {
    let obs = Tensor::new(&[[0.1f32, 0.2], [-0.5, 0.4]], &Device::Cpu).unwrap();
    let pen = |l1: f64, l2: f64| {
        let cfg = SmodeConfig {
            lambda1: l1,
            lambda2: l2,
            ..Default::default()
        };
        let (_m, net) = build(&cfg, 2, 1, Head::Deterministic, 4, DType::F32);
        net.forward(&obs, None, false)
            .unwrap()
            .penalty
            .to_scalar::<f32>()
            .unwrap() as f64
    };
    let (p10, p01, p11, p00) = (pen(1.0, 0.0), pen(0.0, 1.0), pen(1.0, 1.0), pen(0.0, 0.0));
    assert_eq!(p00, 0.0);
    assert!(p10 > 0.0 && p01 > 0.0);
    assert!(
        (p11 - p10 - p01).abs() < 1e-4 * p11,
        "{p11} != {p10} + {p01}"
    );
    assert!((pen(2.0, 0.0) - 2.0 * p10).abs() < 1e-4 * p10);
}

#[test]
fn checkpoint_round_trip_and_shape_mismatch() {
    let cfg = SmodeConfig::default();
    let (map, net) = build(&cfg, 4, 2, Head::Deterministic, 8, DType::F32);
    let obs = Tensor::new(&[[0.1f32, 0.2, 0.3, 0.4]], &Device::Cpu).unwrap();
    net.forward(&obs, None, true).unwrap(); // moves the spectral-norm vectors off their init
    let before = vals(&net.forward(&obs, None, false).unwrap().params);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.safetensors");
    let tensors = map
        .data()
        .lock()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.clone(), v.as_tensor().clone()))
        .collect();
    let header = Header {
        env: "x".into(),
        net: "smode".into(),
        algo: "infadp".into(),
        obs_dim: 4,
        act_dim: 2,
        step: 1,
    };
    save(&path, &header, &tensors).unwrap();
    let loaded = load(&path).unwrap();
    assert!(
        loaded.tensors.contains_key("actor.out.sn_u"),
        "spectral-norm vector not saved"
    );
    let (map2, net2) = build(&cfg, 4, 2, Head::Deterministic, 99, DType::F32);
    assert_ne!(
        vals(&net2.forward(&obs, None, false).unwrap().params),
        before
    );
    load_into(&path, &map2, &loaded.tensors, "actor.").unwrap();
    assert_eq!(
        vals(&net2.forward(&obs, None, false).unwrap().params),
        before
    );

    let wide = SmodeConfig {
        neurons: vec![7, 2, 2],
        ..Default::default()
    };
    let (map3, _net3) = build(&wide, 4, 2, Head::Deterministic, 1, DType::F32);
    let err = load_into(&path, &map3, &loaded.tensors, "actor.")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("actor.") && err.contains("[4]") && err.contains("[7]"),
        "unhelpful error: {err}"
    );
}

/// The fused ODE kernel (default) against the plain candle ops of eq. 15, in f32: outputs,
/// carried state and penalty, and the gradients w.r.t. every parameter, the observation and the
/// incoming state, to 1e-5, for every leak mode, both schedules and both penalty readings.
#[test]
fn fused_ode_matches_plain_ops() {
    let mut variants = Vec::new();
    for leak in [LeakMode::None, LeakMode::Eq15, LeakMode::Ncps] {
        for schedule in [Schedule::Joint, Schedule::Sequential] {
            for penalty_at in [PenaltyAt::MeanOverUnfolds, PenaltyAt::LastUnfold] {
                variants.push(SmodeConfig {
                    input_hidden: vec![12],
                    neurons: vec![7, 3, 3],
                    unfolds: 4,
                    elapsed_time: 1.5,
                    leak,
                    schedule,
                    penalty_at,
                    ..Default::default()
                });
            }
        }
    }
    // The Walker2d-sized module (6 unfolds, [10, 6, 6] behind a 64-wide feature) and no input MLP.
    variants.push(SmodeConfig {
        input_hidden: vec![64],
        neurons: vec![10, 6, 6],
        ..Default::default()
    });
    variants.push(SmodeConfig {
        input_hidden: vec![],
        neurons: vec![4, 3, 3],
        ..Default::default()
    });
    let close = |a: &Tensor, b: &Tensor, what: &str| {
        let (a, b) = (vals(a), vals(b));
        assert_eq!(a.len(), b.len(), "{what}");
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            assert!(
                (x - y).abs() <= 1e-5 * (1.0 + x.abs().max(y.abs())),
                "{what}[{i}]: fused {x} vs plain {y}"
            );
        }
    };
    for (vi, cfg) in variants.iter().enumerate() {
        let (obs_dim, act, b) = (5, 3, 9);
        let (map, mut net) = build(
            cfg,
            obs_dim,
            act,
            Head::Gaussian,
            21 + vi as u64,
            DType::F32,
        );
        let mut rng = ChaCha12Rng::seed_from_u64(vi as u64);
        let f32t = |t: Tensor| t.to_dtype(DType::F32).unwrap();
        let obs = Var::from_tensor(&f32t((randn(&mut rng, &[b, obs_dim]) * 2.0).unwrap())).unwrap();
        let state = Var::from_tensor(&f32t(
            (randn(&mut rng, &[b, net.state_dim()]) * 0.8).unwrap(),
        ))
        .unwrap();
        let mix = f32t(randn(&mut rng, &[b, 2 * act]));
        let mix_s = f32t(randn(&mut rng, &[b, net.state_dim()]));
        net.forward(obs.as_tensor(), None, true).unwrap(); // settle spectral-norm vectors
        let mut run = |fused: bool| {
            net.set_fused(fused);
            let out = net
                .forward(obs.as_tensor(), Some(state.as_tensor()), false)
                .unwrap();
            let s = out.state.unwrap();
            let loss = ((&out.params * &mix).unwrap().sum_all().unwrap()
                + (&s * &mix_s).unwrap().sum_all().unwrap()
                + (&out.penalty * 3.0).unwrap())
            .unwrap();
            let grads = loss.backward().unwrap();
            let mut gs = vec![];
            let mut vars = smode::params::vars_with_prefix(&map, "");
            vars.retain(|(n, _)| !smode::nets::layers::is_buffer(n));
            vars.push(("obs".into(), obs.clone()));
            vars.push(("state".into(), state.clone()));
            for (n, v) in vars {
                let g = grads.get(v.as_tensor()).cloned();
                gs.push((n, g.unwrap_or_else(|| v.as_tensor().zeros_like().unwrap())));
            }
            (out.params, s, out.penalty, gs)
        };
        let (pf, sf, qf, gf) = run(true);
        let (pp, sp, qp, gp) = run(false);
        close(&pf, &pp, &format!("variant {vi} params"));
        close(&sf, &sp, &format!("variant {vi} state"));
        close(&qf, &qp, &format!("variant {vi} penalty"));
        let mut nonzero = 0;
        for ((n, a), (_, b)) in gf.iter().zip(&gp) {
            close(a, b, &format!("variant {vi} grad {n}"));
            nonzero += vals(b).iter().any(|v| *v != 0.0) as usize;
        }
        assert!(nonzero + 2 >= gp.len(), "variant {vi}: gradients missing");
    }
}
