//! The deployment filters around a policy (`smode eval --action-filter/--obs-filter`): the
//! filtered policy equals the unfiltered one with the filter applied by hand, on its output or
//! its input, restarting at every episode.

use candle_core::DType;
use candle_nn::VarMap;
use smode::lowpass::{DeployFilters, LowPass};
use smode::metrics::Policy;
use smode::nets::{Head, NetKind, NetsConfig, build_actor};
use smode::params::seeded_var_builder;

fn observations(n: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|t| {
            let t = t as f64;
            vec![(0.3 * t).sin(), (0.7 * t).cos() * 0.5, 0.1 * t - 0.4]
        })
        .collect()
}

#[test]
fn filtered_policy_is_the_policy_with_the_filter_applied() {
    for net in [NetKind::Mlp, NetKind::Smode] {
        let map = VarMap::new();
        let vb = seeded_var_builder(&map, 4, DType::F32);
        let actor = build_actor(net, &NetsConfig::default(), 3, 2, Head::Gaussian, vb).unwrap();
        let obs = observations(12);
        // Two episodes of six steps each.
        let episodes: Vec<&[Vec<f64>]> = obs.chunks(6).collect();

        let filters = DeployFilters {
            action: Some(0.6),
            obs: None,
        };
        let mut filtered = Policy::with_filters(actor.as_ref(), &filters, 0);
        let mut plain = Policy::new(actor.as_ref());
        let mut by_hand = LowPass::new(0.6);
        for ep in &episodes {
            filtered.reset();
            plain.reset();
            by_hand.reset();
            for o in ep.iter() {
                let want = by_hand.apply(&plain.act(o).unwrap());
                assert_eq!(filtered.act(o).unwrap(), want, "{net}: action filter");
            }
        }

        let filters = DeployFilters {
            action: None,
            obs: Some(0.3),
        };
        let mut filtered = Policy::with_filters(actor.as_ref(), &filters, 0);
        let mut plain = Policy::new(actor.as_ref());
        let mut by_hand = LowPass::new(0.3);
        for ep in &episodes {
            filtered.reset();
            plain.reset();
            by_hand.reset();
            for o in ep.iter() {
                let o_bar = by_hand.apply(o);
                assert_eq!(
                    filtered.actor_input(o),
                    o_bar,
                    "{net}: the input the actor reads"
                );
                let want = plain.act(&o_bar).unwrap();
                assert_eq!(filtered.act(o).unwrap(), want, "{net}: observation filter");
            }
        }

        // With a clean tail of one entry, the filter smooths the other two only.
        let mut filtered = Policy::with_filters(actor.as_ref(), &filters, 1);
        let mut by_hand = LowPass::new(0.3);
        for ep in &episodes {
            filtered.reset();
            plain.reset();
            by_hand.reset();
            for o in ep.iter() {
                let mut o_bar = by_hand.apply(&o[..2]);
                o_bar.push(o[2]);
                assert_eq!(filtered.actor_input(o), o_bar, "{net}: clean tail");
                let want = plain.act(&o_bar).unwrap();
                assert_eq!(filtered.act(o).unwrap(), want, "{net}: clean tail");
            }
        }
    }
}

#[test]
fn zero_filter_passes_the_policy_through() {
    let map = VarMap::new();
    let vb = seeded_var_builder(&map, 5, DType::F32);
    let actor = build_actor(
        NetKind::Mlp,
        &NetsConfig::default(),
        3,
        2,
        Head::Gaussian,
        vb,
    )
    .unwrap();
    let filters = DeployFilters {
        action: Some(0.0),
        obs: Some(0.0),
    };
    let mut filtered = Policy::with_filters(actor.as_ref(), &filters, 0);
    let mut plain = Policy::new(actor.as_ref());
    for o in observations(5) {
        assert_eq!(filtered.act(&o).unwrap(), plain.act(&o).unwrap());
    }
}
