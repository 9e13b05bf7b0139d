//! Batch normalisation of ν (the paper's Fig. 2 variants), with the batch statistics held
//! constant within an update (stop-gradient on mean and variance).
//!
//! Statistics: per feature, over the update's real transitions `[s*, a*]` and `[s, a]`
//! (2B rows), biased variance, `σ = √(var + 1e-3)` (Keras' epsilon). With constant `μ, σ`,
//! BN is the per-feature affine map `z ↦ k ⊙ z + c`, `k = γ/σ`, `c = β − γ μ/σ`, so it folds
//! into the neighbouring dense layer and the whole update (gradient penalty included) runs
//! unchanged on the *folded* network:
//!
//! * `Hidden` (BN after both hidden dense layers, before ReLU):
//!   `W0′ = W0 diag(k1)`, `b0′ = k1 ⊙ b0 + c1`, `W1′ = W1 diag(k2)`, `b1′ = k2 ⊙ b1 + c2`;
//! * `Output` (BN on the last hidden activations, before the output layer):
//!   `w2′ = k ⊙ w2`, output bias `b2′ = c · w2`.
//!
//! Gradients are unfolded by the chain rule: `∂W = ∂W′ diag(k)`, `∂k = Σ_rows W ⊙ ∂W′ (+ b ⊙ ∂b′)`,
//! `∂c = ∂b′`, then `∂γ = ∂k/σ − ∂c μ/σ`, `∂β = ∂c`.
//! BN parameters: `[γ1, β1, γ2, β2]` (Hidden) or `[γ, β]` (Output), each `[H]`.

use crate::config::BatchNorm;
use crate::linalg::{self, gemm};
use crate::nn::{Mlp, bias_relu};
use crate::real::Real;

pub const BN_EPS: f64 = 1e-3;

pub fn n_layers(mode: BatchNorm) -> usize {
    match mode {
        BatchNorm::None => 0,
        BatchNorm::Hidden => 2,
        BatchNorm::Output => 1,
    }
}

/// Initial BN parameters (γ = 1, β = 0).
pub fn init_params(mode: BatchNorm, h: usize) -> Vec<f32> {
    let mut v = Vec::new();
    for _ in 0..n_layers(mode) {
        v.extend(std::iter::repeat_n(1.0, h));
        v.extend(std::iter::repeat_n(0.0, h));
    }
    v
}

/// Per BN layer: mean and σ of each feature, and the folded affine map `k`, `c`; all buffers
/// are reused across updates (no allocation after the first).
#[derive(Clone, Debug, Default)]
pub struct Stats<T> {
    pub mean: [Vec<T>; 2],
    pub std: [Vec<T>; 2],
    k: [Vec<T>; 2],
    c: [Vec<T>; 2],
    z1: Vec<T>,
    z2: Vec<T>,
    acc: Vec<f64>,
}

impl<T: Real> Stats<T> {
    /// Moments of the `[n, h]` matrix in `z1` (`from_z1`) or `z2`, into BN layer `l`.
    fn moments(&mut self, l: usize, from_z1: bool, n: usize, h: usize) {
        self.acc.clear();
        self.acc.resize(2 * h, 0.0);
        let z = if from_z1 { &self.z1 } else { &self.z2 };
        let (sum, sq) = self.acc.split_at_mut(h);
        for row in z[..n * h].chunks_exact(h) {
            for j in 0..h {
                let x = row[j].as_f64();
                sum[j] += x;
                sq[j] += x * x;
            }
        }
        self.mean[l].resize(h, T::lit(0.0));
        self.std[l].resize(h, T::lit(0.0));
        for j in 0..h {
            let mu = sum[j] / n as f64;
            self.mean[l][j] = T::lit(mu);
            self.std[l][j] = T::lit(((sq[j] / n as f64 - mu * mu).max(0.0) + BN_EPS).sqrt());
        }
    }

    /// `k = γ/σ`, `c = β − γμ/σ` of BN layer `l` from the BN parameters.
    fn affine(&mut self, bn: &[T], l: usize, h: usize) {
        let (g, b) = (
            &bn[2 * l * h..(2 * l + 1) * h],
            &bn[(2 * l + 1) * h..(2 * l + 2) * h],
        );
        self.k[l].resize(h, T::lit(0.0));
        self.c[l].resize(h, T::lit(0.0));
        for j in 0..h {
            let k = g[j] / self.std[l][j];
            self.k[l][j] = k;
            self.c[l][j] = b[j] - k * self.mean[l][j];
        }
    }
}

fn add_bias<T: Real>(z: &mut [T], b: &[T]) {
    for row in z.chunks_exact_mut(b.len()) {
        for (v, &bb) in row.iter_mut().zip(b) {
            *v += bb;
        }
    }
}

