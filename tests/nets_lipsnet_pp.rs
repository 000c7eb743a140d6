//! LipsNet++ (src/nets/lipsnet_pp.rs): the DFT-matrix filter against a direct complex
//! rfft2/irfft2 (and rfft/irfft) computation, the identity at the initial real kernel,
//! finite-difference gradients, the window carried in the state, and save/load.

mod common;

use std::collections::HashMap;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::VarMap;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha12Rng;
use smode::checkpoint::{Header, load, load_into, save};
use smode::nets::lipsnet_pp::{LipsNetPp, LipsNetPpConfig};
use smode::nets::{Actor, Head};
use smode::params::{seeded_var_builder, vars_with_prefix};

use common::{R, grad_check, randn, vals};

type C = (f64, f64);
fn mul(a: C, b: C) -> C {
    (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0)
}
fn cis(th: f64) -> C {
    (th.cos(), th.sin())
}

/// numpy's irfft over the last axis of one row of `n/2+1` bins, ortho: the imaginary parts of DC
/// and (even n) Nyquist dropped, the rest extended Hermitian, then a full complex inverse.
fn irfft(z: &[C], n: usize) -> Vec<f64> {
    let mut full = vec![(0.0, 0.0); n];
    for (l, &v) in z.iter().enumerate().take(n / 2 + 1) {
        full[l] = v;
    }
    full[0].1 = 0.0;
    if n.is_multiple_of(2) {
        full[n / 2].1 = 0.0;
    }
    for l in n / 2 + 1..n {
        let c = full[n - l];
        full[l] = (c.0, -c.1);
    }
    (0..n)
        .map(|d| {
            let s: f64 = (0..n)
                .map(|l| {
                    mul(
                        full[l],
                        cis(std::f64::consts::TAU * (l * d) as f64 / n as f64),
                    )
                    .0
                })
                .sum();
            s / (n as f64).sqrt()
        })
        .collect()
}

/// X̃[0] of one window `x` [t][d] with kernel `w` (bins in the net's layout), computed the way
/// torch.fft does it: rfft2 → ⊙W → ifft over time → irfft over the observation axis.
fn direct_2d(x: &[Vec<f64>], w: &[C]) -> Vec<f64> {
    let (t, d) = (x.len(), x[0].len());
    let lb = d / 2 + 1;
    let norm = 1.0 / ((t * d) as f64).sqrt();
    let mut y = vec![vec![(0.0, 0.0); lb]; t];
    for k in 0..t {
        for l in 0..lb {
            let mut s = (0.0, 0.0);
            for (tt, row) in x.iter().enumerate() {
                for (dd, &v) in row.iter().enumerate() {
                    let th = -std::f64::consts::TAU
                        * ((k * tt) as f64 / t as f64 + (l * dd) as f64 / d as f64);
                    let c = cis(th);
                    s = (s.0 + v * c.0, s.1 + v * c.1);
                }
            }
            y[k][l] = mul((s.0 * norm, s.1 * norm), w[k * lb + l]);
        }
    }
    // Inverse over time at t = 0 (ortho): Σ_k Y[k, l] / √T; then the real inverse over d (ortho
    // normalisation split: 1/√T here, 1/√D in `irfft`).
    let z: Vec<C> = (0..lb)
        .map(|l| {
            let s = (0..t).fold((0.0, 0.0), |a, k| (a.0 + y[k][l].0, a.1 + y[k][l].1));
            (s.0 / (t as f64).sqrt(), s.1 / (t as f64).sqrt())
        })
        .collect();
    irfft(&z, d)
}

/// The 1-D variant over time only: per observation column, rfft → ⊙W → irfft, at t = 0.
fn direct_1d(x: &[Vec<f64>], w: &[C]) -> Vec<f64> {
    let (t, d) = (x.len(), x[0].len());
    let kb = t / 2 + 1;
    (0..d)
        .map(|dd| {
            let spec: Vec<C> = (0..kb)
                .map(|k| {
                    let s = (0..t).fold((0.0, 0.0), |a, tt| {
                        let c = cis(-std::f64::consts::TAU * (k * tt) as f64 / t as f64);
                        (a.0 + x[tt][dd] * c.0, a.1 + x[tt][dd] * c.1)
                    });
                    let s = (s.0 / (t as f64).sqrt(), s.1 / (t as f64).sqrt());
                    mul(s, w[k * d + dd])
                })
                .collect();
            irfft(&spec, t)[0]
        })
        .collect()
}

