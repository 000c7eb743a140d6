//! One DSAC-T update (twin distributional critics [256, 256, 256] GELU, batch 256, the paper's
//! settings) per actor network, with 1 and 2 compute threads, at Walker2d sizes (obs 17, act 6)
//! and Humanoid sizes (obs 348, act 17). One figure per line, the figure last; scripts read these
//! lines, so the first three fields stay as they are:
//!   update_ms dsac <net>@<obs>x<act> threads=<n> <median ms>
//!   update_gflops dsac <net>@<obs>x<act> threads=<n> <matmul GFLOP / median s>
//!   update_mflop dsac <net>@<obs>x<act> <matmul MFLOP of one update>
//!   gemm_ceiling_gflops dsac <obs>x<act> threads=<n> <GFLOPS>
//!   gemm_ceiling_interleaved_gflops dsac <net>@<obs>x<act> threads=<n> <GFLOPS>
//!   update_ceiling_share dsac <net>@<obs>x<act> threads=<n> <update GFLOPS / ceiling GFLOPS>
//!
//! FLOPs count the update's matrix products, 2·m·n·k each, averaged over the policy delay of 2
//! (the actor steps every second update): the target actor and target critics forward; the
//! critics forward and backward (weight gradients of every layer, input gradients of all but the
//! first, whose input is replayed data); on actor steps the actor forward, the frozen critics
//! forward and their input gradients, and the actor backward. The actor counts as its dense trunk
//! obs → [256, 256, 256] → head (for the MLP that is the whole net; SmODE's ODE module, LTC's
//! cell and LipsNet's Jacobian are extra work not counted, so their GFLOPS read low).
//!
//! The ceiling runs exactly these matrix products back to back through gemm, on `threads`
//! threads the way the update can use them (the two critics' products side by side, the actor's
//! with gemm's own threading): this machine's practical limit for the update's arithmetic. It
//! runs once before the updates (`gemm_ceiling_gflops`) and once after every timed update
//! (`gemm_ceiling_interleaved_gflops`, the median of those passes); `update_ceiling_share` is the
//! median over the updates of (update GFLOPS ÷ the ceiling pass right after it), the figure that
//! stays comparable on a machine whose speed changes while the bench runs.
//!
//! With SMODE_BENCH_PYTHON set to a Python that has PyTorch, the bench also runs
//! tools/bench/torch_update.py at Walker2d sizes with each thread count, in the same
//! invocation, and prints the ratio of each smode update to PyTorch's best (fastest) time:
//!   torch_update_ms threads=<n> <ms>
//!   update_vs_torch_best dsac <net>@17x6 threads=<n> <ratio>
//!
//! Run: cargo bench --bench update
//! SMODE_BENCH_NETS=mlp,smode picks actors; SMODE_BENCH_THREADS=1 picks thread counts;
//! SMODE_BENCH_SIZES=walker2d (or humanoid) picks the sizes;
//! SMODE_BENCH_ITERS sets the updates per row (30); SMODE_PLAIN_KERNELS=1 runs the plain ops.

use std::time::Instant;

use candle_core::{DType, Device, Tensor};
use gemm::{Parallelism, gemm};
use smode::algos::dsac::{Dsac, DsacConfig};
use smode::algos::replay::Batch;
use smode::nets::NetsConfig;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

/// One matrix product of the update: dst [m, n] = lhs [m, k]·rhs [k, n], `count` times per
/// update on average, `pair`: one of the two critics' (run side by side with its twin).
#[derive(Clone, Copy)]
struct Mm {
    m: usize,
    n: usize,
    k: usize,
    count: f64,
    pair: bool,
}

/// The update's matrix products (see the file's doc).
fn update_products(obs: usize, act: usize, batch: usize, hidden: usize) -> Vec<Mm> {
    let critic = [
        (obs + act, hidden),
        (hidden, hidden),
        (hidden, hidden),
        (hidden, 2),
    ];
    let actor = [
        (obs, hidden),
        (hidden, hidden),
        (hidden, hidden),
        (hidden, 2 * act),
    ];
    let delay = 2.0;
    let mut out = Vec::new();
    let mut push = |m, n, k, count, pair| {
        out.push(Mm {
            m,
            n,
            k,
            count,
            pair,
        })
    };
    for (l, &(i, o)) in critic.iter().enumerate() {
        // Both critics (each product once per critic: the pair), forward of the targets and
        // the critics, weight gradients, input gradients past the first layer; on actor steps
        // forward and input gradients of every layer.
        push(batch, o, i, 2.0 + 1.0 / delay, true);
        push(i, o, batch, 1.0, true);
        let grad_in = if l > 0 { 1.0 } else { 0.0 } + 1.0 / delay;
        push(batch, i, o, grad_in, true);
    }
    for (l, &(i, o)) in actor.iter().enumerate() {
        // Target actor forward every update; actor forward, weight and input gradients on
        // actor steps.
        push(batch, o, i, 1.0 + 1.0 / delay, false);
        push(i, o, batch, 1.0 / delay, false);
        if l > 0 {
            push(batch, i, o, 1.0 / delay, false);
        }
    }
    out
}

