//! Fused kernels give the same values and gradients as the plain candle ops they replace.

use candle_core::{DType, Device, Tensor, Var};
use rand::{Rng, SeedableRng};
use smode::nets::kernels::{synaptic_drive, synaptic_drive_reference};

fn rand_t(rng: &mut rand::rngs::StdRng, shape: &[usize], lo: f32, hi: f32) -> Tensor {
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
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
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
