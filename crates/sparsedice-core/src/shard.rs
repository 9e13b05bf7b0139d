//! One shard of an update: a contiguous range of `b` batch rows, taken through every block
//! (so two shards can run on two cores with no communication until the reductions).
//!
//! Phase 1 ([`Shard::forward`]): actor samples, the stacked ν and ν_t forward passes, and the
//! *unit* backward of ν (∂f/∂z2, ∂f/∂z1, ∂f/∂x with upstream 1 per row) — both the losses'
//! parameter gradients and the gradient penalty's input gradient reuse it.
//!
//! Phase 2 ([`Shard::backward`]): per-row upstreams from the global scalars, the GP's second
//! order pass, and parameter gradients of both nets (partial sums over this shard's rows).
//!
//! ν(x) = σ?(f), `f = relu(relu(x W0 + b0) W1 + b1) W2`. Unit backward:
//! `δ2 = [z2 > 0] ⊙ w2ᵀ`, `δ1 = (δ2 W1ᵀ) ⊙ [z1 > 0]`, `q = δ1 W0ᵀ` (= ∂f/∂x), and with
//! `c = σ′(f)` (or 1) the input gradient is `g = c q`. For a row with upstream `up` on ν the
//! parameter gradients are those of `f` with upstream `uf = up · c`:
//! `∂W2 += uf h2`, `∂W1 += h1ᵀ (uf δ2)`, `∂b1 += uf δ2`, `∂W0 += xᵀ (uf δ1)`, `∂b0 += uf δ1`.
//!
//! Gradient penalty rows, second order (Γ = ∂GP/∂g, `Gq = c Γ` = ∂GP/∂q, `dc = Γ·q`):
//! `∂W0 += Gqᵀ δ1`, `dA = (Gq W0) ⊙ [z1 > 0]`, `∂W1 += dAᵀ δ2`, `∂w2 += (dA W1) ⊙ [z2 > 0]`;
//! with the sigmoid, `f` also gets upstream `df = dc σ(1−σ)(1−2σ)` (the path through c), which
//! reaches every parameter like an ordinary row. Both are folded into one GEMM per kernel:
//! `∂W1 = L1ᵀ δ2` with `L1 = uf h1 (+ dA)`, `∂W0 = L0ᵀ δ1` with `L0 = uf x (+ Gq)`.

use crate::actor::{Actor, ActorCache};
use crate::linalg::{self, gemm};
use crate::nn::{Mlp, relu_mask};
use crate::plan::{Coefs, Plan, Sample, Src, Term};
use crate::prof::{Clock, Phase, Prof};
use crate::real::{Real, sigmoid};
use crate::{sparsedice, valuedice};

/// Rows `r0..r0 + b` of a global `[B, w]` array.
fn rows_of<T>(m: &[T], r0: usize, b: usize, w: usize) -> &[T] {
    &m[r0 * w..(r0 + b) * w]
}

/// The four networks of an update (current and target).
#[derive(Clone, Copy)]
pub struct Nets<'a, T> {
    pub nu: &'a Mlp<T>,
    pub pi: &'a Actor<T>,
    pub tgt_nu: &'a Mlp<T>,
    pub tgt_pi: &'a Actor<T>,
}

/// Every input of one update, all random draws included (global `B` rows each).
#[derive(Clone, Copy)]
pub struct Inputs<'a, T> {
    pub expert_s: &'a [T],
    pub expert_a: &'a [T],
    pub expert_s2: &'a [T],
    pub rb_s: &'a [T],
    pub rb_a: &'a [T],
    pub rb_s2: &'a [T],
    /// ã (term 1).
    pub contrast_a: &'a [T],
    /// a″ (term 2).
    pub uniform_a: &'a [T],
    /// u, `[B]`.
    pub gp_u: &'a [T],
    /// ε per [`Sample`] (only the owners of actor blocks are read).
    pub eps: [&'a [T]; 7],
    /// ε of π_t's sample (term 2).
    pub eps_tgt: &'a [T],
    /// Per-row priors of the log-sum-exp term `[2B]` (expert rows, then replay rows), or
    /// `None` for ValueDICE's constants (see [`crate::ratio`]).
    pub prior: Option<&'a [T]>,
}

