//! LTC (ncps) and LipsNet actors: gradients against finite differences, the LipsNet Jacobian,
//! checkpoint round trips, and the LTC cell against a trace recorded from the ncps library
//! (tests/fixtures/ncps_ltc.json, made by tools/record_ncps.py).

use std::collections::HashMap;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::VarMap;
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use smode::checkpoint::{Header, load, load_into, save};
use smode::nets::lipsnet::{JacobianOrder, LipsNet, LipsNetConfig};
use smode::nets::ltc::{Ltc, LtcConfig};
use smode::nets::{Activation, Actor, Head};
use smode::params::{seeded_var_builder, vars_with_prefix};

mod common;
use common::{R, grad_check, randn, vals};

fn small_ltc_cfg() -> LtcConfig {
    LtcConfig {
        input_hidden: vec![4],
        input_activation: Activation::Tanh,
        units: 4,
        ..LtcConfig::default()
    }
}

#[test]
fn ltc_gradients_match_finite_differences() {
    for (head, cfg) in [
        (Head::Deterministic, small_ltc_cfg()),
        (
            Head::Gaussian,
            LtcConfig {
                input_last_linear: false,
                input_activation: Activation::Gelu,
                ..small_ltc_cfg()
            },
        ),
        (
            Head::Deterministic,
            LtcConfig {
                implicit_param_constraints: false,
                input_hidden: vec![],
                unfolds: 3,
                elapsed_time: 0.7,
                ..small_ltc_cfg()
            },
        ),
    ] {
        let map = VarMap::new();
        let vb = seeded_var_builder(&map, 3, DType::F64);
        let net = Ltc::new(&cfg, 3, 2, head, vb.pp("actor")).unwrap();
        let mut rng = ChaCha12Rng::seed_from_u64(7);
        let obs = Var::from_tensor(&randn(&mut rng, &[2, 3])).unwrap();
        let s0 = Var::from_tensor(&(randn(&mut rng, &[2, 4]) * 0.5).unwrap()).unwrap();
        let out_dim = head.out_dim(2);
        let r1 = randn(&mut rng, &[2, out_dim]);
        let r2 = randn(&mut rng, &[2, 4]);
        let loss = || -> R<Tensor> {
            let (y, s, p) = net.forward_raw(obs.as_tensor(), Some(s0.as_tensor()), true)?;
            assert_eq!(y.dims(), &[2, out_dim]);
            let s = s.expect("LTC returns a state");
            (y * &r1)?.sum_all()? + (s * &r2)?.sum_all()? + p
        };
        let n = grad_check(
            &format!("LTC {head:?} {cfg:?}"),
            &map,
            &[("obs", &obs), ("state", &s0)],
            &loss,
        );
        assert!(n > 50);
        let (_, _, p) = net.forward_raw(obs.as_tensor(), None, true).unwrap();
        assert_eq!(p.to_scalar::<f64>().unwrap(), 0.0, "LTC penalty is zero");
    }
}

fn lipsnet_cases() -> Vec<(&'static str, Head, LipsNetConfig)> {
    vec![
        (
            "L gelu det (output-side J)",
            Head::Deterministic,
            LipsNetConfig {
                hidden: vec![5, 4],
                k_hidden: vec![3],
                lambda: 0.3,
                ..LipsNetConfig::default()
            },
        ),
        (
            "L tanh gauss (input-side J)",
            Head::Gaussian,
            LipsNetConfig {
                hidden: vec![4, 3],
                activation: Activation::Tanh,
                k_hidden: vec![3, 2],
                lambda: 0.3,
                ..LipsNetConfig::default()
            },
        ),
        (
            "G gelu det",
            Head::Deterministic,
            LipsNetConfig {
                hidden: vec![4],
                local_lips: false,
                k_init: 0.4,
                lambda: 0.3,
                ..LipsNetConfig::default()
            },
        ),
    ]
}