fn net(cfg: &LipsNetPpConfig, obs_dim: usize, seed: u64, map: &VarMap) -> LipsNetPp {
    net_in(cfg, obs_dim, seed, map, DType::F64)
}

fn net_in(cfg: &LipsNetPpConfig, obs_dim: usize, seed: u64, map: &VarMap, dt: DType) -> LipsNetPp {
    let vb = seeded_var_builder(map, seed, dt);
    LipsNetPp::new(cfg, obs_dim, 2, Head::Deterministic, vb.pp("actor")).unwrap()
}

fn var(map: &VarMap, name: &str) -> Var {
    map.data().lock().unwrap()[name].clone()
}

#[test]
fn the_dft_filter_matches_a_direct_complex_computation() {
    // Odd and even sizes on both axes exercise the DC and Nyquist bins.
    for (t, d, fft_2d) in [
        (4, 5, true),
        (5, 4, true),
        (6, 6, true),
        (5, 3, false),
        (4, 3, false),
    ] {
        let cfg = LipsNetPpConfig {
            window: t,
            fft_2d,
            hidden: vec![3],
            ..LipsNetPpConfig::default()
        };
        let map = VarMap::new();
        let n = net(&cfg, d, 1, &map);
        let mut rng = ChaCha12Rng::seed_from_u64(t as u64 * 10 + d as u64);
        // A random complex kernel, so every bin and both parts matter.
        let f = var(&map, "actor.filter.kernel_re").elem_count();
        let w: Vec<C> = (0..f)
            .map(|_| (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)))
            .collect();
        let re: Vec<f64> = w.iter().map(|c| c.0).collect();
        let im: Vec<f64> = w.iter().map(|c| c.1).collect();
        var(&map, "actor.filter.kernel_re")
            .set(&Tensor::new(re, &Device::Cpu).unwrap())
            .unwrap();
        var(&map, "actor.filter.kernel_im")
            .set(&Tensor::new(im, &Device::Cpu).unwrap())
            .unwrap();
        let windows: Vec<Vec<Vec<f64>>> = (0..3)
            .map(|_| {
                (0..t)
                    .map(|_| (0..d).map(|_| rng.random_range(-2.0..2.0)).collect())
                    .collect()
            })
            .collect();
        let flat: Vec<f64> = windows.iter().flatten().flatten().copied().collect();
        let x = Tensor::from_vec(flat, (3, t * d), &Device::Cpu).unwrap();
        let got = n.filter(&x).unwrap().to_vec2::<f64>().unwrap();
        for (b, win) in windows.iter().enumerate() {
            let want = if fft_2d {
                direct_2d(win, &w)
            } else {
                direct_1d(win, &w)
            };
            for (g, w) in got[b].iter().zip(&want) {
                assert!(
                    (g - w).abs() < 1e-10,
                    "T {t} D {d} 2d {fft_2d}: {:?} vs {want:?}",
                    got[b]
                );
            }
        }
    }
}

#[test]
fn a_real_unit_kernel_passes_the_current_observation_through() {
    for fft_2d in [true, false] {
        let cfg = LipsNetPpConfig {
            window: 4,
            fft_2d,
            kernel_scale: 0.0,
            hidden: vec![3],
            ..LipsNetPpConfig::default()
        };
        let map = VarMap::new();
        let n = net(&cfg, 3, 2, &map);
        let x = randn(&mut ChaCha12Rng::seed_from_u64(4), &[2, 12]);
        let y = vals(&n.filter(&x).unwrap());
        let cur: Vec<f64> = x
            .to_vec2::<f64>()
            .unwrap()
            .iter()
            .flat_map(|r| r[..3].to_vec())
            .collect();
        for (a, b) in y.iter().zip(&cur) {
            assert!((a - b).abs() < 1e-12, "2d {fft_2d}: {y:?} vs {cur:?}");
        }
    }
}

