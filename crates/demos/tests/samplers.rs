//! Which steps survive each sampler, pinned exactly; fractions checked statistically.
mod common;
use common::*;
use demos::{
    End, KEEP_STREAM, Offset, Sampler, SamplerError, Trajectory, choose_and_subsample,
    choose_indices, choose_trajectories, diversity, select, subsample,
};
use rand::Rng;
use rand_pcg::Pcg64;

fn trajs(lens: &[usize]) -> Vec<Trajectory> {
    lens.iter()
        .enumerate()
        .map(|(k, &l)| synthetic(k, l, 3, 2, End::Truncated))
        .collect()
}

/// The documented draw, recomputed from rand_pcg directly (not through the crate).
fn raw_unit(r: &mut Pcg64) -> f64 {
    (r.next_u64() >> 11) as f64 / 9007199254740992.0
}

#[test]
fn periodic_t20_offset0_keeps_every_20th_step() {
    let sel = select(
        &trajs(&[1000]),
        &Sampler::Periodic {
            t: 20,
            offset: Offset::Fixed(0),
        },
        9,
    )
    .unwrap();
    assert_eq!(sel.steps[0], (0..50).map(|i| i * 20).collect::<Vec<_>>());
    assert_eq!(sel.steps[0].last(), Some(&980));
    assert_eq!(sel.kept(), 50);
}

#[test]
fn periodic_offsets_and_edge_periods() {
    let ts = trajs(&[45, 7, 1]);
    let sel = select(
        &ts,
        &Sampler::Periodic {
            t: 20,
            offset: Offset::Fixed(7),
        },
        0,
    )
    .unwrap();
    assert_eq!(sel.steps, vec![vec![7, 27], vec![], vec![]]);
    let sel = select(
        &ts,
        &Sampler::Periodic {
            t: 1,
            offset: Offset::Fixed(0),
        },
        0,
    )
    .unwrap();
    assert_eq!(
        sel.steps,
        vec![(0..45).collect::<Vec<_>>(), (0..7).collect(), vec![0]]
    );
    let sel = select(
        &ts,
        &Sampler::Periodic {
            t: 100,
            offset: Offset::Fixed(0),
        },
        0,
    )
    .unwrap();
    assert_eq!(sel.steps, vec![vec![0], vec![0], vec![0]]);
}

#[test]
fn periodic_random_offset_is_one_draw_per_trajectory() {
    let ts = trajs(&[1000, 1000, 999, 1000, 13]);
    let t = 20;
    let sel = select(
        &ts,
        &Sampler::Periodic {
            t,
            offset: Offset::Random,
        },
        77,
    )
    .unwrap();
    // recompute: one unbiased integer below t per trajectory, in order
    let mut r = Pcg64::new(77, KEEP_STREAM);
    for (traj, kept) in ts.iter().zip(&sel.steps) {
        let zone = u64::MAX - (u64::MAX % t as u64 + 1) % t as u64;
        let o = loop {
            let x = r.next_u64();
            if x <= zone {
                break (x % t as u64) as usize;
            }
        };
        let expect: Vec<usize> = (o..traj.len()).step_by(t).collect();
        assert_eq!(kept, &expect);
    }
    // offsets vary across trajectories and over seeds cover 0..t
    let mut seen = [false; 20];
    for seed in 0..400 {
        let sel = select(
            &ts[..1],
            &Sampler::Periodic {
                t,
                offset: Offset::Random,
            },
            seed,
        )
        .unwrap();
        seen[sel.steps[0][0]] = true;
    }
    assert!(seen.iter().all(|&s| s), "{seen:?}");
}

#[test]
fn uniform_matches_the_documented_stream() {
    let ts = trajs(&[37, 1000, 5]);
    let p = 0.3;
    let sel = select(&ts, &Sampler::Uniform { p }, 12345).unwrap();
    let mut r = Pcg64::new(12345, KEEP_STREAM);
    for (t, kept) in ts.iter().zip(&sel.steps) {
        let expect: Vec<usize> = (0..t.len()).filter(|_| raw_unit(&mut r) < p).collect();
        assert_eq!(kept, &expect);
    }
    // a literal pin, so a change of generator or draw order is caught even if both sides move
    let sel = select(&trajs(&[20]), &Sampler::Uniform { p: 0.3 }, 42).unwrap();
    assert_eq!(sel.steps[0], PINNED_UNIFORM_SEED42);
}