#[test]
fn lipsnet_gradients_match_finite_differences() {
    for (what, head, cfg) in lipsnet_cases() {
        let map = VarMap::new();
        let vb = seeded_var_builder(&map, 11, DType::F64);
        let net = LipsNet::new(&cfg, 3, 2, head, vb.pp("actor")).unwrap();
        let mut rng = ChaCha12Rng::seed_from_u64(5);
        let obs = Var::from_tensor(&randn(&mut rng, &[3, 3])).unwrap();
        let out_dim = head.out_dim(2);
        let r = randn(&mut rng, &[3, out_dim]);
        let out_loss = || -> R<Tensor> {
            let (y, s, _) = net.forward_raw(obs.as_tensor(), None, true)?;
            assert!(s.is_none());
            assert_eq!(y.dims(), &[3, out_dim]);
            (y * &r)?.sum_all()
        };
        grad_check(
            &format!("LipsNet {what} output"),
            &map,
            &[("obs", &obs)],
            &out_loss,
        );
        let pen_loss = || -> R<Tensor> { Ok(net.forward_raw(obs.as_tensor(), None, true)?.2) };
        let extra: &[(&str, &Var)] = if cfg.local_lips {
            &[("obs", &obs)]
        } else {
            &[]
        };
        grad_check(&format!("LipsNet {what} penalty"), &map, extra, &pen_loss);
        // The penalty is λ·mean(K²).
        let k = net.k_value(obs.as_tensor()).unwrap();
        assert_eq!(k.dims(), &[3, 1]);
        let want = cfg.lambda * vals(&k).iter().map(|k| k * k).sum::<f64>() / 3.0;
        let got = pen_loss().unwrap().to_scalar::<f64>().unwrap();
        assert!(
            (got - want).abs() < 1e-12,
            "{what}: penalty {got} vs {want}"
        );
    }
}

#[test]
fn lipsnet_jacobian_matches_finite_differences() {
    let mut cases = lipsnet_cases();
    cases.push((
        "G relu det",
        Head::Deterministic,
        LipsNetConfig {
            hidden: vec![6, 5],
            activation: Activation::Relu,
            local_lips: false,
            ..LipsNetConfig::default()
        },
    ));
    for (what, head, cfg) in cases {
        let map = VarMap::new();
        let vb = seeded_var_builder(&map, 2, DType::F64);
        let net = LipsNet::new(&cfg, 3, 2, head, vb).unwrap();
        let mut rng = ChaCha12Rng::seed_from_u64(9);
        let (b, n_in, n_out) = (4, 3, head.out_dim(2));
        let obs = randn(&mut rng, &[b, n_in]);
        let x = vals(&obs);
        let h = 1e-6;
        let mut fd = vec![0.0; b * n_out * n_in];
        for i in 0..n_in {
            let shifted = |d: f64| {
                let mut xs = x.clone();
                for s in 0..b {
                    xs[s * n_in + i] += d;
                }
                vals(
                    &net.f_raw(&Tensor::from_vec(xs, (b, n_in), &Device::Cpu).unwrap())
                        .unwrap(),
                )
            };
            let (p, m) = (shifted(h), shifted(-h));
            for s in 0..b {
                for o in 0..n_out {
                    fd[(s * n_out + o) * n_in + i] =
                        (p[s * n_out + o] - m[s * n_out + o]) / (2.0 * h);
                }
            }
        }
        for order in [
            None,
            Some(JacobianOrder::InputSide),
            Some(JacobianOrder::OutputSide),
        ] {
            let j = match order {
                None => net.jacobian(&obs).unwrap(),
                Some(o) => net.jacobian_with(&obs, o).unwrap(),
            };
            assert_eq!(j.dims(), &[b, n_out, n_in], "{what} {order:?}");
            for (k, (a, e)) in vals(&j).iter().zip(&fd).enumerate() {
                assert!(
                    (a - e).abs() < 1e-6 * (1.0 + e.abs()),
                    "{what} {order:?}: J[{k}] = {a}, finite differences {e}"
                );
            }
        }
        // MGN: with the ε small, ‖K⁻¹·output‖ relates to f_raw by the per-sample norm of J.
        let (y, k) = net.mgn(&obs).unwrap();
        let j = vals(&net.jacobian(&obs).unwrap());
        let f = vals(&net.f_raw(&obs).unwrap());
        let (y, k) = (vals(&y), vals(&k));
        for s in 0..b {
            let norm = j[s * n_out * n_in..(s + 1) * n_out * n_in]
                .iter()
                .map(|v| v * v)
                .sum::<f64>()
                .sqrt();
            for o in 0..n_out {
                let want = k[s] * f[s * n_out + o] / (norm + cfg.eps);
                assert!(
                    (y[s * n_out + o] - want).abs() < 1e-12,
                    "{what}: MGN output"
                );
            }
        }
    }
}

