//! Sparse demonstration datasets (SparseDice paper §3.1, §5.2): which steps of which
//! trajectories are kept as examples.
//!
//! Every draw is documented so that a kept set can be recomputed by hand from the seed:
//! the generator is `Pcg64::new(seed as u128, stream)` (stream [`KEEP_STREAM`] for keeping steps,
//! [`CHOOSE_STREAM`] for choosing trajectories), a uniform number is
//! `u = (next_u64() >> 11) · 2⁻⁵³` ∈ [0, 1), and an integer below n is `next_u64() % n`,
//! redrawn while `next_u64() ≥ 2⁶⁴ − (2⁶⁴ mod n)` (no modulo bias; n = 1 draws nothing).

use rand::Rng;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::count::CountVisitor;
use crate::{DemoError, ExpertSet, Trajectory};

/// PCG stream used when keeping steps (`subsample`, `diversity`).
pub const KEEP_STREAM: u128 = 0x5eed_0001;
/// PCG stream used when choosing K of N trajectories.
pub const CHOOSE_STREAM: u128 = 0x5eed_0002;

/// How to subsample each dense trajectory: the config's `sampler` key.
/// `{kind: dense}`, `{kind: uniform, p: 0.05}`, `{kind: periodic, t: 20}`,
/// `{kind: periodic, t: 20, offset: 5}`, `{kind: periodic, t: 20, offset: random}`,
/// `{kind: snippets, len: 50, p: 0.1}`, `{kind: diversity, budget: 1000}`. Counts also take
/// `1e3` and `1_000` (see [`crate::count`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Sampler {
    /// Keep every step.
    Dense,
    /// Keep each step independently with probability p: one draw u per step, kept iff u < p.
    Uniform { p: f64 },
    /// Keep steps offset, offset + t, offset + 2t, … (< T).
    Periodic {
        #[serde(deserialize_with = "crate::count::usize")]
        t: usize,
        #[serde(default)]
        offset: Offset,
    },
    /// Cut the trajectory into windows [0, ℓ), [ℓ, 2ℓ), … (the last may be shorter) and keep each
    /// window with probability p (one draw per window, kept iff u < p): on average a fraction p
    /// of the steps survives, in runs of ℓ consecutive steps.
    Snippets {
        #[serde(deserialize_with = "crate::count::usize")]
        len: usize,
        p: f64,
    },
    /// The diversity protocol ([`diversity`]): the `num_trajectories` chosen trajectories keep
    /// `budget` examples in expectation. It chooses the trajectories itself, so it goes through
    /// [`choose_and_subsample`], not [`select`].
    Diversity { budget: f64 },
}

/// Where Periodic(t) starts in each trajectory: a fixed step (default 0) or, with `random`,
/// a step drawn uniformly from 0..t for every trajectory (one integer draw per trajectory).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Offset {
    Fixed(usize),
    Random,
}

impl Default for Offset {
    fn default() -> Self {
        Offset::Fixed(0)
    }
}

impl Serialize for Offset {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match *self {
            Offset::Fixed(o) => s.serialize_u64(o as u64),
            Offset::Random => s.serialize_str("random"),
        }
    }
}

impl<'de> Deserialize<'de> for Offset {
    /// A step number (as a count: `3`, `1e1`, `1_000`) or `random`.
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::{Error, Visitor};
        struct V;
        fn fixed<E: Error>(n: Result<u64, E>, shown: &dyn std::fmt::Display) -> Result<Offset, E> {
            n.ok()
                .and_then(|n| usize::try_from(n).ok())
                .map(Offset::Fixed)
                .ok_or_else(|| {
                    E::custom(format!(
                        "offset must be a step number or `random`, not `{shown}`"
                    ))
                })
        }
        impl Visitor<'_> for V {
            type Value = Offset;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a step number or `random`")
            }
            fn visit_u64<E: Error>(self, v: u64) -> Result<Offset, E> {
                fixed(Ok(v), &v)
            }
            fn visit_i64<E: Error>(self, v: i64) -> Result<Offset, E> {
                fixed(CountVisitor.visit_i64(v), &v)
            }
            fn visit_f64<E: Error>(self, v: f64) -> Result<Offset, E> {
                fixed(CountVisitor.visit_f64(v), &v)
            }
            fn visit_str<E: Error>(self, v: &str) -> Result<Offset, E> {
                if v == "random" {
                    return Ok(Offset::Random);
                }
                fixed(CountVisitor.visit_str(v), &v)
            }
        }
        d.deserialize_any(V)
    }
}