#[test]
fn gradients_match_finite_differences() {
    for fft_2d in [true, false] {
        let cfg = LipsNetPpConfig {
            window: 3,
            fft_2d,
            hidden: vec![4],
            // λ_k's term sees the filtered input detached (as the reference), so its gradient
            // ignores the kernel by design; its value is checked below.
            lambda_t: 0.2,
            lambda_k: 0.0,
            ..LipsNetPpConfig::default()
        };
        let map = VarMap::new();
        let n = net(&cfg, 3, 5, &map);
        let mut rng = ChaCha12Rng::seed_from_u64(9);
        let obs = Var::from_tensor(&randn(&mut rng, &[2, 3])).unwrap();
        let st = Var::from_tensor(&randn(&mut rng, &[2, 6])).unwrap();
        let (r1, r2) = (randn(&mut rng, &[2, 2]), randn(&mut rng, &[2, 6]));
        let loss = || -> R<Tensor> {
            let (y, s, p) = n.forward_raw(obs.as_tensor(), Some(st.as_tensor()), true)?;
            (y * &r1)?.sum_all()? + (s.expect("a window state") * &r2)?.sum_all()? + p
        };
        let checked = grad_check(
            &format!("LipsNet++ 2d {fft_2d}"),
            &map,
            &[("obs", &obs), ("state", &st)],
            &loss,
        );
        assert!(checked > 40);
    }
}

#[test]
fn the_penalty_is_the_kernel_energy_plus_the_controller_jacobian_norm() {
    let base = LipsNetPpConfig {
        window: 3,
        hidden: vec![4],
        lambda_t: 0.2,
        lambda_k: 0.0,
        ..LipsNetPpConfig::default()
    };
    let map = VarMap::new();
    let n = net(&base, 3, 5, &map);
    let mut rng = ChaCha12Rng::seed_from_u64(1);
    let obs = randn(&mut rng, &[2, 3]);
    let st = randn(&mut rng, &[2, 6]);
    let energy: f64 = ["actor.filter.kernel_re", "actor.filter.kernel_im"]
        .iter()
        .flat_map(|k| vals(var(&map, k).as_tensor()))
        .map(|w| w * w)
        .sum();
    let pen = |n: &LipsNetPp| {
        n.forward_raw(&obs, Some(&st), true)
            .unwrap()
            .2
            .to_scalar::<f64>()
            .unwrap()
    };
    assert!((pen(&n) - 0.2 * energy).abs() < 1e-12);
    // λ_k = 0.5: plus half the batch mean of ‖∂MLP/∂x‖_F at the filtered input, here by central
    // differences of the raw output with the filter fixed.
    let map2 = VarMap::new();
    let n2 = net(
        &LipsNetPpConfig {
            lambda_k: 0.5,
            ..base
        },
        3,
        5,
        &map2,
    );
    let filtered = n2.filter(&n2.window(&obs, Some(&st)).unwrap()).unwrap();
    let f = filtered.to_vec2::<f64>().unwrap();
    let h = 1e-6;
    let mut norms = 0.0;
    for row in &f {
        let mut sq = 0.0;
        for i in 0..3 {
            let at = |dx: f64| {
                let mut r = row.clone();
                r[i] += dx;
                let x = Tensor::from_vec(r, (1, 3), &Device::Cpu).unwrap();
                n2_controller(&map2, &x)
            };
            let (p, m) = (at(h), at(-h));
            sq += p
                .iter()
                .zip(&m)
                .map(|(a, b)| ((a - b) / (2.0 * h)).powi(2))
                .sum::<f64>();
        }
        norms += sq.sqrt() / 2.0;
    }
    let want = 0.2 * energy + 0.5 * norms;
    assert!((pen(&n2) - want).abs() < 1e-6, "{} vs {want}", pen(&n2));
}

