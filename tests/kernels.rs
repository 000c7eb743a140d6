//! Fused kernels give the same values and gradients as the plain candle ops they replace.

use candle_core::{DType, Device, Tensor, Var};
use rand::{Rng, SeedableRng};
use smode::nets::kernels::{
    gelu, gelu_derivative, reversal_drive, reversal_drive_reference, synaptic_drive,
    synaptic_drive_reference,
};
use smode::nets::layers::Activation;

fn rand_t(rng: &mut rand_chacha::ChaCha12Rng, shape: &[usize], lo: f32, hi: f32) -> Tensor {
    let n: usize = shape.iter().product();
    Tensor::from_vec(
        (0..n)
            .map(|_| rng.random_range(lo..hi))
            .collect::<Vec<f32>>(),
        shape,
        &Device::Cpu,
    )
    .unwrap()
}

fn close(a: &Tensor, b: &Tensor, what: &str) {
    let a = a.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let b = b.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert!(
            (x - y).abs() <= 1e-5 * (1.0 + x.abs().max(y.abs())),
            "{what}[{i}]: fused {x} vs plain {y}"
        );
    }
}

#[test]
fn synaptic_drive_matches_plain_ops() {
    let mut rng = rand_chacha::ChaCha12Rng::seed_from_u64(3);
    for (b, n_pre, n_post) in [(1, 1, 1), (5, 7, 3), (64, 64, 4), (3, 2, 9)] {
        let x = Var::from_tensor(&rand_t(&mut rng, &[b, n_pre], -2.0, 2.0)).unwrap();
        let gamma = rand_t(&mut rng, &[n_pre, n_post], 3.0, 8.0);
        let mu = rand_t(&mut rng, &[n_pre, n_post], 0.3, 0.8);
        let w = rand_t(&mut rng, &[n_pre, n_post], 0.001, 1.0);
        let p = Var::from_tensor(&Tensor::stack(&[&gamma, &mu, &w], 0).unwrap()).unwrap();
        let mix = rand_t(&mut rng, &[b, n_post], -1.0, 1.0);
        let fused = synaptic_drive(x.as_tensor(), p.as_tensor()).unwrap();
        let plain = synaptic_drive_reference(x.as_tensor(), p.as_tensor()).unwrap();
        assert_eq!(fused.dtype(), DType::F32);
        close(&fused, &plain, "value");
        let gf = (fused * &mix)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let gp = (plain * &mix)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        close(
            gf.get(x.as_tensor()).unwrap(),
            gp.get(x.as_tensor()).unwrap(),
            "grad x",
        );
        close(
            gf.get(p.as_tensor()).unwrap(),
            gp.get(p.as_tensor()).unwrap(),
            "grad params",
        );
    }
}

#[test]
fn synaptic_drive_rejects_mismatched_shapes() {
    let x = Tensor::zeros((2, 3), DType::F32, &Device::Cpu).unwrap();
    let p = Tensor::zeros((3, 4, 2), DType::F32, &Device::Cpu).unwrap();
    assert!(synaptic_drive(&x, &p).is_err());
}

/// Values and gradients of `x ↦ Σ mix·f(x)` for the fused GELU derivative and its candle-op
/// form (`Activation::derivative_plain`).
fn gelu_derivative_pair(x: &Var, mix: &Tensor) -> [(Tensor, Tensor); 2] {
    let fused = gelu_derivative(x.as_tensor()).unwrap();
    let plain = Activation::Gelu.derivative_plain(x.as_tensor()).unwrap();
    let g = |y: &Tensor| {
        (y * mix)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap()
            .get(x.as_tensor())
            .unwrap()
            .clone()
    };
    let (gf, gp) = (g(&fused), g(&plain));
    [(fused, plain), (gf, gp)]
}

#[test]
fn gelu_derivative_matches_its_candle_op_form_f32() {
    let mut rng = rand_chacha::ChaCha12Rng::seed_from_u64(9);
    let sweep: Vec<f32> = (-2000..=2000).map(|i| i as f32 * 0.006).collect();
    let mut inputs = vec![Tensor::from_vec(sweep, (4001,), &Device::Cpu).unwrap()];
    for shape in [&[1usize, 1][..], &[3, 7], &[256, 1, 64], &[256, 64]] {
        inputs.push((rand_t(&mut rng, shape, -6.0, 6.0) * 1.5).unwrap());
    }
    inputs.push(
        Tensor::new(
            &[
                -1e4f32, -90.0, -20.0, -9.0, 0.0, 1e-30, 9.0, 20.0, 90.0, 1e4,
            ],
            &Device::Cpu,
        )
        .unwrap(),
    );
    for x in inputs {
        let mix = rand_t(&mut rng, x.dims(), -1.0, 1.0);
        let x = Var::from_tensor(&x).unwrap();
        let [(vf, vp), (gf, gp)] = gelu_derivative_pair(&x, &mix);
        assert_eq!(vf.dtype(), DType::F32);
        assert_eq!(vf.dims(), vp.dims());
        close(&vf, &vp, "gelu' value");
        close(&gf, &gp, "gelu'' (grad)");
    }
}

