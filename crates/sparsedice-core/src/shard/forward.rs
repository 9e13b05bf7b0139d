//! Phase 1 of a shard: actor samples, the stacked ν and ν_t forward passes, ν's unit backward
//! (see the parent module for the algebra).

use super::{Inputs, Nets, Shard, rows_of};
use crate::linalg::{self, gemm};
use crate::nn::relu_mask;
use crate::plan::{Plan, Sample};
use crate::prof::{Clock, Phase};
use crate::real::{Real, sigmoid};
use crate::valuedice;

impl<T: Real> Shard<T> {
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
}