fn flops(p: &[Mm]) -> f64 {
    p.iter()
        .map(|m| 2.0 * (m.m * m.n * m.k) as f64 * m.count * if m.pair { 2.0 } else { 1.0 })
        .sum()
}

fn run_mm(m: &Mm, bufs: &mut (Vec<f32>, Vec<f32>, Vec<f32>), par: Parallelism) {
    let (a, b, c) = bufs;
    // SAFETY: a, b, c hold at least m·k, k·n, m·n elements (sized by `ceiling`).
    unsafe {
        gemm(
            m.m,
            m.n,
            m.k,
            c.as_mut_ptr(),
            1,
            m.n as isize,
            false,
            a.as_ptr(),
            1,
            m.k as isize,
            b.as_ptr(),
            1,
            m.n as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            par,
        )
    }
}

/// The update's products run back to back (the fractional counts rounded up to whole products
/// per two updates, i.e. two updates' worth), on buffers allocated once.
struct Ceiling<'a> {
    p: &'a [Mm],
    threads: usize,
    bufs: [(Vec<f32>, Vec<f32>, Vec<f32>); 2],
}

impl<'a> Ceiling<'a> {
    fn new(p: &'a [Mm], threads: usize) -> Self {
        let big = 1 << 20;
        let mk = || (vec![0.5f32; big], vec![0.25f32; big], vec![0f32; big]);
        Ceiling {
            p,
            threads,
            bufs: [mk(), mk()],
        }
    }

    /// GFLOPS of one pass.
    fn rep(&mut self) -> f64 {
        let [t0, t1] = &mut self.bufs;
        let start = Instant::now();
        let mut work = 0.0;
        for m in self.p {
            let n = (m.count * 2.0).round() as usize;
            for _ in 0..n {
                if m.pair {
                    if self.threads > 1 {
                        rayon::join(
                            || run_mm(m, &mut *t0, Parallelism::None),
                            || run_mm(m, &mut *t1, Parallelism::None),
                        );
                    } else {
                        run_mm(m, &mut *t0, Parallelism::None);
                        run_mm(m, &mut *t1, Parallelism::None);
                    }
                    work += 4.0 * (m.m * m.n * m.k) as f64;
                } else {
                    let par = if self.threads > 1 {
                        Parallelism::Rayon(self.threads)
                    } else {
                        Parallelism::None
                    };
                    run_mm(m, &mut *t0, par);
                    work += 2.0 * (m.m * m.n * m.k) as f64;
                }
            }
        }
        work / start.elapsed().as_secs_f64() / 1e9
    }
}

/// Median GFLOPS of `reps` passes after two warm-up passes.
fn ceiling(p: &[Mm], threads: usize, reps: usize) -> f64 {
    let mut c = Ceiling::new(p, threads);
    c.rep();
    c.rep();
    median((0..reps).map(|_| c.rep()).collect())
}

/// PyTorch's reference update at Walker2d sizes with each thread count (printed); its best
/// median in ms. None without a Python to run it.
fn torch_times(python: &str, threads: &[usize]) -> anyhow::Result<Option<f64>> {
    if python.is_empty() {
        return Ok(None);
    }
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tools/bench/torch_update.py");
    let mut best = f64::INFINITY;
    for &n in threads {
        let out = std::process::Command::new(python)
            .args([
                script,
                "--threads",
                &n.to_string(),
                "--obs",
                "17",
                "--act",
                "6",
            ])
            .output()?;
        let text = String::from_utf8_lossy(&out.stdout);
        let ms: f64 = text
            .lines()
            .find_map(|l| l.strip_prefix("torch_update_ms "))
            .ok_or_else(|| anyhow::anyhow!("{script} printed no torch_update_ms line: {text}"))?
            .trim()
            .parse()?;
        println!("torch_update_ms threads={n} {ms:.2}");
        best = best.min(ms);
    }
    Ok(Some(best))
}