/// A sampler parameter out of its range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{kind}: {key} {message}")]
pub struct SamplerError {
    /// The sampler's `kind`.
    pub kind: &'static str,
    /// The parameter: `t`, `offset`, `p`, `len` or `budget`.
    pub key: &'static str,
    pub message: String,
}

impl Sampler {
    /// Refuses parameters that keep nothing or are not probabilities.
    pub fn validate(&self) -> Result<(), SamplerError> {
        let err = |kind, key, message| Err(SamplerError { kind, key, message });
        match *self {
            Sampler::Dense => Ok(()),
            Sampler::Uniform { p } => check_p("uniform", p),
            Sampler::Periodic { t, offset } => {
                if t < 1 {
                    return err("periodic", "t", format!("must be ≥ 1, got {t}"));
                }
                match offset {
                    Offset::Fixed(o) if o >= t => {
                        err("periodic", "offset", format!("must be < t = {t}, got {o}"))
                    }
                    _ => Ok(()),
                }
            }
            Sampler::Snippets { len, p } => {
                if len < 1 {
                    return err("snippets", "len", format!("must be ≥ 1, got {len}"));
                }
                check_p("snippets", p)
            }
            Sampler::Diversity { budget } if !(budget.is_finite() && budget > 0.0) => {
                err("diversity", "budget", format!("must be > 0, got {budget}"))
            }
            Sampler::Diversity { .. } => Ok(()),
        }
    }

    /// Kept steps of one trajectory of `len` steps, ascending, drawing from `rng`.
    fn keep(&self, len: usize, rng: &mut Pcg64, out: &mut Vec<usize>) {
        match *self {
            Sampler::Dense => out.extend(0..len),
            Sampler::Uniform { p } => out.extend((0..len).filter(|_| unit(rng) < p)),
            Sampler::Periodic { t, offset } => {
                let o = match offset {
                    Offset::Fixed(o) => o,
                    Offset::Random => below(rng, t),
                };
                out.extend((o..len).step_by(t));
            }
            Sampler::Snippets { len: l, p } => {
                for w in 0..len.div_ceil(l) {
                    if unit(rng) < p {
                        out.extend(w * l..((w + 1) * l).min(len));
                    }
                }
            }
            // `select` refuses it: it keeps per trajectory with its own p (see `diversity`).
            Sampler::Diversity { .. } => {}
        }
    }
}

fn check_p(kind: &'static str, p: f64) -> Result<(), SamplerError> {
    if p.is_finite() && p > 0.0 && p <= 1.0 {
        Ok(())
    } else {
        Err(SamplerError {
            kind,
            key: "p",
            message: format!("must be in (0, 1], got {p}"),
        })
    }
}

/// The documented generator for `seed` and `stream`.
pub fn rng(seed: u64, stream: u128) -> Pcg64 {
    Pcg64::new(u128::from(seed), stream)
}

/// Uniform in [0, 1) with 53 random bits.
pub fn unit(rng: &mut Pcg64) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Uniform integer in 0..n, without modulo bias (0 for n ≤ 1, without drawing).
pub fn below(rng: &mut Pcg64, n: usize) -> usize {
    if n <= 1 {
        return 0;
    }
    let n = n as u64;
    let zone = u64::MAX - (u64::MAX % n + 1) % n; // largest multiple of n, minus 1
    loop {
        let x = rng.next_u64();
        if x <= zone {
            return (x % n) as usize;
        }
    }
}

/// Which steps were kept: `steps[i]` lists the kept steps of trajectory i, ascending.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Selection {
    pub steps: Vec<Vec<usize>>,
}

impl Selection {
    pub fn kept(&self) -> usize {
        self.steps.iter().map(Vec::len).sum()
    }
}

/// The kept steps for `sampler`, seeded. Trajectories are visited in order with one generator,
/// so trajectory i's draws follow trajectory i−1's. Errors if the parameters or the result
/// keep nothing.
pub fn select(trajs: &[Trajectory], sampler: &Sampler, seed: u64) -> Result<Selection, DemoError> {
    sampler.validate()?;
    if let Sampler::Diversity { .. } = sampler {
        return Err(DemoError::Sampler(
            "diversity chooses its own trajectories: use choose_and_subsample".into(),
        ));
    }
    let mut rng = rng(seed, KEEP_STREAM);
    let steps = trajs
        .iter()
        .map(|t| {
            let mut kept = Vec::new();
            sampler.keep(t.len(), &mut rng, &mut kept);
            kept
        })
        .collect();
    non_empty(Selection { steps }, trajs, || format!("{sampler:?}"))
}

