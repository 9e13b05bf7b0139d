//! Which forward passes one update needs, and how they are stacked into a few big matrices.
//!
//! All ν evaluations of an update share ν's parameters, so their inputs are stacked into one
//! `[blocks·b, D]` matrix and pushed through ν with one GEMM per layer (likewise the actor's
//! samples). A *block* is `b` rows: one (state batch, action batch) pair.

use crate::config::{Algo, HyperParams};

/// The actor samples of one update (the reference oracle's names).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sample {
    /// a′_E ~ π(·|s*′): dice and GP.
    NextExpert = 0,
    /// a′_R ~ π(·|s′): dice and GP.
    NextRb = 1,
    /// a0 ~ π(·|s*) (s0 := expert s): dice linear term.
    Init = 2,
    /// a_re ~ π(·|s): term 3.
    RbExpert = 3,
    /// a_b ~ π(·|s′): term 5 (only inside ν_t).
    Bellman = 4,
    /// a_bc ~ π(·|s*): term 6.
    Bc = 5,
    /// a_si ~ π(·|s): term 7.
    SelfImit = 6,
}

pub const SAMPLES: [Sample; 7] = [
    Sample::NextExpert,
    Sample::NextRb,
    Sample::Init,
    Sample::RbExpert,
    Sample::Bellman,
    Sample::Bc,
    Sample::SelfImit,
];
#[cfg(feature = "oracle")]
pub const SAMPLE_NAMES: [&str; 7] = [
    "next_expert",
    "next_rb",
    "init",
    "rb_expert",
    "bellman",
    "bc",
    "self",
];

/// The four state batches of a [`crate::Batch`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Src {
    ExpertS,
    ExpertS2,
    RbS,
    RbS2,
}

impl Sample {
    pub fn states(self) -> Src {
        match self {
            Sample::NextExpert => Src::ExpertS2,
            Sample::NextRb | Sample::Bellman => Src::RbS2,
            Sample::Init | Sample::Bc => Src::ExpertS,
            Sample::RbExpert | Sample::SelfImit => Src::RbS,
        }
    }
}

/// Block indices of the current-ν stack. The first five always exist; the GP's two blocks
/// are last.
#[derive(Clone, Copy, Debug)]
pub struct NuBlocks {
    /// ν(s*, a*), ν(s*′, a′_E), ν(s*, a0), ν(s, a), ν(s′, a′_R)
    pub e: usize,
    pub next_e: usize,
    pub init: usize,
    pub r: usize,
    pub next_r: usize,
    /// ν(s*, ã) (term 1), ν(s, a″) (term 2), ν(s, a_re) (term 3)
    pub ce: Option<usize>,
    pub cr: Option<usize>,
    pub re: Option<usize>,
    /// First of the two GP blocks (expert-side and next-state-side interpolations).
    pub gp: usize,
    pub count: usize,
}

/// Block indices of the target-ν stack: ν_t(s*, a*), ν_t(s, a_t), ν_t(s′, a_b).
#[derive(Clone, Copy, Debug)]
pub struct TgtBlocks {
    pub e: Option<usize>,
    pub r: Option<usize>,
    pub next: Option<usize>,
    pub count: usize,
}

#[derive(Clone, Debug)]
pub struct Plan {
    pub obs: usize,
    pub act: usize,
    pub hidden: usize,
    pub sigmoid: bool,
    /// With the sigmoid: the GP rows' slope is the logit's (`c = 1`), not σ(f)'s.
    pub gp_logit: bool,
    pub gamma: f64,
    pub alpha: f64,
    pub gp_eps: f64,
    /// ν carries an output bias (only the folded network of `BatchNorm::Output`).
    pub nu_out_bias: bool,
    /// Weight of the state-slope penalty `mean ‖∂ν/∂s‖²` on the GP rows (0 = off).
    pub state_slope: f64,
    /// SparseDice weights 1..7 (a term is on iff its weight ≠ 0).
    pub w: [f64; 7],
    /// The owner sample of each current-actor block (it supplies the block's noise).
    pub pi_blocks: Vec<Sample>,
    /// Sample → current-actor block (shared samples map to the same block).
    pub block_of: [Option<usize>; 7],
    /// Whether π_t is sampled (term 2's a_t).
    pub tgt_pi: bool,
    pub nu: NuBlocks,
    pub tgt: TgtBlocks,
}