fn batch(b: usize, obs_dim: usize, act_dim: usize) -> candle_core::Result<Batch> {
    let dev = Device::Cpu;
    Ok(Batch {
        obs: Tensor::randn(0f32, 1.0, (b, obs_dim), &dev)?,
        state: Tensor::zeros((b, 1), DType::F32, &dev)?,
        act: Tensor::rand(-1f32, 1.0, (b, act_dim), &dev)?,
        rew: Tensor::randn(0f32, 1.0, b, &dev)?,
        next_obs: Tensor::randn(0f32, 1.0, (b, obs_dim), &dev)?,
        done: Tensor::zeros(b, DType::F32, &dev)?,
        hid: None,
        next_hid: None,
        prev: None,
    })
}

fn main() -> anyhow::Result<()> {
    let env_list = |k: &str| std::env::var(k).unwrap_or_default();
    let iters: usize = env_list("SMODE_BENCH_ITERS").parse().unwrap_or(30);
    let thread_counts: Vec<usize> = match env_list("SMODE_BENCH_THREADS").as_str() {
        "" => vec![1, 2],
        s => s.split(',').map(|t| t.parse()).collect::<Result<_, _>>()?,
    };
    let max_threads = *thread_counts.iter().max().unwrap_or(&1);
    // As the binary: one rayon pool for smode's kernels, as large as the largest count asked
    // for; candle itself on one thread (src/main.rs says why).
    unsafe { std::env::set_var("RAYON_NUM_THREADS", "1") };
    rayon::ThreadPoolBuilder::new()
        .num_threads(max_threads)
        .build_global()?;
    let only = env_list("SMODE_BENCH_NETS");
    let torch_best = torch_times(&env_list("SMODE_BENCH_PYTHON"), &thread_counts)?;
    let sizes = env_list("SMODE_BENCH_SIZES");
    for (name, obs_dim, act_dim, neurons) in [
        ("walker2d", 17usize, 6usize, [10usize, 6, 6]),
        ("humanoid", 348, 17, [20, 17, 17]),
    ] {
        if !sizes.is_empty() && !sizes.split(',').any(|n| n == name) {
            continue;
        }
        let mut nets = NetsConfig::default();
        nets.mlp.hidden = vec![256, 256, 256];
        nets.smode.input_hidden = vec![256, 256, 256];
        nets.smode.neurons = neurons.to_vec();
        nets.lipsnet.hidden = vec![256, 256, 256];
        nets.ltc.input_hidden = vec![256, 256, 256];
        let products = update_products(obs_dim, act_dim, 256, 256);
        let work = flops(&products);
        for &threads in &thread_counts {
            smode::nets::kernels::set_compute_threads(threads);
            println!(
                "gemm_ceiling_gflops dsac {obs_dim}x{act_dim} threads={threads} {:.1}",
                ceiling(&products, threads, 10)
            );
        }
        for net in ["mlp", "smode", "lipsnet", "ltc"] {
            if !only.is_empty() && !only.split(',').any(|n| n == net) {
                continue;
            }
            let id = format!("{net}@{obs_dim}x{act_dim}");
            println!("update_mflop dsac {id} {:.1}", work / 1e6);
            for &threads in &thread_counts {
                smode::nets::kernels::set_compute_threads(threads);
                let cfg = DsacConfig::default();
                let mut agent = Dsac::new(&cfg, net.parse()?, &nets, obs_dim, act_dim, 0, 1)?;
                let b = batch(256, obs_dim, act_dim)?;
                // Each update is followed by one pass of the ceiling's products, so that both
                // see the machine in the same state (shared machines change speed by the
                // minute); the share is the median of the per-pair ratios.
                let mut ceil = Ceiling::new(&products, threads);
                let (mut times, mut ceils, mut shares) = (Vec::new(), Vec::new(), Vec::new());
                for i in 0..iters + 4 {
                    let t = Instant::now();
                    agent.update(&b)?;
                    let t = t.elapsed().as_secs_f64();
                    let c = ceil.rep();
                    if i >= 4 {
                        times.push(t);
                        ceils.push(c);
                        shares.push(work / t / 1e9 / c);
                    }
                }
                let t = median(times);
                println!("update_ms dsac {id} threads={threads} {:.2}", t * 1e3);
                println!(
                    "update_gflops dsac {id} threads={threads} {:.1}",
                    work / t / 1e9
                );
                println!(
                    "gemm_ceiling_interleaved_gflops dsac {id} threads={threads} {:.1}",
                    median(ceils)
                );
                println!(
                    "update_ceiling_share dsac {id} threads={threads} {:.3}",
                    median(shares)
                );
                if let (Some(best), 17) = (torch_best, obs_dim) {
                    println!(
                        "update_vs_torch_best dsac {id} threads={threads} {:.2}",
                        t * 1e3 / best
                    );
                }
            }
        }
    }
    Ok(())
}
