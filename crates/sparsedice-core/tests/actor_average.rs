//! `actor_avg_rate`: the averaged actor is the Polyak average of the actor's weights after
//! every update, and keeping it changes nothing of training.

mod support;
use sparsedice_core::{Algo, CoreError, HyperParams, Learner};
use support::*;

/// Averaging on and off, same seed and batches: the actor and every other network agree
/// bit for bit at every update, and the average equals `avg ← r·π + (1 − r)·avg` computed
/// here from the actor's weights, in f32 as the learner steps it.
#[test]
fn the_average_follows_the_actor_and_leaves_training_alone() {
    for algo in [Algo::Bc, Algo::SparseDice, Algo::Dac] {
        for rate in [0.37, 1.0] {
            let on_hp = HyperParams {
                actor_avg_rate: rate,
                ..hp()
            };
            let mut on = learner(algo, &on_hp, 11);
            let mut off = learner(algo, &hp(), 11);
            assert!(off.averaged_actor().is_none());
            assert_eq!(off.eval_actor(), off.actor());
            let mut avg = on.actor().net.data.clone();
            assert_eq!(
                on.averaged_actor().unwrap().net.data,
                avg,
                "starts as the actor"
            );
            let (r, keep) = (rate as f32, (1.0 - rate) as f32);
            for k in 0..6 {
                let d = Data::new(k);
                let a = on.update(&d.batch()).expect("update");
                let b = off.update(&d.batch()).expect("update");
                assert_eq!(a, b, "{algo:?}: the stats differ at update {k}");
                let w = &off.actor().net.data;
                for (x, &y) in avg.iter_mut().zip(w) {
                    *x = if rate >= 1.0 { y } else { r * y + keep * *x };
                }
                let got = &on.averaged_actor().unwrap().net.data;
                assert_eq!(got, &avg, "{algo:?} rate {rate}: update {k}");
                assert_eq!(&on.eval_actor().net.data, got);
                let mut on_params = params(&on);
                on_params.truncate(params(&off).len());
                assert_eq!(on_params, params(&off), "{algo:?}: training changed");
            }
            if rate < 1.0 {
                assert_ne!(
                    on.eval_actor().net.data,
                    on.actor().net.data,
                    "{algo:?}: after 6 updates at rate {rate} the average lags the actor"
                );
            }
        }
    }
}

#[test]
fn the_rate_is_checked_and_the_average_must_match_it() {
    for bad in [-0.1, 1.5, f64::NAN, f64::INFINITY] {
        let hp = HyperParams {
            actor_avg_rate: bad,
            ..hp()
        };
        let e = Learner::new(Algo::Dac, S, A, &hp, 0).unwrap_err();
        assert!(
            matches!(
                e,
                CoreError::Config {
                    field: "actor_avg_rate",
                    ..
                }
            ),
            "{bad}: {e}"
        );
        assert!(e.to_string().contains("[0, 1]"), "{e}");
    }
    // A checkpoint whose rate says "off" while it holds an average fails validation (the
    // rate's 8 bytes patched in the bincode payload; an unusual rate so they are unique).
    let rate = 0.123_456_789;
    let on = learner(
        Algo::Dac,
        &HyperParams {
            actor_avg_rate: rate,
            ..hp()
        },
        2,
    );
    assert!(on.validate().is_ok());
    let mut bytes = bincode::serialize(&on).expect("serialize");
    let pat = rate.to_le_bytes();
    let at: Vec<usize> = (0..=bytes.len() - 8)
        .filter(|&i| bytes[i..i + 8] == pat)
        .collect();
    assert_eq!(at.len(), 1, "the rate's bytes are unique");
    bytes[at[0]..at[0] + 8].copy_from_slice(&0.0f64.to_le_bytes());
    let edited: Learner = bincode::deserialize(&bytes).expect("deserialize");
    let e = edited.validate().unwrap_err().to_string();
    assert!(e.contains("averaged actor is present"), "{e}");
}