impl Plan {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        obs: usize,
        act: usize,
        hidden: usize,
        sigmoid: bool,
        gamma: f64,
        alpha: f64,
        w: [f64; 7],
        share: bool,
    ) -> Self {
        let on = |t: Term| w[t as usize] != 0.0;
        let mut pi_blocks = Vec::new();
        let mut block_of = [None; 7];
        let add = |s: Sample, pi_blocks: &mut Vec<Sample>, block_of: &mut [Option<usize>; 7]| {
            block_of[s as usize] = Some(pi_blocks.len());
            pi_blocks.push(s);
        };
        add(Sample::NextExpert, &mut pi_blocks, &mut block_of);
        add(Sample::NextRb, &mut pi_blocks, &mut block_of);
        add(Sample::Init, &mut pi_blocks, &mut block_of);
        if on(Term::RbExpert) {
            add(Sample::RbExpert, &mut pi_blocks, &mut block_of);
        }
        // Term k's sample, and the sample it may share (same states, same policy).
        for (k, s, partner) in [
            (Term::Bellman, Sample::Bellman, Sample::NextRb),
            (Term::Bc, Sample::Bc, Sample::Init),
            (Term::SelfImitation, Sample::SelfImit, Sample::RbExpert),
        ] {
            if !on(k) {
                continue;
            }
            match block_of[partner as usize] {
                Some(blk) if share => block_of[s as usize] = Some(blk),
                _ => add(s, &mut pi_blocks, &mut block_of),
            }
        }
        let mut count = 5;
        let next = |cond: bool, count: &mut usize| {
            cond.then(|| {
                *count += 1;
                *count - 1
            })
        };
        let ce = next(on(Term::ExpertContrastive), &mut count);
        let cr = next(on(Term::RbContrastive), &mut count);
        let re = next(on(Term::RbExpert), &mut count);
        let nu = NuBlocks {
            e: 0,
            next_e: 1,
            init: 2,
            r: 3,
            next_r: 4,
            ce,
            cr,
            re,
            gp: count,
            count: count + 2,
        };
        let any_sd = w.iter().any(|&x| x != 0.0);
        let mut tc = 0;
        let te = next(any_sd, &mut tc);
        let tr = next(on(Term::RbContrastive), &mut tc);
        let tn = next(on(Term::Bellman), &mut tc);
        Plan {
            obs,
            act,
            hidden,
            sigmoid,
            gp_logit: false,
            gamma,
            alpha,
            gp_eps: f32::EPSILON as f64,
            nu_out_bias: false,
            state_slope: 0.0,
            w,
            pi_blocks,
            block_of,
            tgt_pi: on(Term::RbContrastive),
            nu,
            tgt: TgtBlocks {
                e: te,
                r: tr,
                next: tn,
                count: tc,
            },
        }
    }

    pub fn from_hp(algo: Algo, obs: usize, act: usize, hp: &HyperParams) -> Self {
        let mut p = Plan::new(
            obs,
            act,
            hp.hidden,
            hp.sigmoid(algo),
            hp.gamma,
            hp.alpha,
            hp.effective_weights(algo).as_array(),
            hp.share_samples,
        );
        p.nu_out_bias = hp.batch_norm == crate::config::BatchNorm::Output;
        p.gp_logit = p.sigmoid && hp.gp_on == crate::config::GpOn::Logit;
        if matches!(algo, Algo::ValueDice | Algo::SparseDice) {
            p.state_slope = hp.state_slope_weight;
        }
        p
    }

    /// Whether SparseDice term `t` has a nonzero weight.
    pub fn on(&self, t: Term) -> bool {
        self.w[t as usize] != 0.0
    }

    pub fn d(&self) -> usize {
        self.obs + self.act
    }
}

/// Coefficients of the terms in the two losses whose gradients one backward pass takes.
/// The learner uses [`Coefs::losses`]; the reference probe takes one term at a time.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Coefs {
    pub nu_nonlinear: f64,
    pub nu_linear: f64,
    pub nu_gp: f64,
    /// The state-slope penalty in ν's loss.
    pub nu_ss: f64,
    /// SparseDice terms 1..5 in ν's loss.
    pub nu_sd: [f64; 5],
    pub pi_nonlinear: f64,
    pub pi_linear: f64,
    pub pi_orth: f64,
    /// SparseDice terms 3, 6, 7 in π's loss.
    pub pi_rb_expert: f64,
    pub pi_bc: f64,
    pub pi_self: f64,
}