/// The controller MLP of the net in `map` on filtered inputs `x`, through a window-1 twin that
/// shares its weights: with T = 1 and a unit real kernel the filter is the identity.
fn n2_controller(map: &VarMap, x: &Tensor) -> Vec<f64> {
    let cfg = LipsNetPpConfig {
        window: 1,
        hidden: vec![4],
        kernel_scale: 0.0,
        ..LipsNetPpConfig::default()
    };
    let twin_map = VarMap::new();
    let twin = net(&cfg, 3, 5, &twin_map);
    for (name, v) in vars_with_prefix(&twin_map, "") {
        if name.contains(".mlp.") {
            v.set(var(map, &name).as_tensor()).unwrap();
        }
    }
    vals(&twin.forward_raw(x, None, false).unwrap().0)
}

#[test]
fn the_state_is_the_window_and_a_stored_state_replays_the_sequence() {
    let cfg = LipsNetPpConfig {
        window: 3,
        hidden: vec![4],
        ..LipsNetPpConfig::default()
    };
    let map = VarMap::new();
    let n = net(&cfg, 2, 3, &map);
    assert_eq!(n.state_dim(), 4);
    let obs: Vec<Tensor> = (0..5)
        .map(|i| Tensor::new(&[[i as f64, -(i as f64) * 0.5]], &Device::Cpu).unwrap())
        .collect();
    let mut state: Option<Tensor> = None;
    let mut states = Vec::new();
    let mut outs = Vec::new();
    for o in &obs {
        states.push(state.clone());
        let (y, s, _) = n.forward_raw(o, state.as_ref(), false).unwrap();
        outs.push(vals(&y));
        state = s;
    }
    // After o_3: the window's past is (o_3, o_2), newest first.
    let s4 = vals(states[4].as_ref().unwrap());
    assert_eq!(s4, vec![3.0, -1.5, 2.0, -1.0]);
    // Started from the stored state at step 4, the actor gives the sequence's output there.
    let (y, _, _) = n.forward_raw(&obs[4], states[4].as_ref(), false).unwrap();
    assert_eq!(vals(&y), outs[4]);
}

#[test]
fn save_and_load_round_trip_and_a_bad_window_is_refused() {
    let cfg = LipsNetPpConfig {
        window: 4,
        hidden: vec![5],
        ..LipsNetPpConfig::default()
    };
    let obs = randn(&mut ChaCha12Rng::seed_from_u64(2), &[2, 3]);
    let st = randn(&mut ChaCha12Rng::seed_from_u64(3), &[2, 9]);
    let (obs, st) = (
        obs.to_dtype(DType::F32).unwrap(),
        st.to_dtype(DType::F32).unwrap(),
    );
    let out = |n: &LipsNetPp| {
        let (y, s, p) = n.forward_raw(&obs, Some(&st), false).unwrap();
        let mut v = vals(&y);
        v.extend(vals(&s.unwrap()));
        v.push(p.to_dtype(DType::F64).unwrap().to_scalar::<f64>().unwrap());
        v
    };
    let map1 = VarMap::new();
    let want = out(&net_in(&cfg, 3, 1, &map1, DType::F32));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ck.safetensors");
    let all: HashMap<String, Tensor> = vars_with_prefix(&map1, "")
        .into_iter()
        .map(|(n, v)| (n, v.as_tensor().clone()))
        .collect();
    let header = Header {
        env: "lqr".into(),
        net: "lipsnet-pp".into(),
        algo: "infadp".into(),
        obs_dim: 3,
        act_dim: 2,
        step: 1,
    };
    save(&path, &header, &all).unwrap();
    let map2 = VarMap::new();
    let n2 = net_in(&cfg, 3, 2, &map2, DType::F32);
    assert_ne!(out(&n2), want, "another seed gives another net");
    load_into(&path, &map2, &load(&path).unwrap().tensors, "actor.").unwrap();
    assert_eq!(out(&n2), want);

    let bad = LipsNetPpConfig { window: 0, ..cfg };
    let e = bad.validate().unwrap_err();
    assert!(
        e.starts_with("nets.lipsnet_pp.window must be between 1 and 1000"),
        "{e}"
    );
}
