//! On LQR with INFADP, LipsNet, LTC and SmODE each train to a TAR within 5% of
//! the Riccati optimum without noise, with the built-in scenario (`smode train --env lqr --net
//! <net>`, 160k environment steps). The MLP's 2% check is in tests/cli.rs, which also checks the
//! `optimal_return` column against an independent Riccati recursion; this file reads that column.

mod common;
use common::smode;
use std::path::Path;
use std::process::{Command, Stdio};

/// The three trainings run as concurrent processes rather than as three tests: libtest runs at
/// most one test per core, so on CI's two cores the third training would run alone beside an
/// idle core. Three processes on two cores take about 1.5 trainings of wall time instead of 2.
#[test]
#[ignore = "slow tier: 160k-step LQR trainings of LipsNet, LTC and SmODE actors, minutes"]
fn lqr_lipsnet_ltc_smode_within_5_percent_of_riccati() {
    let tmp = tempfile::tempdir().unwrap();
    let nets = ["lipsnet", "ltc", "smode"];
    let children: Vec<_> = nets
        .iter()
        .map(|net| {
            Command::new(env!("CARGO_BIN_EXE_smode"))
                .args([
                    "train", "--env", "lqr", "--net", net, "--seed", "0", "--quiet", "--out",
                    "runs", "--name", net,
                ])
                .current_dir(tmp.path())
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .expect("run smode")
        })
        .collect();
    let failures: Vec<String> = nets
        .iter()
        .zip(children)
        .filter_map(|(net, child)| {
            let o = child.wait_with_output().expect("wait for smode");
            if !o.status.success() {
                return Some(format!(
                    "training {net} failed: {}",
                    String::from_utf8_lossy(&o.stderr)
                ));
            }
            within_five_percent_of_riccati(net, tmp.path()).err()
        })
        .collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Evaluates the trained run `runs/<net>` on 50 episodes and compares its TAR with the Riccati
/// optimum over the same initial states.
fn within_five_percent_of_riccati(net: &str, dir: &Path) -> Result<(), String> {
    let o = smode(
        &[
            "eval",
            "--run",
            &format!("runs/{net}"),
            "--noise",
            "0",
            "--episodes",
            "50",
        ],
        dir,
    );
    if !o.status.success() {
        return Err(format!(
            "evaluating {net} failed: {}",
            String::from_utf8_lossy(&o.stderr)
        ));
    }
    let path = dir.join(format!("runs/{net}/eval/gaussian-0/episodes.csv"));
    let mut r = csv::Reader::from_path(&path).unwrap();
    let h = r.headers().unwrap().clone();
    let col = |k: &str| {
        h.iter()
            .position(|c| c == k)
            .unwrap_or_else(|| panic!("no {k}"))
    };
    let (ret, opt) = (col("return"), col("optimal_return"));
    let (mut got, mut best, mut n) = (0.0, 0.0, 0);
    for rec in r.records() {
        let rec = rec.unwrap();
        got += rec[ret].parse::<f64>().unwrap();
        best += rec[opt].parse::<f64>().unwrap();
        n += 1;
    }
    assert_eq!(n, 50);
    let ratio = got / best; // both negative: 1.0 is optimal, 1.05 is 5% more cost
    if ratio < 1.0 - 1e-9 {
        return Err(format!("{net} beat the optimum: ratio {ratio}"));
    }
    if ratio > 1.05 {
        return Err(format!(
            "{net}: TAR {got} is {:.2}% worse than the Riccati optimum {best}",
            (ratio - 1.0) * 100.0
        ));
    }
    Ok(())
}