impl<'a, T> Inputs<'a, T> {
    pub fn states(&self, s: Src) -> &'a [T] {
        match s {
            Src::ExpertS => self.expert_s,
            Src::ExpertS2 => self.expert_s2,
            Src::RbS => self.rb_s,
            Src::RbS2 => self.rb_s2,
        }
    }
}

/// Global scalars a shard needs in phase 2.
#[derive(Clone, Copy, Debug, Default)]
pub struct Globals<T> {
    pub dice: valuedice::Dice<T>,
    pub mu_d: T,
    pub b_total: usize,
}

#[derive(Clone, Debug)]
pub struct Shard<T> {
    /// Rows per block, and the first global row.
    pub b: usize,
    pub r0: usize,
    pub pi: ActorCache<T>,
    pub tpi: ActorCache<T>,
    // current ν stack, `n = blocks · b` rows
    pub x: Vec<T>,
    pub h1: Vec<T>,
    pub h2: Vec<T>,
    pub f: Vec<T>,
    /// ν value (after the optional sigmoid) and `c = σ′(f)` (or 1).
    pub v: Vec<T>,
    pub c: Vec<T>,
    pub d2: Vec<T>,
    pub d1: Vec<T>,
    /// ∂f/∂a for every row (filled only for blocks whose actions come from π), `[n, A]`.
    pub ga: Vec<T>,
    /// ∂f/∂X of the GP rows, `[2b, D]`, and their norms `‖c q + ε‖`.
    pub gq_unit: Vec<T>,
    pub gp_norm: Vec<T>,
    /// `‖c q[:S]‖²` per GP row (the state-slope penalty's summands).
    pub ss_sq: Vec<T>,
    // target ν stack
    pub tx: Vec<T>,
    pub th1: Vec<T>,
    pub th2: Vec<T>,
    pub tv: Vec<T>,
    // phase 2
    pub up_nu: Vec<T>,
    pub up_pi: Vec<T>,
    pub uf: Vec<T>,
    pub l1: Vec<T>,
    pub l0: Vec<T>,
    pub gq: Vec<T>,
    pub da_gp: Vec<T>,
    pub dd2: Vec<T>,
    pub g_nu: Mlp<T>,
    pub g_pi: Mlp<T>,
    pub orth_scratch: Vec<T>,
    pub prof: Prof,
}

impl<T: Real> Shard<T> {
    pub fn new(plan: &Plan, b: usize, r0: usize) -> Self {
        let (s, a, h, d) = (plan.obs, plan.act, plan.hidden, plan.d());
        let z = T::lit(0.0);
        let n = plan.nu.count * b;
        let nt = plan.tgt.count * b;
        Shard {
            b,
            r0,
            pi: ActorCache::new(plan.pi_blocks.len() * b, s, h, a),
            tpi: ActorCache::new(if plan.tgt_pi { b } else { 0 }, s, h, a),
            x: vec![z; n * d],
            h1: vec![z; n * h],
            h2: vec![z; n * h],
            f: vec![z; n],
            v: vec![z; n],
            c: vec![z; n],
            d2: vec![z; n * h],
            d1: vec![z; n * h],
            ga: vec![z; n * a],
            gq_unit: vec![z; 2 * b * d],
            gp_norm: vec![z; 2 * b],
            ss_sq: vec![z; 2 * b],
            tx: vec![z; nt * d],
            th1: vec![z; nt * h],
            th2: vec![z; nt * h],
            tv: vec![z; nt],
            up_nu: vec![z; n],
            up_pi: vec![z; n],
            uf: vec![z; n],
            l1: vec![z; n * h],
            l0: vec![z; n * d],
            gq: vec![z; 2 * b * d],
            da_gp: vec![z; 2 * b * h],
            dd2: vec![z; 2 * b * h],
            g_nu: Mlp::zeros([d, h, h, 1], plan.nu_out_bias),
            g_pi: Mlp::zeros([s, h, h, 2 * a], true),
            orth_scratch: Vec::new(),
            prof: Prof::default(),
        }
    }

