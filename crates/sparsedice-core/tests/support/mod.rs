//! Small seeded batches for the learner tests (odd sizes on purpose).
#![allow(dead_code)]

use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;
use sparsedice_core::{Algo, Batch, HyperParams, Learner};

pub const S: usize = 7;
pub const A: usize = 3;
pub const B: usize = 11;

pub struct Data {
    pub v: Vec<Vec<f32>>,
}

impl Data {
    /// Batch `k` of a deterministic stream.
    pub fn new(k: u64) -> Self {
        let mut rng = Pcg64::seed_from_u64(1000 + k);
        let mut v: Vec<Vec<f32>> = Vec::new();
        for _ in 0..4 {
            v.push(
                (0..B * S)
                    .map(|_| rng.sample::<f32, _>(StandardNormal))
                    .collect(),
            );
        }
        for i in 0..3 {
            // expert actions include exact ±1 (as real expert data does)
            v.push(
                (0..B * A)
                    .map(|j| {
                        if i == 0 && j % 5 == 0 {
                            1.0
                        } else {
                            rng.random_range(-1.0f32..1.0)
                        }
                    })
                    .collect(),
            );
        }
        // DAC's SAC states: the replay states with the absorbing flag (last column) cleared,
        // except row 2, which is absorbing (zeros, flag 1).
        let mut sac = v[2].clone();
        for (i, row) in sac.chunks_exact_mut(S).enumerate() {
            if i == 2 {
                row.fill(0.0);
                row[S - 1] = 1.0;
            } else {
                row[S - 1] = 0.0;
            }
        }
        v.push(sac);
        Data { v }
    }
    pub fn batch(&self) -> Batch<'_> {
        let v = &self.v;
        Batch {
            expert_s: &v[0],
            expert_s2: &v[1],
            rb_s: &v[2],
            rb_s2: &v[3],
            expert_a: &v[4],
            rb_a: &v[5],
            expert_contrast_a: &v[6],
            sac_s: &v[7],
            sac_a: &v[5],
            sac_s2: &v[3],
        }
    }
}

pub fn hp() -> HyperParams {
    HyperParams {
        hidden: 9,
        pi_lr: 1e-3,
        // Every SparseDice term on, so the tests cover all seven (the defaults switch some off).
        weights: sparsedice_core::SparseDiceWeights::all(1.0),
        ..HyperParams::default()
    }
}

pub fn learner(algo: Algo, hp: &HyperParams, seed: u64) -> Learner {
    Learner::new(algo, S, A, hp, seed).expect("valid learner")
}

/// All parameters (ν, π, targets; DAC's discriminator, critics, targets and log α) as one
/// vector, for bitwise comparisons.
pub fn params(l: &Learner) -> Vec<u32> {
    let mut v: Vec<u32> = l
        .nu()
        .data
        .iter()
        .chain(&l.actor().net.data)
        .chain(&l.target_nu().data)
        .chain(&l.target_actor().net.data)
        .map(|x| x.to_bits())
        .collect();
    if let Some(d) = l.dac() {
        let nets = [&d.disc, &d.q[0], &d.q[1], &d.tgt_q[0], &d.tgt_q[1]];
        v.extend(nets.iter().flat_map(|m| m.data.iter().map(|x| x.to_bits())));
        v.push(d.log_alpha.to_bits());
    }
    if let Some(r) = l.ratio_disc() {
        v.extend(r.net.data.iter().map(|x| x.to_bits()));
    }
    v
}

/// `hp()` with `disc_ratio` on (λ = 0.7, a small discriminator).
pub fn hp_ratio() -> HyperParams {
    HyperParams {
        disc_ratio: Some(sparsedice_core::DiscRatioParams {
            weight: 0.7,
            disc_hidden: 6,
            ..Default::default()
        }),
        ..hp()
    }
}

pub fn train(l: &mut Learner, from: u64, n: u64) {
    for k in from..from + n {
        let d = Data::new(k);
        l.update(&d.batch()).expect("update");
    }
}