const PINNED_UNIFORM_SEED42: &[usize] = &[1, 2, 5, 7, 16, 19];

#[test]
fn uniform_fraction_is_p() {
    let ts = trajs(&vec![1000; 100]);
    for (p, seed) in [(0.05, 1), (0.5, 2), (0.01, 3)] {
        let n = 100_000.0;
        let kept = select(&ts, &Sampler::Uniform { p }, seed).unwrap().kept() as f64;
        let sigma = (p * (1.0 - p) / n).sqrt();
        assert!(((kept / n) - p).abs() < 4.0 * sigma, "p {p}: kept {kept}");
    }
    assert_eq!(
        select(&ts, &Sampler::Uniform { p: 1.0 }, 0).unwrap().kept(),
        100_000
    );
}

#[test]
fn snippets_keep_whole_windows() {
    let ts = trajs(&[23, 1000]);
    let (len, p) = (5, 0.4);
    let sel = select(&ts, &Sampler::Snippets { len, p }, 8).unwrap();
    let mut r = Pcg64::new(8, KEEP_STREAM);
    for (t, kept) in ts.iter().zip(&sel.steps) {
        let mut expect = vec![];
        for w in 0..t.len().div_ceil(len) {
            if raw_unit(&mut r) < p {
                expect.extend(w * len..((w + 1) * len).min(t.len()));
            }
        }
        assert_eq!(kept, &expect);
    }
    // p = 1: the windows tile the trajectory, including the short last one [20, 23)
    let sel = select(&ts[..1], &Sampler::Snippets { len: 5, p: 1.0 }, 0).unwrap();
    assert_eq!(sel.steps[0], (0..23).collect::<Vec<_>>());
    // runs start at multiples of len and are len long (except at the end)
    let sel = select(&ts[1..], &Sampler::Snippets { len: 50, p: 0.3 }, 4).unwrap();
    assert!(
        !sel.steps[0].is_empty(),
        "no window kept: the loop below would check nothing"
    );
    for run in sel.steps[0].chunks(50) {
        assert_eq!(run[0] % 50, 0);
        assert_eq!(run, (run[0]..run[0] + 50).collect::<Vec<_>>());
    }
}

#[test]
fn snippets_fraction_is_p() {
    let ts = trajs(&vec![1000; 100]);
    let kept = select(&ts, &Sampler::Snippets { len: 50, p: 0.1 }, 5)
        .unwrap()
        .kept() as f64;
    let windows = 2000.0;
    let sigma = (0.1f64 * 0.9 / windows).sqrt();
    assert!((kept / 100_000.0 - 0.1).abs() < 4.0 * sigma, "kept {kept}");
}

#[test]
fn parameters_that_keep_nothing_are_refused() {
    let ts = trajs(&[10]);
    let cases = [
        (
            Sampler::Uniform { p: 0.0 },
            "uniform: p must be in (0, 1], got 0",
        ),
        (Sampler::Uniform { p: -0.1 }, "got -0.1"),
        (Sampler::Uniform { p: 1.5 }, "got 1.5"),
        (Sampler::Uniform { p: f64::NAN }, "got NaN"),
        (
            Sampler::Periodic {
                t: 0,
                offset: Offset::Fixed(0),
            },
            "periodic: t must be ≥ 1, got 0",
        ),
        (
            Sampler::Periodic {
                t: 5,
                offset: Offset::Fixed(5),
            },
            "offset must be < t = 5, got 5",
        ),
        (
            Sampler::Snippets { len: 0, p: 0.5 },
            "snippets: len must be ≥ 1, got 0",
        ),
        (
            Sampler::Snippets { len: 5, p: 0.0 },
            "snippets: p must be in (0, 1], got 0",
        ),
        (
            Sampler::Uniform { p: 1e-12 },
            "kept 0 of 10 examples in 1 trajectories",
        ),
        (
            Sampler::Periodic {
                t: 20,
                offset: Offset::Fixed(15),
            },
            "kept 0 of 10 examples",
        ),
    ];
    for (s, msg) in cases {
        let e = subsample(&ts, &s, 0).unwrap_err().to_string();
        assert!(e.contains(msg), "{s:?}: {e}");
    }
}

#[test]
fn same_seed_same_result_other_seed_other_result() {
    let ts = trajs(&[1000, 1000]);
    let s = Sampler::Uniform { p: 0.1 };
    assert_eq!(
        subsample(&ts, &s, 3).unwrap(),
        subsample(&ts, &s, 3).unwrap()
    );
    assert_ne!(select(&ts, &s, 3).unwrap(), select(&ts, &s, 4).unwrap());
}

