//! Issue 3, test 6: on LQR with INFADP, LipsNet, LTC and SmODE each train to a TAR within 5% of
//! the Riccati optimum without noise, with the built-in scenario (`smode train --env lqr --net
//! <net>`, 160k environment steps). The MLP's 2% check is in tests/cli.rs, which also checks the
//! `optimal_return` column against an independent Riccati recursion; this file reads that column.

mod common;
use common::smode;

fn within_five_percent_of_riccati(net: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let o = smode(
        &[
            "train", "--env", "lqr", "--net", net, "--seed", "0", "--quiet", "--out", "runs",
            "--name", net,
        ],
        tmp.path(),
    );
    assert!(
        o.status.success(),
        "training {net} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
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
        tmp.path(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let path = tmp
        .path()
        .join(format!("runs/{net}/eval/gaussian-0/episodes.csv"));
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
    assert!(ratio >= 1.0 - 1e-9, "{net} beat the optimum: ratio {ratio}");
    assert!(
        ratio <= 1.05,
        "{net}: TAR {got} is {:.2}% worse than the Riccati optimum {best}",
        (ratio - 1.0) * 100.0
    );
}

#[test]
#[ignore = "slow tier: 160k-step LQR training of a LipsNet actor, minutes"]
fn lqr_lipsnet_within_5_percent_of_riccati() {
    within_five_percent_of_riccati("lipsnet");
}

#[test]
#[ignore = "slow tier: 160k-step LQR training of an LTC actor, minutes"]
fn lqr_ltc_within_5_percent_of_riccati() {
    within_five_percent_of_riccati("ltc");
}

#[test]
#[ignore = "slow tier: 160k-step LQR training of a SmODE actor, minutes"]
fn lqr_smode_within_5_percent_of_riccati() {
    within_five_percent_of_riccati("smode");
}