#[test]
fn lipsnet_init_and_parameter_groups() {
    // K-net parameters live under k_net., f_raw's under f_net.
    let map = VarMap::new();
    let cfg = LipsNetConfig::default();
    let net = LipsNet::new(
        &cfg,
        6,
        2,
        Head::Deterministic,
        seeded_var_builder(&map, 1, DType::F64).pp("actor"),
    )
    .unwrap();
    let names: Vec<String> = vars_with_prefix(&map, "")
        .into_iter()
        .map(|(n, _)| n)
        .collect();
    assert_eq!(
        names,
        [
            "actor.f_net.0.bias",
            "actor.f_net.0.weight",
            "actor.f_net.1.bias",
            "actor.f_net.1.weight",
            "actor.f_net.2.bias",
            "actor.f_net.2.weight",
            "actor.k_net.0.bias",
            "actor.k_net.0.weight",
            "actor.k_net.1.bias",
            "actor.k_net.1.weight",
        ]
    );
    // GOPS adds k_init to the last bias: K starts near softplus(k_init ± small).
    let obs = Tensor::zeros((5, 6), DType::F64, &Device::Cpu).unwrap();
    let sp = |x: f64| (1.0 + x.exp()).ln();
    for k in vals(&net.k_value(&obs).unwrap()) {
        assert!(k > sp(1.0 - 1.0) && k < sp(1.0 + 1.0), "initial K {k}");
    }
    let last_b = vals(
        &vars_with_prefix(&map, "actor.k_net.1.bias")[0]
            .1
            .as_tensor()
            .clone(),
    );
    let bound = 1.0 / (32f64).sqrt();
    assert!(
        last_b.iter().all(|b| (b - 1.0).abs() <= bound),
        "{last_b:?}"
    );

    // LipsNet-G: one scalar k = k_init, K = softplus(k_init) for every sample.
    let map = VarMap::new();
    let cfg_g = LipsNetConfig {
        local_lips: false,
        ..LipsNetConfig::default()
    };
    let net = LipsNet::new(
        &cfg_g,
        6,
        2,
        Head::Gaussian,
        seeded_var_builder(&map, 1, DType::F64),
    )
    .unwrap();
    let k_vars = vars_with_prefix(&map, "k_net.");
    assert_eq!(k_vars.len(), 1);
    assert_eq!(vals(k_vars[0].1.as_tensor()), vec![1.0]);
    for k in vals(&net.k_value(&obs).unwrap()) {
        assert!((k - sp(1.0)).abs() < 1e-12);
    }
    let (y, _, p) = net.forward_raw(&obs, None, false).unwrap();
    assert_eq!(y.dims(), &[5, 4]);
    assert!((p.to_scalar::<f64>().unwrap() - 1e-3 * sp(1.0).powi(2)).abs() < 1e-12);

    // GOPS weight init: Xavier-normal before gelu/tanh, Kaiming-normal before ReLU.
    for (act, want) in [
        (Activation::Gelu, (2.0 / 512.0f64).sqrt()),
        (Activation::Relu, (2.0 / 256.0f64).sqrt()),
    ] {
        let map = VarMap::new();
        let cfg = LipsNetConfig {
            hidden: vec![256, 256],
            activation: act,
            ..LipsNetConfig::default()
        };
        LipsNet::new(
            &cfg,
            4,
            1,
            Head::Deterministic,
            seeded_var_builder(&map, 4, DType::F64),
        )
        .unwrap();
        let w = vals(vars_with_prefix(&map, "f_net.1.weight")[0].1.as_tensor());
        let std = (w.iter().map(|x| x * x).sum::<f64>() / w.len() as f64).sqrt();
        assert!(
            (std / want - 1.0).abs() < 0.02,
            "{act:?}: std {std} vs {want}"
        );
    }
}