#[test]
fn choose_k_of_n() {
    let idx = choose_indices(100, 10, 5).unwrap();
    assert_eq!(idx.len(), 10);
    assert!(idx.windows(2).all(|w| w[0] < w[1]), "{idx:?}");
    // recompute the partial Fisher–Yates
    let mut r = Pcg64::new(5, demos::CHOOSE_STREAM);
    let mut all: Vec<usize> = (0..100).collect();
    for i in 0..10 {
        let n = (100 - i) as u64;
        let zone = u64::MAX - (u64::MAX % n + 1) % n;
        let j = loop {
            let x = r.next_u64();
            if x <= zone {
                break i + (x % n) as usize;
            }
        };
        all.swap(i, j);
    }
    let mut expect = all[..10].to_vec();
    expect.sort();
    assert_eq!(idx, expect);
    assert_eq!(choose_indices(7, 7, 1).unwrap(), (0..7).collect::<Vec<_>>());
    for (n, k) in [(5, 0), (5, 6)] {
        let e = choose_indices(n, k, 0).unwrap_err().to_string();
        assert!(e.contains(&format!("cannot choose {k} of {n}")), "{e}");
    }
    // every index equally likely: over 2000 draws of 3 of 9 each index ≈ 2000/3 times
    let mut count = [0usize; 9];
    for seed in 0..2000 {
        for i in choose_indices(9, 3, seed).unwrap() {
            count[i] += 1;
        }
    }
    let expect = 2000.0 / 3.0;
    let sigma = (2000.0f64 * (1.0 / 3.0) * (2.0 / 3.0)).sqrt();
    assert!(
        count
            .iter()
            .all(|&c| (c as f64 - expect).abs() < 4.5 * sigma),
        "{count:?}"
    );
}

#[test]
fn diversity_keeps_the_budget_in_expectation() {
    // odd lengths: a short trajectory gets a higher keep probability, same expected count
    let lens: Vec<usize> = (0..100)
        .map(|i| if i % 7 == 3 { 185 } else { 1000 })
        .collect();
    let ts = trajs(&lens);
    for (k, budget) in [(10usize, 500.0), (30, 500.0), (100, 100.0)] {
        let mut total = 0.0;
        let mut short = 0.0;
        let mut short_trajs = 0.0;
        let seeds = 60;
        for seed in 0..seeds {
            let (chosen, set) = diversity(&ts, k, budget, seed).unwrap();
            assert_eq!(chosen, choose_indices(100, k, seed).unwrap());
            total += set.len() as f64;
            for (c, &i) in chosen.iter().enumerate() {
                if lens[i] == 185 {
                    short_trajs += 1.0;
                    short += set.origin().iter().filter(|o| o.0 == c).count() as f64;
                }
            }
        }
        let mean = total / seeds as f64;
        // var of the total ≈ B (sum of Bernoullis with small p)
        let sigma = (budget / seeds as f64).sqrt();
        assert!((mean - budget).abs() < 4.0 * sigma, "K {k}: mean {mean}");
        let per = budget / k as f64;
        let per_short = short / short_trajs;
        let sigma_short = (per / short_trajs).sqrt();
        assert!(
            (per_short - per).abs() < 4.5 * sigma_short,
            "K {k}: short {per_short} vs {per}"
        );
    }
    let e = diversity(&ts, 10, 20_000.0, 0).unwrap_err().to_string();
    assert!(e.contains("needs 2000.0 examples from trajectory"), "{e}");
    let e = diversity(&ts, 10, 0.0, 0).unwrap_err().to_string();
    assert!(e.contains("budget must be > 0"), "{e}");
}