    /// Rows of block `k` of a `[n, w]` stack.
    pub fn blk<'a>(&self, m: &'a [T], k: usize, w: usize) -> &'a [T] {
        &m[k * self.b * w..(k + 1) * self.b * w]
    }

    /// The current actor's sampled actions of `sample` (`[b, A]`).
    pub fn act_of(&self, plan: &Plan, sample: Sample) -> Option<&[T]> {
        plan.block_of[sample as usize].map(|k| self.blk(&self.pi.a, k, plan.act))
    }

    pub fn forward(&mut self, plan: &Plan, nets: &Nets<'_, T>, inp: &Inputs<'_, T>) {
        let (s, a, h, d, b) = (plan.obs, plan.act, plan.hidden, plan.d(), self.b);
        let mut clock = Clock::start();
        // 1. actor samples, one stacked pass
        for (k, &smp) in plan.pi_blocks.iter().enumerate() {
            let st = rows_of(inp.states(smp.states()), self.r0, self.b, s);
            self.pi.s[k * b * s..(k + 1) * b * s].copy_from_slice(st);
            let e = rows_of(inp.eps[smp as usize], self.r0, self.b, a);
            self.pi.eps[k * b * a..(k + 1) * b * a].copy_from_slice(e);
        }
        self.pi.forward(nets.pi);
        if plan.tgt_pi {
            let st = rows_of(inp.rb_s, self.r0, self.b, s);
            self.tpi.s.copy_from_slice(st);
            let e = rows_of(inp.eps_tgt, self.r0, self.b, a);
            self.tpi.eps.copy_from_slice(e);
            self.tpi.forward(nets.tgt_pi);
        }
        self.prof.lap(Phase::ActorFwd, &mut clock);
        // 2. ν inputs [state | action], block by block
        let nb = &plan.nu;
        let pa = |smp: Sample| plan.block_of[smp as usize].map(|k| k * b * a).unwrap_or(0);
        let fill = |x: &mut [T], k: usize, st: &[T], ac: &[T]| {
            for i in 0..b {
                let row = &mut x[(k * b + i) * d..(k * b + i + 1) * d];
                row[..s].copy_from_slice(&st[i * s..(i + 1) * s]);
                row[s..].copy_from_slice(&ac[i * a..(i + 1) * a]);
            }
        };
        let (es, ea, es2) = (
            rows_of(inp.expert_s, self.r0, self.b, s),
            rows_of(inp.expert_a, self.r0, self.b, a),
            rows_of(inp.expert_s2, self.r0, self.b, s),
        );
        let (rs, ra, rs2) = (
            rows_of(inp.rb_s, self.r0, self.b, s),
            rows_of(inp.rb_a, self.r0, self.b, a),
            rows_of(inp.rb_s2, self.r0, self.b, s),
        );
        let pia = &self.pi.a;
        let ab = |smp: Sample| &pia[pa(smp)..pa(smp) + b * a];
        fill(&mut self.x, nb.e, es, ea);
        fill(&mut self.x, nb.next_e, es2, ab(Sample::NextExpert));
        fill(&mut self.x, nb.init, es, ab(Sample::Init));
        fill(&mut self.x, nb.r, rs, ra);
        fill(&mut self.x, nb.next_r, rs2, ab(Sample::NextRb));
        if let Some(k) = nb.ce {
            fill(
                &mut self.x,
                k,
                es,
                rows_of(inp.contrast_a, self.r0, self.b, a),
            );
        }
        if let Some(k) = nb.cr {
            fill(
                &mut self.x,
                k,
                rs,
                rows_of(inp.uniform_a, self.r0, self.b, a),
            );
        }
        if let Some(k) = nb.re {
            fill(&mut self.x, k, rs, ab(Sample::RbExpert));
        }
        // GP interpolations: X = u x_expert-side + (1 − u) x_replay-side, row by row.
        let u = rows_of(inp.gp_u, self.r0, self.b, 1);
        for (half, (ke, kr)) in [(nb.e, nb.r), (nb.next_e, nb.next_r)]
            .into_iter()
            .enumerate()
        {
            for i in 0..b {
                let (ui, vi) = (u[i], T::lit(1.0) - u[i]);
                let dst = (nb.gp + half) * b + i;
                for j in 0..d {
                    self.x[dst * d + j] =
                        ui * self.x[(ke * b + i) * d + j] + vi * self.x[(kr * b + i) * d + j];
                }
            }
        }
        // 3. ν forward over the whole stack
        let n = nb.count * b;
        nets.nu
            .forward(&self.x, n, &mut self.h1, &mut self.h2, &mut self.f);
        for i in 0..n {
            let f = self.f[i];
            if plan.sigmoid {
                let sg = sigmoid(f);
                self.v[i] = sg;
                self.c[i] = sg * (T::lit(1.0) - sg);
            } else {
                self.v[i] = f;
                self.c[i] = T::lit(1.0);
            }
        }
        if plan.gp_logit {
            let gp0 = nb.gp * b;
            self.c[gp0..gp0 + 2 * b].fill(T::lit(1.0));
        }
        self.prof.lap(Phase::NuFwd, &mut clock);
        // 4. unit backward: δ2, δ1, and q = ∂f/∂x where it is needed
        let w2 = nets.nu.w(2);
        let zero = T::lit(0.0);
        for (drow, hrow) in self.d2[..n * h]
            .chunks_exact_mut(h)
            .zip(self.h2.chunks_exact(h))
        {
            for ((o, &hh), &w) in drow.iter_mut().zip(hrow).zip(w2) {
                *o = if hh > zero { w } else { zero };
            }
        }
        gemm(
            &mut self.d1[..n * h],
            linalg::n(&self.d2, n, h),
            linalg::t(nets.nu.w(1), h, h),
            false,
        );
        relu_mask(&mut self.d1[..n * h], &self.h1[..n * h]);
        let w0 = nets.nu.w(0);
        let w0_act = &w0[s * h..d * h];
        for k in [Some(nb.next_e), Some(nb.init), Some(nb.next_r), nb.re]
            .into_iter()
            .flatten()
        {
            gemm(
                &mut self.ga[k * b * a..(k + 1) * b * a],
                linalg::n(&self.d1[k * b * h..(k + 1) * b * h], b, h),
                linalg::t(w0_act, a, h),
                false,
            );
        }
        let gp0 = nb.gp * b;
        gemm(
            &mut self.gq_unit,
            linalg::n(&self.d1[gp0 * h..(gp0 + 2 * b) * h], 2 * b, h),
            linalg::t(w0, d, h),
            false,
        );
        for i in 0..2 * b {
            self.gp_norm[i] = valuedice::gp_norm(
                &self.gq_unit[i * d..(i + 1) * d],
                self.c[gp0 + i],
                plan.gp_eps,
            );
        }
        if plan.state_slope != 0.0 {
            for i in 0..2 * b {
                let c = self.c[gp0 + i];
                self.ss_sq[i] = self.gq_unit[i * d..i * d + s]
                    .iter()
                    .fold(zero, |acc, &x| acc + c * x * c * x);
            }
        }
        self.prof.lap(Phase::NuUnitBwd, &mut clock);
        // 5. target ν (forward only)
        let tb = &plan.tgt;
        if tb.count > 0 {
            if let Some(k) = tb.e {
                fill(&mut self.tx, k, es, ea);
            }
            if let Some(k) = tb.r {
                fill(&mut self.tx, k, rs, &self.tpi.a);
            }
            if let Some(k) = tb.next {
                fill(&mut self.tx, k, rs2, ab(Sample::Bellman));
            }
            let nt = tb.count * b;
            nets.tgt_nu
                .forward(&self.tx, nt, &mut self.th1, &mut self.th2, &mut self.tv);
            if plan.sigmoid {
                for v in &mut self.tv[..nt] {
                    *v = sigmoid(*v);
                }
            }
        }
        self.prof.lap(Phase::TargetFwd, &mut clock);
    }

    /// Phase 2: upstreams and this shard's partial gradients (`g_nu`, `g_pi`). Returns the
    /// share `orth_part = (part, parts)` of the orthogonal regulariser's value.
    pub fn backward(
        &mut self,
        plan: &Plan,
        nets: &Nets<'_, T>,
        inp: &Inputs<'_, T>,
        gl: &Globals<T>,
        co: &Coefs,
        orth_part: (usize, usize),
    ) -> T {
        let (a, h, d, b) = (plan.act, plan.hidden, plan.d(), self.b);
        let nb = plan.nu;
        let n = nb.count * b;
        let bt = gl.b_total;
        let zero = T::lit(0.0);
        let mut clock = Clock::start();
        self.g_nu.data.fill(zero);
        self.g_pi.data.fill(zero);
        self.up_nu.fill(zero);
        self.up_pi.fill(zero);

        // 1. per-row upstreams ∂loss/∂ν_i for both losses
        for (up, c_nl, c_lin) in [
            (true, co.nu_nonlinear, co.nu_linear),
            (false, co.pi_nonlinear, co.pi_linear),
        ] {
            let buf = if up { &mut self.up_nu } else { &mut self.up_pi };
            let (ue, rest) = buf.split_at_mut(b);
            let (ue2, rest) = rest.split_at_mut(b);
            let (u0, rest) = rest.split_at_mut(b);
            let (ur, rest) = rest.split_at_mut(b);
            let ur2 = &mut rest[..b];
            let vb = |k: usize| &self.v[k * b..(k + 1) * b];
            valuedice::upstream(
                &gl.dice,
                c_nl,
                c_lin,
                plan.gamma,
                plan.alpha,
                bt,
                inp.prior.map(|p| (p, self.r0)),
                [
                    vb(nb.e),
                    vb(nb.next_e),
                    vb(nb.init),
                    vb(nb.r),
                    vb(nb.next_r),
                ],
                [ue, ue2, u0, ur, ur2],
            );
        }
        let tb = &plan.tgt;
        let tv = |k: Option<usize>| k.map(|k| &self.tv[k * b..(k + 1) * b]);
        let mu_d = gl.mu_d;
        let v = &self.v;
        let vb = |k: usize| &v[k * b..(k + 1) * b];
        if let (Some(k), Some(t)) = (nb.ce, tv(tb.e)) {
            sparsedice::hinge_upstream(
                vb(k),
                |i| t[i],
                co.nu_sd[Term::ExpertContrastive as usize],
                bt,
                &mut self.up_nu[k * b..(k + 1) * b],
            );
        }
        if let (Some(k), Some(t)) = (nb.cr, tv(tb.r)) {
            sparsedice::hinge_upstream(
                vb(k),
                |i| t[i],
                co.nu_sd[Term::RbContrastive as usize],
                bt,
                &mut self.up_nu[k * b..(k + 1) * b],
            );
        }
        if let Some(k) = nb.re {
            sparsedice::hinge_upstream(
                vb(k),
                |_| mu_d,
                co.nu_sd[Term::RbExpert as usize],
                bt,
                &mut self.up_nu[k * b..(k + 1) * b],
            );
            sparsedice::hinge_upstream(
                vb(k),
                |_| mu_d,
                co.pi_rb_expert,
                bt,
                &mut self.up_pi[k * b..(k + 1) * b],
            );
        }
        if plan.on(Term::ExpertMean) {
            let k = nb.e;
            sparsedice::square_upstream(
                vb(k),
                |_| mu_d,
                co.nu_sd[Term::ExpertMean as usize],
                bt,
                &mut self.up_nu[k * b..(k + 1) * b],
            );
        }
        if let Some(t) = tv(tb.next) {
            let k = nb.r;
            let g = plan.gamma;
            sparsedice::square_upstream(
                vb(k),
                |i| sparsedice::bellman_target(mu_d, t[i], g),
                co.nu_sd[Term::Bellman as usize],
                bt,
                &mut self.up_nu[k * b..(k + 1) * b],
            );
        }

        self.prof.lap(Phase::Upstreams, &mut clock);
        // 2. π: action upstreams, then the actor's backward
        if co.any_pi() {
            self.pi.da.fill(zero);
            let links = [
                Some((nb.next_e, Sample::NextExpert)),
                Some((nb.init, Sample::Init)),
                Some((nb.next_r, Sample::NextRb)),
                nb.re.map(|k| (k, Sample::RbExpert)),
            ];
            for (k, smp) in links.into_iter().flatten() {
                let Some(pb) = plan.block_of[smp as usize] else {
                    continue;
                };
                for i in 0..b {
                    let row = k * b + i;
                    let scale = self.up_pi[row] * self.c[row];
                    let da = &mut self.pi.da[(pb * b + i) * a..(pb * b + i + 1) * a];
                    for (o, &g) in da.iter_mut().zip(&self.ga[row * a..(row + 1) * a]) {
                        *o += scale * g;
                    }
                }
            }
            for (smp, target, c) in [
                (Sample::Bc, inp.expert_a, co.pi_bc),
                (Sample::SelfImit, inp.rb_a, co.pi_self),
            ] {
                if let (Some(pb), true) = (plan.block_of[smp as usize], c != 0.0) {
                    let r = pb * b * a..(pb + 1) * b * a;
                    let t = &target[self.r0 * a..(self.r0 + b) * a];
                    sparsedice::imitation_upstream(
                        &self.pi.a[r.clone()],
                        t,
                        c,
                        bt,
                        &mut self.pi.da[r],
                    );
                }
            }
            self.pi.backward(nets.pi, &mut self.g_pi);
        }
        self.prof.lap(Phase::ActorBwd, &mut clock);
        let orth = crate::optim::orth_reg_part(
            &nets.pi.net,
            &mut self.g_pi,
            T::lit(co.pi_orth),
            &mut self.orth_scratch,
            orth_part.0,
            orth_part.1,
        );

        self.prof.lap(Phase::OrthReg, &mut clock);
        // 3. ν: GP rows' second-order pass, then one GEMM per kernel over all rows
        let gp0 = nb.gp * b;
        for i in 0..gp0 {
            self.uf[i] = self.up_nu[i] * self.c[i];
        }
        let use_ss = co.nu_ss != 0.0 && plan.state_slope != 0.0;
        let use_gp = co.nu_gp != 0.0 || use_ss;
        if use_gp {
            for i in 0..2 * b {
                let row = gp0 + i;
                let gq = &mut self.gq[i * d..(i + 1) * d];
                let q = &self.gq_unit[i * d..(i + 1) * d];
                let mut dc = if co.nu_gp != 0.0 {
                    valuedice::gp_row_backward(
                        q,
                        self.c[row],
                        self.gp_norm[i],
                        plan.gp_eps,
                        co.nu_gp,
                        2 * bt,
                        gq,
                    )
                } else {
                    gq.fill(zero);
                    zero
                };
                if use_ss {
                    // ss·mean ‖c q[:S]‖²: Γ = ss (2/N) c q on the state columns.
                    let c = self.c[row];
                    let k = T::lit(co.nu_ss * 2.0 / (2 * bt) as f64);
                    for (o, &x) in gq[..plan.obs].iter_mut().zip(&q[..plan.obs]) {
                        let gamma = k * c * x;
                        *o += c * gamma;
                        dc += gamma * x;
                    }
                }
                // σ(f)'s slope depends on f through σ′; the logit's does not.
                self.uf[row] = if plan.sigmoid && !plan.gp_logit {
                    let sg = self.v[row];
                    dc * sg * (T::lit(1.0) - sg) * (T::lit(1.0) - T::lit(2.0) * sg)
                } else {
                    zero
                };
            }
            gemm(
                &mut self.da_gp,
                linalg::n(&self.gq, 2 * b, d),
                linalg::n(nets.nu.w(0), d, h),
                false,
            );
            relu_mask(&mut self.da_gp, &self.h1[gp0 * h..(gp0 + 2 * b) * h]);
            gemm(
                &mut self.dd2,
                linalg::n(&self.da_gp, 2 * b, h),
                linalg::n(nets.nu.w(1), h, h),
                false,
            );
        } else {
            self.uf[gp0..n].fill(zero);
        }
        self.prof.lap(Phase::Gp2ndOrder, &mut clock);
        {
            let o = self.g_nu.offsets();
            let (gw, rest) = self.g_nu.data.split_at_mut(o[4]);
            let gw2 = &mut rest[..h];
            let gb0 = &mut gw[o[1]..o[2]];
            for row in 0..n {
                let u = self.uf[row];
                let (h1r, h2r) = (
                    &self.h1[row * h..(row + 1) * h],
                    &self.h2[row * h..(row + 1) * h],
                );
                let l1 = &mut self.l1[row * h..(row + 1) * h];
                let l0 = &mut self.l0[row * d..(row + 1) * d];
                let xr = &self.x[row * d..(row + 1) * d];
                if row >= gp0 && use_gp {
                    let i = row - gp0;
                    for ((o, &x), &y) in l1.iter_mut().zip(h1r).zip(&self.da_gp[i * h..(i + 1) * h])
                    {
                        *o = u * x + y;
                    }
                    for ((o, &x), &y) in l0.iter_mut().zip(xr).zip(&self.gq[i * d..(i + 1) * d]) {
                        *o = u * x + y;
                    }
                    for ((o, &hh), &y) in gw2.iter_mut().zip(h2r).zip(&self.dd2[i * h..(i + 1) * h])
                    {
                        *o += if hh > zero { y } else { zero };
                    }
                } else {
                    for (o, &x) in l1.iter_mut().zip(h1r) {
                        *o = u * x;
                    }
                    for (o, &x) in l0.iter_mut().zip(xr) {
                        *o = u * x;
                    }
                }
                if u != zero {
                    for (o, &x) in gw2.iter_mut().zip(h2r) {
                        *o += u * x;
                    }
                    for (o, &x) in gb0.iter_mut().zip(&self.d1[row * h..(row + 1) * h]) {
                        *o += u * x;
                    }
                }
            }
            if plan.nu_out_bias {
                // ∂f/∂b2 = 1 for every row.
                let s = self.uf[..n].iter().fold(zero, |s, &u| s + u);
                rest[o[5] - o[4]] += s;
            }
            let gb1 = &mut gw[o[3]..o[4]];
            for row in 0..n {
                let u = self.uf[row];
                if u != zero {
                    for (o, &x) in gb1.iter_mut().zip(&self.d2[row * h..(row + 1) * h]) {
                        *o += u * x;
                    }
                }
            }
        }
        gemm(
            self.g_nu.w_mut(1),
            linalg::t(&self.l1, n, h),
            linalg::n(&self.d2, n, h),
            true,
        );
        gemm(
            self.g_nu.w_mut(0),
            linalg::t(&self.l0, n, d),
            linalg::n(&self.d1, n, h),
            true,
        );
        self.prof.lap(Phase::NuParamGrads, &mut clock);
        orth
    }
}