#[test]
fn gelu_derivative_f64_matches_and_its_grad_is_the_finite_difference() {
    let mut rng = rand_chacha::ChaCha12Rng::seed_from_u64(10);
    let x = rand_t(&mut rng, &[4, 11], -5.0, 5.0)
        .to_dtype(DType::F64)
        .unwrap();
    let mix = rand_t(&mut rng, &[4, 11], -1.0, 1.0)
        .to_dtype(DType::F64)
        .unwrap();
    let xv = Var::from_tensor(&x).unwrap();
    let [(vf, vp), (gf, gp)] = gelu_derivative_pair(&xv, &mix);
    for (a, b, what) in [(&vf, &vp, "value"), (&gf, &gp, "grad")] {
        let d = (a - b)
            .unwrap()
            .abs()
            .unwrap()
            .max_all()
            .unwrap()
            .to_scalar::<f64>()
            .unwrap();
        assert!(
            d < 1e-12,
            "f64 gelu' {what} differs from the candle-op form by {d}"
        );
    }
    // The backward is σ''(x) = φ(x)(2 − x²): central differences of the fused forward itself.
    let xs = x.flatten_all().unwrap().to_vec1::<f64>().unwrap();
    let m = mix.flatten_all().unwrap().to_vec1::<f64>().unwrap();
    let g = gf.flatten_all().unwrap().to_vec1::<f64>().unwrap();
    let h = 1e-5;
    for (i, &xi) in xs.iter().enumerate() {
        let at = |v: f64| {
            let t = Tensor::new(&[v], &Device::Cpu).unwrap();
            gelu_derivative(&t).unwrap().to_vec1::<f64>().unwrap()[0]
        };
        let fd = m[i] * (at(xi + h) - at(xi - h)) / (2.0 * h);
        assert!(
            (fd - g[i]).abs() < 1e-7,
            "x = {xi}: backward {} vs finite difference {fd}",
            g[i]
        );
    }
    // A transposed (non-contiguous) input gives the transposed result.
    let t = rand_t(&mut rng, &[6, 4], -3.0, 3.0).t().unwrap();
    assert!(!t.is_contiguous());
    close(
        &gelu_derivative(&t).unwrap(),
        &Activation::Gelu.derivative_plain(&t).unwrap(),
        "strided gelu'",
    );
}

/// Values and gradients of `x ↦ Σ mix·f(x)` for the fused GELU and candle's `gelu_erf`.
fn gelu_pair(x: &Var, mix: &Tensor) -> [(Tensor, Tensor); 2] {
    let fused = gelu(x.as_tensor()).unwrap();
    let plain = x.as_tensor().gelu_erf().unwrap();
    let gf = (&fused * mix)
        .unwrap()
        .sum_all()
        .unwrap()
        .backward()
        .unwrap();
    let gp = (&plain * mix)
        .unwrap()
        .sum_all()
        .unwrap()
        .backward()
        .unwrap();
    [
        (fused, plain),
        (
            gf.get(x.as_tensor()).unwrap().clone(),
            gp.get(x.as_tensor()).unwrap().clone(),
        ),
    ]
}

#[test]
fn gelu_matches_candle_gelu_erf_f32() {
    let mut rng = rand_chacha::ChaCha12Rng::seed_from_u64(7);
    // A dense sweep through the approximation's regimes (tails, the kink near 0, |x| ≫ 1), and
    // random batches of the sizes the critics use (odd lengths exercise the vector remainder).
    let sweep: Vec<f32> = (-2000..=2000).map(|i| i as f32 * 0.006).collect();
    let mut inputs = vec![Tensor::from_vec(sweep, (4001,), &Device::Cpu).unwrap()];
    for shape in [&[1usize, 1][..], &[3, 7], &[2, 33, 17], &[256, 256]] {
        inputs.push((rand_t(&mut rng, shape, -6.0, 6.0) * 1.5).unwrap());
    }
    inputs.push(
        Tensor::new(
            &[
                -1e4f32, -90.0, -20.0, -9.0, 0.0, 1e-30, 9.0, 20.0, 90.0, 1e4,
            ],
            &Device::Cpu,
        )
        .unwrap(),
    );
    for x in inputs {
        let mix = rand_t(&mut rng, x.dims(), -1.0, 1.0);
        let x = Var::from_tensor(&x).unwrap();
        let [(vf, vp), (gf, gp)] = gelu_pair(&x, &mix);
        assert_eq!(vf.dtype(), DType::F32);
        assert_eq!(vf.dims(), vp.dims());
        close(&vf, &vp, "gelu value");
        close(&gf, &gp, "gelu grad");
    }
}