fn non_empty(
    sel: Selection,
    trajs: &[Trajectory],
    what: impl Fn() -> String,
) -> Result<Selection, DemoError> {
    if sel.kept() == 0 {
        let total: usize = trajs.iter().map(Trajectory::len).sum();
        return Err(DemoError::Sampler(format!(
            "{} kept 0 of {total} examples in {} trajectories",
            what(),
            trajs.len()
        )));
    }
    Ok(sel)
}

/// Subsamples every trajectory with `sampler` (seeded) into the kept examples.
pub fn subsample(
    trajs: &[Trajectory],
    sampler: &Sampler,
    seed: u64,
) -> Result<ExpertSet, DemoError> {
    let sel = select(trajs, sampler, seed)?;
    ExpertSet::from_selection(trajs, &sel)
}

/// Indices of k of the n trajectories, drawn without replacement (partial Fisher–Yates on
/// 0..n, draw i picks `below(n − i)`), returned ascending.
pub fn choose_indices(n: usize, k: usize, seed: u64) -> Result<Vec<usize>, DemoError> {
    if k < 1 || k > n {
        return Err(DemoError::Sampler(format!(
            "cannot choose {k} of {n} trajectories (need 1 ≤ K ≤ {n})"
        )));
    }
    let mut rng = rng(seed, CHOOSE_STREAM);
    let mut idx: Vec<usize> = (0..n).collect();
    for i in 0..k {
        let j = i + below(&mut rng, n - i);
        idx.swap(i, j);
    }
    idx.truncate(k);
    idx.sort_unstable();
    Ok(idx)
}

/// K of the N trajectories (seeded, see [`choose_indices`]), in file order.
pub fn choose_trajectories(
    trajs: &[Trajectory],
    k: usize,
    seed: u64,
) -> Result<Vec<Trajectory>, DemoError> {
    Ok(choose_indices(trajs.len(), k, seed)?
        .into_iter()
        .map(|i| trajs[i].clone())
        .collect())
}

/// The diversity protocol (paper §5.2): K of N trajectories at a fixed expected number of
/// examples B. Trajectory i (T_i steps) keeps each step with probability p_i = B / (K · T_i),
/// so every trajectory contributes B/K examples on average and the expected total is B.
///
/// Returns the chosen trajectory indices (ascending) and the kept examples, whose `origin`
/// indexes the chosen list. Errors if some p_i > 1 (the budget exceeds the data) or nothing is kept.
pub fn diversity(
    trajs: &[Trajectory],
    k: usize,
    budget: f64,
    seed: u64,
) -> Result<(Vec<usize>, ExpertSet), DemoError> {
    Sampler::Diversity { budget }.validate()?;
    let chosen_idx = choose_indices(trajs.len(), k, seed)?;
    let chosen: Vec<Trajectory> = chosen_idx.iter().map(|&i| trajs[i].clone()).collect();
    let mut rng = rng(seed, KEEP_STREAM);
    let mut steps = Vec::with_capacity(k);
    for (i, t) in chosen.iter().enumerate() {
        let p = budget / (k as f64 * t.len() as f64);
        if p > 1.0 {
            return Err(DemoError::Sampler(format!(
                "diversity: budget {budget} over K = {k} needs {:.1} examples from trajectory {} which has only {} steps",
                budget / k as f64,
                chosen_idx[i],
                t.len()
            )));
        }
        let mut kept = Vec::new();
        Sampler::Uniform { p }.keep(t.len(), &mut rng, &mut kept);
        steps.push(kept);
    }
    let sel = non_empty(Selection { steps }, &chosen, || {
        format!("diversity(K = {k}, budget = {budget})")
    })?;
    Ok((chosen_idx, ExpertSet::from_selection(&chosen, &sel)?))
}

/// Choose `k` of `trajs` and keep examples with `sampler`: [`diversity`] for
/// `Sampler::Diversity`, else [`choose_indices`] then [`subsample`] of the chosen. Returns the
/// chosen indices (ascending) and the kept examples, whose `origin` indexes the chosen list.
pub fn choose_and_subsample(
    trajs: &[Trajectory],
    k: usize,
    sampler: &Sampler,
    seed: u64,
) -> Result<(Vec<usize>, ExpertSet), DemoError> {
    if let Sampler::Diversity { budget } = *sampler {
        return diversity(trajs, k, budget, seed);
    }
    let idx = choose_indices(trajs.len(), k, seed)?;
    let chosen: Vec<Trajectory> = idx.iter().map(|&i| trajs[i].clone()).collect();
    let set = subsample(&chosen, sampler, seed)?;
    Ok((idx, set))
}
