//! Observation and action layouts of the registry's envs (Gymnasium v4 sizes).

use envs::{ENV_NAMES, EnvOptions, KNOWN_ENVS, MAX_EPISODE_STEPS, make};

#[test]
fn dims_bounds_and_ids() {
    let expected = [
        ("Ant", 111, 8),
        ("HalfCheetah", 17, 6),
        ("Hopper", 11, 3),
        ("Walker2d", 17, 6),
    ];
    // The demos' table (what the expert files must match) is these envs' default layout.
    assert_eq!(KNOWN_ENVS, expected);
    assert_eq!(ENV_NAMES, expected.map(|e| e.0));
    for (name, obs, act) in expected {
        for alias in [name.to_string(), format!("{name}-v4")] {
            let mut env = make(&alias, &EnvOptions::default()).unwrap();
            assert_eq!(env.id(), format!("{name}-v4"));
            assert_eq!((env.obs_dim(), env.act_dim()), (obs, act), "{name}");
            assert_eq!(env.action_low(), vec![-1.0; act].as_slice());
            assert_eq!(env.action_high(), vec![1.0; act].as_slice());
            assert_eq!(env.max_episode_steps(), MAX_EPISODE_STEPS);
            assert_eq!(env.reset(Some(2)).len(), obs);
            assert_eq!(env.step(&vec![0.5; act]).unwrap().obs.len(), obs);
        }
    }
}

#[test]
fn ant_27_is_the_first_27_of_ant_111() {
    let mut full = make("Ant", &EnvOptions::default()).unwrap();
    let mut small = make(
        "Ant",
        &EnvOptions {
            ant_contact_forces: false,
            ..EnvOptions::default()
        },
    )
    .unwrap();
    assert_eq!(small.obs_dim(), 27);
    let (a, b) = (full.reset(Some(4)), small.reset(Some(4)));
    assert_eq!(&a[..27], b.as_slice());
    let mut touched = false;
    for k in 0..60 {
        let act: Vec<f64> = (0..8).map(|i| ((k * 8 + i) as f64 * 0.61).sin()).collect();
        let (sa, sb) = (full.step(&act).unwrap(), small.step(&act).unwrap());
        assert_eq!(&sa.obs[..27], sb.obs.as_slice(), "same physics at step {k}");
        assert!(
            sa.obs[27..].iter().all(|f| (-1.0..=1.0).contains(f)),
            "contact forces are clipped"
        );
        assert_eq!(sb.components.contact, 0.0);
        assert_eq!(
            sa.reward,
            (sa.components.forward + sa.components.healthy)
                - (sa.components.ctrl + sa.components.contact)
        );
        touched |= sa.components.contact > 0.0;
    }
    assert!(touched, "the feet touch the floor: a contact cost appears");
}
