//! Phase 2 of a shard: per-row upstreams from the global scalars, the actor's backward, the
//! gradient penalty's second-order pass, and ν's parameter gradients (partial sums over this
//! shard's rows; see the parent module for the algebra).

use super::{Globals, Inputs, Nets, Shard};
use crate::linalg::{self, gemm};
use crate::nn::relu_mask;
use crate::plan::{Coefs, Plan, Sample, Term};
use crate::prof::{Clock, Phase};
use crate::real::Real;
use crate::{sparsedice, valuedice};

impl<T: Real> Shard<T> {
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
        let zero = T::lit(0.0);
        let mut clock = Clock::start();
        self.g_nu.data.fill(zero);
        self.g_pi.data.fill(zero);
        self.up_nu.fill(zero);
        self.up_pi.fill(zero);
        self.upstreams(plan, inp, gl, co);
        self.prof.lap(Phase::Upstreams, &mut clock);
        if co.any_pi() {
            self.actor_backward(plan, nets, inp, co, gl.b_total);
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
        let use_gp = self.gp_second_order(plan, nets, co, gl.b_total);
        self.prof.lap(Phase::Gp2ndOrder, &mut clock);
        self.nu_param_grads(plan, use_gp);
        self.prof.lap(Phase::NuParamGrads, &mut clock);
        orth
    }

    /// Step 1, per-row upstreams ∂loss/∂ν_i of both losses (`up_nu`, `up_pi`): the DICE terms, then
    /// SparseDice's hinge and square terms.
    fn upstreams(&mut self, plan: &Plan, inp: &Inputs<'_, T>, gl: &Globals<T>, co: &Coefs) {
        let b = self.b;
        let nb = plan.nu;
        let bt = gl.b_total;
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

    }

    /// Step 2, π: the action upstreams through ν (∂f/∂a scaled by the row's upstream and c), the
    /// imitation terms, then the actor's backward into `g_pi`.
    fn actor_backward(
        &mut self,
        plan: &Plan,
        nets: &Nets<'_, T>,
        inp: &Inputs<'_, T>,
        co: &Coefs,
        bt: usize,
    ) {
        let (a, b) = (plan.act, self.b);
        let nb = plan.nu;
        let zero = T::lit(0.0);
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

    /// Step 3, ν's upstream into f (`uf = up · c`) on the ordinary rows, and on the GP rows the
    /// penalty's second-order pass (Γ, `gq`, `da_gp`, `dd2`, and the path through σ′ into
    /// `uf`). Returns whether the GP rows carry gradient.
    fn gp_second_order(&mut self, plan: &Plan, nets: &Nets<'_, T>, co: &Coefs, bt: usize) -> bool {
        let (h, d, b) = (plan.hidden, plan.d(), self.b);
        let nb = plan.nu;
        let n = nb.count * b;
        let zero = T::lit(0.0);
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
        use_gp
    }

    /// Step 4, ν's parameter gradients: one GEMM per kernel over all rows (`∂W1 = L1ᵀ δ2`,
    /// `∂W0 = L0ᵀ δ1`), the biases and the output kernel row by row.
    fn nu_param_grads(&mut self, plan: &Plan, use_gp: bool) {
        let (h, d, b) = (plan.hidden, plan.d(), self.b);
        let nb = plan.nu;
        let n = nb.count * b;
        let gp0 = nb.gp * b;
        let zero = T::lit(0.0);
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
    }
}