#[test]
fn gelu_matches_candle_gelu_erf_f64_and_strided_input() {
    let mut rng = rand_chacha::ChaCha12Rng::seed_from_u64(8);
    let x = rand_t(&mut rng, &[5, 9], -5.0, 5.0)
        .to_dtype(DType::F64)
        .unwrap();
    let mix = rand_t(&mut rng, &[5, 9], -1.0, 1.0)
        .to_dtype(DType::F64)
        .unwrap();
    let x = Var::from_tensor(&x).unwrap();
    let [(vf, vp), (gf, gp)] = gelu_pair(&x, &mix);
    assert_eq!(vf.dtype(), DType::F64);
    // f64 uses libm's erf, as candle: equal to rounding.
    for (a, b) in [(&vf, &vp), (&gf, &gp)] {
        let d = (a - b).unwrap().abs().unwrap().max_all().unwrap();
        assert!(
            d.to_scalar::<f64>().unwrap() < 1e-6,
            "f64 gelu differs by {d}"
        );
    }
    // A transposed (non-contiguous) input gives the transposed result.
    let xt = rand_t(&mut rng, &[6, 4], -3.0, 3.0);
    let t = xt.t().unwrap();
    assert!(!t.is_contiguous());
    close(&gelu(&t).unwrap(), &t.gelu_erf().unwrap(), "strided gelu");
}

#[test]
fn reversal_drive_matches_plain_ops() {
    let mut rng = rand_chacha::ChaCha12Rng::seed_from_u64(4);
    for (b, n_pre, n_post) in [(1, 1, 1), (5, 7, 3), (33, 64, 12), (3, 12, 12)] {
        let x = Var::from_tensor(&rand_t(&mut rng, &[b, n_pre], -2.0, 2.0)).unwrap();
        let gamma = rand_t(&mut rng, &[n_pre, n_post], 3.0, 8.0);
        let mu = rand_t(&mut rng, &[n_pre, n_post], 0.3, 0.8);
        let w = rand_t(&mut rng, &[n_pre, n_post], 0.001, 1.3);
        let e = rand_t(&mut rng, &[n_pre, n_post], -1.0, 1.0);
        let p = Var::from_tensor(&Tensor::stack(&[&gamma, &mu, &w, &e], 0).unwrap()).unwrap();
        let mix = rand_t(&mut rng, &[b, 2 * n_post], -1.0, 1.0);
        let fused = reversal_drive(x.as_tensor(), p.as_tensor()).unwrap();
        let plain = reversal_drive_reference(x.as_tensor(), p.as_tensor()).unwrap();
        close(&fused, &plain, "value");
        let gf = (fused * &mix)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let gp = (plain * &mix)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        for (v, what) in [(&x, "grad x"), (&p, "grad params")] {
            close(
                gf.get(v.as_tensor()).unwrap(),
                gp.get(v.as_tensor()).unwrap(),
                what,
            );
        }
    }
}

/// The LTC actor with the fused synapse kernel against its plain candle ops: outputs, state and
/// the gradients w.r.t. every parameter, the observation and the incoming state (f32, 1e-5).
#[test]
fn ltc_fused_matches_plain_ops() {
    use candle_nn::VarMap;
    use smode::nets::ltc::{Ltc, LtcConfig};
    use smode::nets::{Actor, Head};
    for (vi, implicit) in [true, false].into_iter().enumerate() {
        let cfg = LtcConfig {
            input_hidden: vec![16],
            units: 9,
            implicit_param_constraints: implicit,
            ..Default::default()
        };
        let map = VarMap::new();
        let vb = smode::params::seeded_var_builder(&map, 5 + vi as u64, DType::F32);
        let mut net = Ltc::new(&cfg, 4, 3, Head::Gaussian, vb.pp("actor")).unwrap();
        let mut rng = rand_chacha::ChaCha12Rng::seed_from_u64(6);
        let obs = Var::from_tensor(&rand_t(&mut rng, &[7, 4], -2.0, 2.0)).unwrap();
        let state = Var::from_tensor(&rand_t(&mut rng, &[7, 9], -0.8, 0.8)).unwrap();
        let mix = rand_t(&mut rng, &[7, 6], -1.0, 1.0);
        let mix_s = rand_t(&mut rng, &[7, 9], -1.0, 1.0);
        let mut run = |fused: bool| {
            net.set_fused(fused);
            let out = net
                .forward(obs.as_tensor(), Some(state.as_tensor()), true)
                .unwrap();
            let s = out.state.unwrap();
            let loss = ((&out.params * &mix).unwrap().sum_all().unwrap()
                + (&s * &mix_s).unwrap().sum_all().unwrap())
            .unwrap();
            let grads = loss.backward().unwrap();
            let mut vars = smode::params::vars_with_prefix(&map, "");
            vars.push(("obs".into(), obs.clone()));
            vars.push(("state".into(), state.clone()));
            let gs: Vec<(String, Tensor)> = vars
                .into_iter()
                .map(|(n, v)| {
                    let g = grads.get(v.as_tensor()).cloned();
                    (n, g.unwrap_or_else(|| v.as_tensor().zeros_like().unwrap()))
                })
                .collect();
            (out.params, s, gs)
        };
        let (pf, sf, gf) = run(true);
        let (pp, sp, gp) = run(false);
        close(&pf, &pp, "ltc params");
        close(&sf, &sp, "ltc state");
        for ((n, a), (_, b)) in gf.iter().zip(&gp) {
            close(a, b, &format!("ltc grad {n}"));
        }
    }
}
