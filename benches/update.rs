//! One DSAC-T update (twin distributional critics [256, 256, 256] GELU, batch 256, the paper's
//! settings) per actor network, one thread:
//!   update_ms dsac <net>@<obs>x<act> <median>   (four fields, as issue 8 asks)
//! Walker2d sizes (obs 17, act 6) and Humanoid sizes (obs 348, act 17).
//! Run: cargo bench --bench update   (compare: python3 ../shared/bench/torch_update.py --threads 1)
//! SMODE_BENCH_NETS=mlp,smode picks actors; SMODE_PLAIN_KERNELS=1 runs the plain candle ops.

use std::time::Instant;

use candle_core::{DType, Device, Tensor};
use smode::algos::dsac::{Dsac, DsacConfig};
use smode::algos::replay::Batch;
use smode::nets::NetsConfig;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn main() -> anyhow::Result<()> {
    // SAFETY: set before any thread or tensor op exists.
    unsafe { std::env::set_var("RAYON_NUM_THREADS", "1") };
    let iters: usize = std::env::var("SMODE_BENCH_ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(30);
    for (obs_dim, act_dim, neurons) in [(17usize, 6usize, [10usize, 6, 6]), (348, 17, [20, 17, 17])]
    {
        let mut nets = NetsConfig::default();
        nets.mlp.hidden = vec![256, 256, 256];
        nets.smode.input_hidden = vec![256, 256, 256];
        nets.smode.neurons = neurons.to_vec();
        nets.lipsnet.hidden = vec![256, 256, 256];
        nets.ltc.input_hidden = vec![256, 256, 256];
        let only = std::env::var("SMODE_BENCH_NETS").unwrap_or_default();
        for net in ["mlp", "smode", "lipsnet", "ltc"] {
            if !only.is_empty() && !only.split(',').any(|n| n == net) {
                continue;
            }
            let cfg = DsacConfig::default();
            let mut agent = Dsac::new(&cfg, net.parse()?, &nets, obs_dim, act_dim, 0, 1)?;
            let b = 256;
            let dev = Device::Cpu;
            let batch = Batch {
                obs: Tensor::randn(0f32, 1.0, (b, obs_dim), &dev)?,
                state: Tensor::zeros((b, 1), DType::F32, &dev)?,
                act: Tensor::rand(-1f32, 1.0, (b, act_dim), &dev)?,
                rew: Tensor::randn(0f32, 1.0, b, &dev)?,
                next_obs: Tensor::randn(0f32, 1.0, (b, obs_dim), &dev)?,
                done: Tensor::zeros(b, DType::F32, &dev)?,
                hid: None,
                next_hid: None,
            };
            let mut times = Vec::new();
            for i in 0..iters + 4 {
                let t = Instant::now();
                agent.update(&batch)?;
                if i >= 4 {
                    times.push(t.elapsed().as_secs_f64() * 1e3);
                }
            }
            println!(
                "update_ms dsac {net}@{obs_dim}x{act_dim} {:.1}",
                median(times)
            );
        }
    }
    Ok(())
}