impl Coefs {
    /// `ν_loss = dice_loss + gp·GP + ss·SS + Σ_{k≤5} w_k T_k`,
    /// `π_loss = −dice_loss + orth·R + w_3 T_3 + w_6 T_6 + w_7 T_7`
    /// with `dice_loss = nonlinear − linear`.
    pub fn losses(plan: &Plan, gp_weight: f64, orth_weight: f64) -> Self {
        let w = plan.w;
        Coefs {
            nu_nonlinear: 1.0,
            nu_linear: -1.0,
            nu_gp: gp_weight,
            nu_ss: plan.state_slope,
            nu_sd: [w[0], w[1], w[2], w[3], w[4]],
            pi_nonlinear: -1.0,
            pi_linear: 1.0,
            pi_orth: orth_weight,
            pi_rb_expert: w[2],
            pi_bc: w[5],
            pi_self: w[6],
        }
    }

    pub fn any_pi(&self) -> bool {
        self.pi_nonlinear != 0.0
            || self.pi_linear != 0.0
            || self.pi_rb_expert != 0.0
            || self.pi_bc != 0.0
            || self.pi_self != 0.0
    }
}

/// Unweighted term values of one update (`None`: term disabled).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Terms {
    pub dice_nonlinear: f64,
    pub dice_linear: f64,
    pub dice_loss: f64,
    pub grad_penalty: f64,
    /// `mean ‖∂ν/∂s‖²` over the GP rows (`None`: off).
    pub state_slope: Option<f64>,
    pub orth_reg: f64,
    /// SparseDice terms 1..7.
    pub sd: [Option<f64>; 7],
    pub nu_loss: f64,
    pub pi_loss: f64,
}

/// SparseDice's seven regularizers, numbered 1–7 as in the paper (see `sparsedice.rs`)
/// (`Term::Bellman` is term 5); `t as usize` is the 0-based index into the weight and
/// coefficient arrays.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Term {
    /// 1: `max(0, ν(s*, ã) − ν_t(s*, a*))`, random expert actions ã kept below the expert's.
    ExpertContrastive = 0,
    /// 2: `max(0, ν(s, a″) − ν_t(s, a_t))`, uniform actions a″ kept below the policy's.
    RbContrastive = 1,
    /// 3: `max(0, ν(s, a_re) − μ_D)`, the policy's replay values kept below the expert mean.
    RbExpert = 2,
    /// 4: `(ν(s*, a*) − μ_D)²`, anchoring ν on the expert pairs.
    ExpertMean = 3,
    /// 5: `(ν(s, a) − [(1−γ)μ_D + γ ν_t(s′, a_b)])²`, a Bellman residual on replay pairs.
    Bellman = 4,
    /// 6: `‖a_bc − a*‖²`, the policy's expert imitation (BC).
    Bc = 5,
    /// 7: `‖a_si − a‖²`, the policy's self-imitation on replay pairs.
    SelfImitation = 6,
}

impl Term {
    pub const ALL: [Term; 7] = [
        Term::ExpertContrastive,
        Term::RbContrastive,
        Term::RbExpert,
        Term::ExpertMean,
        Term::Bellman,
        Term::Bc,
        Term::SelfImitation,
    ];

    /// The paper's number (1–7).
    pub fn number(self) -> usize {
        self as usize + 1
    }

    /// The config key (`learner.weights.<name>`) and the losses.csv column.
    pub fn name(self) -> &'static str {
        SD_TERM_NAMES[self as usize]
    }
}

pub const SD_TERM_NAMES: [&str; 7] = [
    "expert_contrastive",
    "rb_contrastive",
    "rb_expert",
    "expert_mean",
    "bellman",
    "bc",
    "self_imitation",
];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::GpOn;

    #[test]
    fn gp_on_logit_only_matters_with_the_sigmoid() {
        let hp = HyperParams {
            gp_on: GpOn::Logit,
            ..HyperParams::default()
        };
        assert!(Plan::from_hp(Algo::SparseDice, 3, 2, &hp).gp_logit);
        // ValueDICE has no sigmoid by default: its ν is its logit already.
        assert!(!Plan::from_hp(Algo::ValueDice, 3, 2, &hp).gp_logit);
        let off = HyperParams {
            nu_sigmoid: Some(false),
            ..hp.clone()
        };
        assert!(!Plan::from_hp(Algo::SparseDice, 3, 2, &off).gp_logit);
        let default = HyperParams::default();
        assert!(!Plan::from_hp(Algo::SparseDice, 3, 2, &default).gp_logit);
    }
}