#[test]
fn sampler_yaml_config() {
    let y = |s: &str| serde_norway::from_str::<Sampler>(s);
    assert_eq!(
        y("{kind: periodic, t: 20}").unwrap(),
        Sampler::Periodic {
            t: 20,
            offset: Offset::Fixed(0)
        }
    );
    assert_eq!(
        y("{kind: periodic, t: 20, offset: 3}").unwrap(),
        Sampler::Periodic {
            t: 20,
            offset: Offset::Fixed(3)
        }
    );
    assert_eq!(
        y("kind: periodic\nt: 20\noffset: random\n").unwrap(),
        Sampler::Periodic {
            t: 20,
            offset: Offset::Random
        }
    );
    assert_eq!(
        y("{kind: uniform, p: 0.05}").unwrap(),
        Sampler::Uniform { p: 0.05 }
    );
    assert_eq!(
        y("{kind: snippets, len: 50, p: 0.1}").unwrap(),
        Sampler::Snippets { len: 50, p: 0.1 }
    );
    assert_eq!(y("{kind: dense}").unwrap(), Sampler::Dense);
    let e = y("{kind: periodic, t: 20, offset: sometimes}")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("offset must be a step number or `random`"),
        "{e}"
    );
    assert!(
        y("{kind: uniform, p: 0.1, q: 2}")
            .unwrap_err()
            .to_string()
            .contains("unknown field `q`")
    );
    assert!(
        y("{kind: sparse}")
            .unwrap_err()
            .to_string()
            .contains("unknown variant `sparse`")
    );
    for s in [
        Sampler::Periodic {
            t: 7,
            offset: Offset::Random,
        },
        Sampler::Snippets { len: 3, p: 0.5 },
    ] {
        assert_eq!(y(&serde_norway::to_string(&s).unwrap()).unwrap(), s);
    }
}

#[test]
fn sampler_counts_and_offsets_in_yaml() {
    let y = |s: &str| serde_norway::from_str::<Sampler>(s);
    assert_eq!(
        y("{kind: periodic, t: 1e2, offset: '1_0'}").unwrap(),
        Sampler::Periodic {
            t: 100,
            offset: Offset::Fixed(10)
        }
    );
    assert_eq!(
        y("{kind: snippets, len: 5e1, p: 0.1}").unwrap(),
        Sampler::Snippets { len: 50, p: 0.1 }
    );
    assert_eq!(
        y("{kind: diversity, budget: 1e4}").unwrap(),
        Sampler::Diversity { budget: 1e4 }
    );
    for bad in ["-1", "2.5", "lots"] {
        let e = y(&format!("{{kind: periodic, t: 20, offset: {bad}}}"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("offset must be a step number or `random`"),
            "{bad}: {e}"
        );
    }
    assert!(y("{kind: periodic, t: 2.5}").is_err());
    let s = Sampler::Diversity { budget: 500.0 };
    assert_eq!(y(&serde_norway::to_string(&s).unwrap()).unwrap(), s);
}

#[test]
fn validate_names_the_parameter() {
    let key = |s: Sampler| s.validate().map_err(|e: SamplerError| e.key);
    assert_eq!(key(Sampler::Dense), Ok(()));
    assert_eq!(key(Sampler::Uniform { p: 2.0 }), Err("p"));
    assert_eq!(
        key(Sampler::Periodic {
            t: 0,
            offset: Offset::Random
        }),
        Err("t")
    );
    assert_eq!(
        key(Sampler::Periodic {
            t: 3,
            offset: Offset::Fixed(3)
        }),
        Err("offset")
    );
    assert_eq!(key(Sampler::Snippets { len: 0, p: 0.5 }), Err("len"));
    assert_eq!(key(Sampler::Snippets { len: 2, p: 0.0 }), Err("p"));
    assert_eq!(key(Sampler::Diversity { budget: -1.0 }), Err("budget"));
    assert_eq!(
        key(Sampler::Diversity {
            budget: f64::INFINITY
        }),
        Err("budget")
    );
    assert_eq!(key(Sampler::Diversity { budget: 10.0 }), Ok(()));
}

#[test]
fn choose_and_subsample_is_choose_then_keep_or_diversity() {
    let ts = trajs(&[100, 80, 120, 90, 110]);
    let sampler = Sampler::Periodic {
        t: 7,
        offset: Offset::Random,
    };
    let (idx, set) = choose_and_subsample(&ts, 3, &sampler, 4).unwrap();
    assert_eq!(idx, choose_indices(5, 3, 4).unwrap());
    let chosen = choose_trajectories(&ts, 3, 4).unwrap();
    assert_eq!(
        set.origin(),
        subsample(&chosen, &sampler, 4).unwrap().origin()
    );
    let (idx, set) = choose_and_subsample(&ts, 3, &Sampler::Diversity { budget: 60.0 }, 4).unwrap();
    let (d_idx, d_set) = diversity(&ts, 3, 60.0, 4).unwrap();
    assert_eq!((idx, set.origin()), (d_idx, d_set.origin()));
    let e = select(&ts, &Sampler::Diversity { budget: 60.0 }, 0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("diversity chooses its own trajectories"), "{e}");
}
