//! snapshot()/restore() is exact: a fresh env restored mid-episode and fed the same actions
//! produces bit-identical steps to the env that was never interrupted.

use envs::{ENV_NAMES, EnvOptions, make};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

fn actions(n: usize, dim: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Pcg64::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            (0..dim)
                .map(|_| (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0)
                .collect()
        })
        .collect()
}

fn check(name: &str) {
    let opts = EnvOptions {
        terminate_when_unhealthy: false,
        ..EnvOptions::default()
    };
    let mut a = make(name, &opts).unwrap();
    a.reset(Some(17));
    let acts = actions(150, a.act_dim(), 5);
    for act in &acts[..77] {
        a.step(act).unwrap();
    }
    // Through JSON, as a checkpoint would store it.
    let json = serde_json::to_string(&a.snapshot()).unwrap();
    let snap = serde_json::from_str(&json).unwrap();
    let mut b = make(name, &opts).unwrap();
    b.reset(Some(99)); // a different state and RNG, overwritten by restore
    b.restore(&snap).unwrap();
    assert_eq!(
        b.snapshot(),
        a.snapshot(),
        "{name}: restored snapshot differs"
    );
    for (k, act) in acts[77..].iter().enumerate() {
        let (sa, sb) = (a.step(act).unwrap(), b.step(act).unwrap());
        assert_eq!(sa, sb, "{name}: step {} after restore differs", k + 78);
        assert_eq!(a.qpos(), b.qpos());
        assert_eq!(a.qvel(), b.qvel());
    }
    // The RNG travels too: the next unseeded reset draws the same noise.
    assert_eq!(
        a.reset(None),
        b.reset(None),
        "{name}: reset noise after restore differs"
    );
}

#[test]
fn restore_is_exact_for_every_env() {
    for name in ENV_NAMES {
        check(name);
    }
}

#[test]
fn restore_rejects_another_envs_snapshot() {
    let opts = EnvOptions::default();
    let a = make("Hopper", &opts).unwrap();
    let mut snap = a.snapshot();
    snap.env_id = "Walker2d-v4".into();
    let mut b = make("Hopper", &opts).unwrap();
    let err = b.restore(&snap).unwrap_err().to_string();
    assert!(err.contains("Walker2d-v4"), "{err}");
    let mut snap = a.snapshot();
    snap.values.get_mut("qpos").unwrap().pop();
    let err = b.restore(&snap).unwrap_err().to_string();
    assert!(err.contains("qpos"), "{err}");
}
