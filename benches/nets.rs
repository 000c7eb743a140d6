//! Actor costs at Walker2d sizes (obs 17, act 6), one thread:
//!   action_latency_us <net> <median>     batch-1 forward with carried state (a rollout step)
//!   fwd_bwd_ms <net> <median>            batch-256 forward + backward of mean(output) + penalty
//! Run: cargo bench --bench nets   (SMODE_BENCH_NETS=smode,mlp picks nets; SMODE_PLAIN_KERNELS=1
//! runs the plain candle ops instead of the fused kernels, for a before/after in one invocation)

use std::time::Instant;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;
use smode::nets::{Head, NetsConfig, build_actor};
use smode::params::seeded_var_builder;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn main() -> anyhow::Result<()> {
    // SAFETY: set before any thread or tensor op exists.
    unsafe { std::env::set_var("RAYON_NUM_THREADS", "1") };
    let (obs_dim, act_dim) = (17, 6);
    let mut nets = NetsConfig::default();
    // Walker2d settings of the paper (Table 11): input [256, 256, 256], neurons [10, 6, 6].
    nets.smode.input_hidden = vec![256, 256, 256];
    nets.smode.neurons = vec![10, 6, 6];
    nets.mlp.hidden = vec![256, 256, 256];
    nets.lipsnet.hidden = vec![256, 256, 256];
    nets.ltc.input_hidden = vec![256, 256, 256];
    let only = std::env::var("SMODE_BENCH_NETS").unwrap_or_default();
    for net in ["mlp", "smode", "lipsnet", "ltc"] {
        if !only.is_empty() && !only.split(',').any(|n| n == net) {
            continue;
        }
        let map = VarMap::new();
        let actor = build_actor(
            net.parse().unwrap(),
            &nets,
            obs_dim,
            act_dim,
            Head::Gaussian,
            seeded_var_builder(&map, 0, DType::F32).pp("actor"),
        )?;
        let obs1 = Tensor::ones((1, obs_dim), DType::F32, &Device::Cpu)?;
        let mut state = None;
        let mut lat = Vec::new();
        for i in 0..600 {
            let t = Instant::now();
            let out = actor.forward(&obs1, state.as_ref(), false)?;
            let _a = out.params.to_vec2::<f32>()?;
            state = out.state.map(|s| s.detach());
            if i >= 100 {
                lat.push(t.elapsed().as_secs_f64() * 1e6);
            }
        }
        println!("action_latency_us {net} {:.1}", median(lat));
        if std::env::var("SMODE_BENCH_LATENCY_ONLY").is_ok() {
            continue; // for profiling the batch-1 path alone
        }
        let obs = Tensor::randn(0f32, 1.0, (256, obs_dim), &Device::Cpu)?;
        let mut fb = Vec::new();
        for i in 0..25 {
            let t = Instant::now();
            let out = actor.forward(&obs, None, true)?;
            let loss = (out.params.mean_all()? + out.penalty)?;
            let _g = loss.backward()?;
            if i >= 5 {
                fb.push(t.elapsed().as_secs_f64() * 1e3);
            }
        }
        println!("fwd_bwd_ms {net} {:.2}", median(fb));
    }
    Ok(())
}