#[test]
fn ltc_init_state_and_config() {
    let map = VarMap::new();
    let cfg = LtcConfig {
        units: 64,
        input_hidden: vec![8],
        ..LtcConfig::default()
    };
    let net = Ltc::new(
        &cfg,
        40,
        3,
        Head::Deterministic,
        seeded_var_builder(&map, 1, DType::F64).pp("a"),
    )
    .unwrap();
    assert_eq!(net.state_dim(), 64);
    let get = |n: &str| {
        vals(
            vars_with_prefix(&map, &format!("a.cell.{n}"))[0]
                .1
                .as_tensor(),
        )
    };
    // ncps FullyConnected polarities: ±1, −1 with probability 1/3.
    for (name, n) in [("erev", 64 * 64), ("sensory_erev", 8 * 64)] {
        let e = get(name);
        assert_eq!(e.len(), n);
        assert!(e.iter().all(|&x| x == 1.0 || x == -1.0));
        let neg = e.iter().filter(|&&x| x < 0.0).count() as f64 / n as f64;
        assert!((neg - 1.0 / 3.0).abs() < 0.06, "{name}: {neg} negative");
    }
    // ncps _init_ranges on the raw parameters.
    for (name, lo, hi) in [
        ("gleak", 0.001, 1.0),
        ("vleak", -0.2, 0.2),
        ("cm", 0.4, 0.6),
        ("w", 0.001, 1.0),
        ("sigma", 3.0, 8.0),
        ("mu", 0.3, 0.8),
        ("sensory_w", 0.001, 1.0),
        ("sensory_sigma", 3.0, 8.0),
        ("sensory_mu", 0.3, 0.8),
    ] {
        let v = get(name);
        assert!(v.iter().all(|&x| x >= lo && x < hi), "{name}");
    }
    assert!(get("input_w").iter().all(|&x| x == 1.0) && get("input_w").len() == 8);
    assert!(get("input_b").iter().all(|&x| x == 0.0));
    assert!(get("output_w").iter().all(|&x| x == 1.0) && get("output_w").len() == 3);
    assert!(get("output_b").iter().all(|&x| x == 0.0));
    assert!(
        vars_with_prefix(&map, "a.out.").is_empty(),
        "no output layer"
    );

    // Carried state changes the output; reset_state_every_step ignores it.
    let mut rng = ChaCha12Rng::seed_from_u64(1);
    let obs = randn(&mut rng, &[2, 40]);
    let s = randn(&mut rng, &[2, 64]);
    let run = |net: &Ltc, s: Option<&Tensor>| vals(&net.forward_raw(&obs, s, false).unwrap().0);
    assert_ne!(run(&net, None), run(&net, Some(&s)));
    let cfg_r = LtcConfig {
        reset_state_every_step: true,
        ..cfg.clone()
    };
    let net_r = Ltc::new(
        &cfg_r,
        40,
        3,
        Head::Deterministic,
        seeded_var_builder(&map, 1, DType::F64).pp("a"),
    )
    .unwrap();
    assert_eq!(run(&net_r, Some(&s)), run(&net, None));

    // Defaults, automatic units, Gaussian head width, validation.
    let d = LtcConfig::default();
    assert_eq!((d.units_for(1), d.units_for(6)), (8, 12));
    assert_eq!((d.unfolds, d.elapsed_time), (6, 1.0));
    assert!(d.implicit_param_constraints && !d.reset_state_every_step);
    let map = VarMap::new();
    let g = Ltc::new(
        &d,
        5,
        6,
        Head::Gaussian,
        seeded_var_builder(&map, 1, DType::F32),
    )
    .unwrap();
    let (y, st, _) = g
        .forward_raw(
            &Tensor::zeros((3, 5), DType::F32, &Device::Cpu).unwrap(),
            None,
            true,
        )
        .unwrap();
    assert_eq!(y.dims(), &[3, 12]);
    assert_eq!(st.unwrap().dims(), &[3, 12]);
    let too_few = LtcConfig {
        units: 2,
        ..LtcConfig::default()
    };
    let err = Ltc::new(
        &too_few,
        5,
        3,
        Head::Deterministic,
        seeded_var_builder(&VarMap::new(), 1, DType::F32),
    )
    .err()
    .expect("units < act_dim fails");
    assert!(err.to_string().contains("units = 2"), "{err}");
    assert!(
        LtcConfig {
            unfolds: 0,
            ..d.clone()
        }
        .validate()
        .is_err()
    );
    assert!(
        LtcConfig {
            elapsed_time: 0.0,
            ..d.clone()
        }
        .validate()
        .is_err()
    );
    let parsed: LtcConfig = serde_json::from_str("{}").unwrap();
    assert_eq!(parsed, d);
    assert!(serde_json::from_str::<LtcConfig>(r#"{"unit": 3}"#).is_err());
    let parsed: LipsNetConfig = serde_json::from_str(r#"{"local_lips": false}"#).unwrap();
    assert!(!parsed.local_lips && parsed.k_hidden == vec![32]);
    assert!(serde_json::from_str::<LipsNetConfig>(r#"{"lambda_": 1}"#).is_err());
    let l = LipsNetConfig::default();
    assert!(
        LipsNetConfig {
            eps: 0.0,
            ..l.clone()
        }
        .validate()
        .is_err()
    );
    assert!(
        LipsNetConfig {
            lambda: -1.0,
            ..l.clone()
        }
        .validate()
        .is_err()
    );
    assert!(
        LipsNetConfig {
            k_lr: 0.0,
            ..l.clone()
        }
        .validate()
        .is_err()
    );
    assert_eq!((l.lambda, l.eps, l.k_init), (1e-3, 1e-4, 1.0));
}

fn all_tensors(map: &VarMap) -> HashMap<String, Tensor> {
    vars_with_prefix(map, "")
        .into_iter()
        .map(|(n, v)| (n, v.as_tensor().clone()))
        .collect()
}

/// Build with seed 1, save, rebuild with seed 2, load: identical outputs. Then a differently
/// shaped net must refuse the checkpoint, naming the tensor and both shapes.
fn roundtrip(net_name: &str, build: &dyn Fn(&VarMap, u64, bool) -> Box<dyn Actor>, obs: &Tensor) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ckpt.safetensors");
    let map1 = VarMap::new();
    let net1 = build(&map1, 1, false);
    let state = if net1.state_dim() > 0 {
        Some(
            (Tensor::ones(
                (obs.dim(0).unwrap(), net1.state_dim()),
                DType::F32,
                &Device::Cpu,
            )
            .unwrap()
                * 0.3)
                .unwrap(),
        )
    } else {
        None
    };
    let out = |net: &dyn Actor| {
        let (y, s, p) = net.forward_raw(obs, state.as_ref(), false).unwrap();
        let mut v = vals(&y);
        if let Some(s) = s {
            v.extend(vals(&s));
        }
        v.push(p.to_scalar::<f32>().unwrap() as f64);
        v
    };
    let want = out(net1.as_ref());
    let header = Header {
        env: "lqr".into(),
        net: net_name.into(),
        algo: "infadp".into(),
        obs_dim: obs.dim(1).unwrap(),
        act_dim: 2,
        step: 7,
    };
    save(&path, &header, &all_tensors(&map1)).unwrap();
    let loaded = load(&path).unwrap();
    assert_eq!(loaded.meta.get("net").map(String::as_str), Some(net_name));
    let map2 = VarMap::new();
    let net2 = build(&map2, 2, false);
    assert_ne!(
        out(net2.as_ref()),
        want,
        "{net_name}: another seed gives another net"
    );
    load_into(&path, &map2, &loaded.tensors, "actor.").unwrap();
    assert_eq!(out(net2.as_ref()), want, "{net_name}: loaded net differs");

    let map3 = VarMap::new();
    let _net3 = build(&map3, 1, true);
    let err = load_into(&path, &map3, &loaded.tensors, "actor.")
        .expect_err("a differently shaped net must not load")
        .to_string();
    let (name, got, want) = vars_with_prefix(&map3, "actor.")
        .into_iter()
        .find_map(|(n, v)| {
            let t = &loaded.tensors[&n];
            (t.dims() != v.dims()).then(|| (n, t.dims().to_vec(), v.dims().to_vec()))
        })
        .expect("some tensor differs in shape");
    for part in [name.clone(), format!("{got:?}"), format!("{want:?}")] {
        assert!(
            err.contains(&part),
            "{net_name}: error {err:?} lacks {part}"
        );
    }
}

#[test]
fn checkpoint_roundtrip_and_shape_mismatch() {
    let mut rng = ChaCha12Rng::seed_from_u64(3);
    let obs = randn(&mut rng, &[4, 5]).to_dtype(DType::F32).unwrap();
    roundtrip(
        "ltc",
        &|map, seed, other| {
            let cfg = LtcConfig {
                input_hidden: vec![8, 8],
                units: if other { 7 } else { 6 },
                ..LtcConfig::default()
            };
            let vb = seeded_var_builder(map, seed, DType::F32).pp("actor");
            Box::new(Ltc::new(&cfg, 5, 2, Head::Gaussian, vb).unwrap())
        },
        &obs,
    );
    for local in [true, false] {
        roundtrip(
            "lipsnet",
            &|map, seed, other| {
                let cfg = LipsNetConfig {
                    hidden: vec![if other { 9 } else { 8 }, 8],
                    local_lips: local,
                    ..LipsNetConfig::default()
                };
                let vb = seeded_var_builder(map, seed, DType::F32).pp("actor");
                Box::new(LipsNet::new(&cfg, 5, 2, Head::Deterministic, vb).unwrap())
            },
            &obs,
        );
    }
}

#[derive(serde::Deserialize)]
struct Param {
    shape: Vec<usize>,
    data: Vec<f64>,
}

#[derive(serde::Deserialize)]
struct NcpsCase {
    implicit_param_constraints: bool,
    ode_unfolds: usize,
    elapsed_time: f64,
    in_features: usize,
    units: usize,
    motor: usize,
    params: HashMap<String, Param>,
    inputs: Vec<Vec<Vec<f64>>>,
    outputs: Vec<Vec<Vec<f64>>>,
    states: Vec<Vec<Vec<f64>>>,
}

#[derive(serde::Deserialize)]
struct NcpsFixture {
    cases: Vec<NcpsCase>,
}

fn mat(rows: &[Vec<f64>]) -> Tensor {
    let (r, c) = (rows.len(), rows[0].len());
    Tensor::from_vec(rows.concat(), (r, c), &Device::Cpu).unwrap()
}

#[test]
fn ltc_matches_ncps_reference_trace() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/ncps_ltc.json"
    ))
    .expect("tests/fixtures/ncps_ltc.json (tools/record_ncps.py)");
    let fx: NcpsFixture = serde_json::from_str(&text).unwrap();
    assert!(fx.cases.len() >= 2);
    for (c, case) in fx.cases.iter().enumerate() {
        let cfg = LtcConfig {
            input_hidden: vec![],
            units: case.units,
            unfolds: case.ode_unfolds,
            elapsed_time: case.elapsed_time,
            implicit_param_constraints: case.implicit_param_constraints,
            ..LtcConfig::default()
        };
        let map = VarMap::new();
        let net = Ltc::new(
            &cfg,
            case.in_features,
            case.motor,
            Head::Deterministic,
            seeded_var_builder(&map, 0, DType::F64),
        )
        .unwrap();
        let vars = vars_with_prefix(&map, "");
        assert_eq!(
            vars.len(),
            case.params.len(),
            "case {c}: parameter sets differ"
        );
        for (name, var) in &vars {
            let key = name.strip_prefix("cell.").expect("only cell parameters");
            let p = case
                .params
                .get(key)
                .unwrap_or_else(|| panic!("case {c}: ncps has no {key}"));
            assert_eq!(var.dims(), p.shape.as_slice(), "case {c}: {key}");
            var.set(&Tensor::from_vec(p.data.clone(), p.shape.as_slice(), &Device::Cpu).unwrap())
                .unwrap();
        }
        let mut state: Option<Tensor> = None;
        let mut worst = 0f64;
        for t in 0..case.inputs.len() {
            let (y, s, _) = net
                .forward_raw(&mat(&case.inputs[t]), state.as_ref(), false)
                .unwrap();
            let s = s.unwrap();
            for (got, want) in [(&y, &case.outputs[t]), (&s, &case.states[t])] {
                for (a, b) in vals(got).iter().zip(want.concat()) {
                    worst = worst.max((a - b).abs());
                    assert!((a - b).abs() < 1e-5, "case {c} step {t}: {a} vs ncps {b}");
                }
            }
            state = Some(s);
        }
        // The trace must actually move (not a zero fixture) and agree far below tolerance in f64.
        let last = case.states.last().unwrap().concat();
        assert!(
            last.iter().any(|v| v.abs() > 1e-2),
            "case {c}: trivial trace"
        );
        assert!(worst < 1e-9, "case {c}: worst error {worst}");
    }
}