/// Statistics of `net` (with BN parameters `bn`) on the `n` rows of `x`.
pub fn stats<T: Real>(
    net: &Mlp<T>,
    bn: &[T],
    mode: BatchNorm,
    x: &[T],
    n: usize,
    st: &mut Stats<T>,
) {
    let [d0, h, _, _] = net.dims;
    st.z1.resize(n * h, T::lit(0.0));
    st.z2.resize(n * h, T::lit(0.0));
    gemm(
        &mut st.z1,
        linalg::n(x, n, d0),
        linalg::n(net.w(0), d0, h),
        false,
    );
    if mode == BatchNorm::Hidden {
        add_bias(&mut st.z1, net.b(0));
        st.moments(0, true, n, h);
        st.affine(bn, 0, h);
        let (k, c) = (&st.k[0], &st.c[0]);
        for row in st.z1.chunks_exact_mut(h) {
            for j in 0..h {
                row[j] *= k[j];
            }
        }
        bias_relu(&mut st.z1, c);
    } else {
        bias_relu(&mut st.z1, net.b(0));
    }
    gemm(
        &mut st.z2,
        linalg::n(&st.z1, n, h),
        linalg::n(net.w(1), h, h),
        false,
    );
    if mode == BatchNorm::Hidden {
        add_bias(&mut st.z2, net.b(1));
        st.moments(1, false, n, h);
    } else {
        bias_relu(&mut st.z2, net.b(1)); // Output mode normalises h2 = relu(z2)
        st.moments(0, false, n, h);
    }
}

/// The folded network (`out` must have `out_bias = (mode == Output)`).
pub fn fold<T: Real>(net: &Mlp<T>, bn: &[T], mode: BatchNorm, st: &mut Stats<T>, out: &mut Mlp<T>) {
    let [d0, h, _, _] = net.dims;
    for i in 0..5 {
        out.tensor_mut(i).copy_from_slice(net.tensor(i));
    }
    match mode {
        BatchNorm::None => {}
        BatchNorm::Hidden => {
            for (l, rows) in [(0usize, d0), (1, h)] {
                st.affine(bn, l, h);
                let (k, c) = (&st.k[l], &st.c[l]);
                let w = out.w_mut(l);
                for r in 0..rows {
                    for j in 0..h {
                        w[r * h + j] *= k[j];
                    }
                }
                let b = out.b_mut(l);
                for j in 0..h {
                    b[j] = k[j] * b[j] + c[j];
                }
            }
        }
        BatchNorm::Output => {
            st.affine(bn, 0, h);
            let (k, c, w2) = (&st.k[0], &st.c[0], net.w(2));
            let o = out.w_mut(2);
            for j in 0..h {
                o[j] = k[j] * w2[j];
            }
            let b2: T = (0..h).fold(T::lit(0.0), |s, j| s + c[j] * w2[j]);
            out.b_mut(2)[0] = b2;
        }
    }
}

/// Chain rule from the folded network's gradient `gf` to the original parameters' gradient
/// `g` and the BN parameters' gradient `gbn` (`st` as left by [`fold`] with the same `bn`).
pub fn unfold<T: Real>(
    net: &Mlp<T>,
    mode: BatchNorm,
    st: &Stats<T>,
    gf: &Mlp<T>,
    g: &mut Mlp<T>,
    gbn: &mut [T],
) {
    let [d0, h, _, _] = net.dims;
    for i in 0..5 {
        g.tensor_mut(i).copy_from_slice(gf.tensor(i));
    }
    gbn.fill(T::lit(0.0));
    // `dk` is accumulated in γ's slot, then turned into ∂γ = ∂k/σ − ∂c μ/σ; ∂β = ∂c.
    let finish = |l: usize, gbn: &mut [T]| {
        for j in 0..h {
            let (sigma, mu) = (st.std[l][j], st.mean[l][j]);
            let (dk, dc) = (gbn[2 * l * h + j], gbn[(2 * l + 1) * h + j]);
            gbn[2 * l * h + j] = dk / sigma - dc * mu / sigma;
        }
    };
    match mode {
        BatchNorm::None => {}
        BatchNorm::Hidden => {
            for (l, rows) in [(0usize, d0), (1, h)] {
                let k = &st.k[l];
                let (w, b) = (net.w(l), net.b(l));
                let (gw, gb) = (gf.w(l), gf.b(l));
                {
                    let (dk, dc) = gbn[2 * l * h..(2 * l + 2) * h].split_at_mut(h);
                    for r in 0..rows {
                        for j in 0..h {
                            dk[j] += w[r * h + j] * gw[r * h + j];
                        }
                    }
                    for j in 0..h {
                        dk[j] += b[j] * gb[j];
                    }
                    dc.copy_from_slice(gb);
                }
                let ow = g.w_mut(l);
                for r in 0..rows {
                    for j in 0..h {
                        ow[r * h + j] = gw[r * h + j] * k[j];
                    }
                }
                let ob = g.b_mut(l);
                for j in 0..h {
                    ob[j] = gb[j] * k[j];
                }
                finish(l, gbn);
            }
        }
        BatchNorm::Output => {
            let (k, c) = (&st.k[0], &st.c[0]);
            let (w2, gw2, gb2) = (net.w(2), gf.w(2), gf.b(2)[0]);
            {
                let (dk, dc) = gbn[..2 * h].split_at_mut(h);
                for j in 0..h {
                    dk[j] = w2[j] * gw2[j];
                    dc[j] = w2[j] * gb2;
                }
            }
            let o = g.w_mut(2);
            for j in 0..h {
                o[j] = k[j] * gw2[j] + c[j] * gb2;
            }
            finish(0, gbn);
        }
    }
}
