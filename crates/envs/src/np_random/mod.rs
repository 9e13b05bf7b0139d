//! NumPy's `np.random.default_rng(seed)` stream, reproduced so that `reset(seed)` draws the same
//! noise as Gymnasium (`np.random.Generator(PCG64(SeedSequence(seed)))`):
//!
//! * [`SeedSequence`]-style seeding: the seed's 32-bit words are hashed into a 4-word pool,
//!   which is expanded into 4 u64 words: PCG64's 128-bit state (words 0, 1) and stream (2, 3);
//! * PCG64 is PCG-XSL-RR 128/64, i.e. `rand_pcg::Pcg64` (same LCG and seeding step);
//! * `random()` = `(next_u64 >> 11) · 2⁻⁵³`; `uniform(lo, hi)` = `lo + (hi − lo)·random()`;
//! * `standard_normal()` = NumPy's 256-layer ziggurat with NumPy's own tables.

mod ziggurat;

use rand::Rng;
use rand_pcg::Pcg64;

const INIT_A: u32 = 0x43b0_d7e5;
const MULT_A: u32 = 0x931e_8875;
const INIT_B: u32 = 0x8b51_f9dd;
const MULT_B: u32 = 0x58f3_8ded;
const MIX_MULT_L: u32 = 0xca01_f9dd;
const MIX_MULT_R: u32 = 0x4973_f715;
const XSHIFT: u32 = 16;
const POOL_SIZE: usize = 4;

fn hashmix(value: u32, hash_const: &mut u32) -> u32 {
    let mut v = value ^ *hash_const;
    *hash_const = hash_const.wrapping_mul(MULT_A);
    v = v.wrapping_mul(*hash_const);
    v ^ (v >> XSHIFT)
}

fn mix(x: u32, y: u32) -> u32 {
    let r = MIX_MULT_L
        .wrapping_mul(x)
        .wrapping_sub(MIX_MULT_R.wrapping_mul(y));
    r ^ (r >> XSHIFT)
}

/// NumPy's `SeedSequence(seed)` (no spawn key), enough to generate PCG64's initial state.
pub struct SeedSequence {
    pool: [u32; POOL_SIZE],
}

impl SeedSequence {
    pub fn new(seed: u64) -> SeedSequence {
        // The seed as little-endian 32-bit words, without leading zero words (0 -> [0]).
        let entropy: Vec<u32> = if seed >> 32 == 0 {
            vec![seed as u32]
        } else {
            vec![seed as u32, (seed >> 32) as u32]
        };
        let mut pool = [0u32; POOL_SIZE];
        let mut hc = INIT_A;
        for (i, p) in pool.iter_mut().enumerate() {
            *p = hashmix(entropy.get(i).copied().unwrap_or(0), &mut hc);
        }
        for src in 0..POOL_SIZE {
            for dst in 0..POOL_SIZE {
                if src != dst {
                    let h = hashmix(pool[src], &mut hc);
                    pool[dst] = mix(pool[dst], h);
                }
            }
        }
        for &e in entropy.iter().skip(POOL_SIZE) {
            for p in pool.iter_mut() {
                *p = mix(*p, hashmix(e, &mut hc));
            }
        }
        SeedSequence { pool }
    }

    /// `generate_state(n, np.uint64)`.
    pub fn generate_state_u64(&self, n: usize) -> Vec<u64> {
        let mut hc = INIT_B;
        let words: Vec<u32> = (0..2 * n)
            .map(|i| {
                let mut v = self.pool[i % POOL_SIZE] ^ hc;
                hc = hc.wrapping_mul(MULT_B);
                v = v.wrapping_mul(hc);
                v ^ (v >> XSHIFT)
            })
            .collect();
        words
            .chunks_exact(2)
            .map(|w| u64::from(w[0]) | (u64::from(w[1]) << 32))
            .collect()
    }
}

/// The bit generator of `np.random.default_rng(seed)`.
pub fn pcg64(seed: u64) -> Pcg64 {
    let s = SeedSequence::new(seed).generate_state_u64(4);
    let state = (u128::from(s[0]) << 64) | u128::from(s[1]);
    let stream = (u128::from(s[2]) << 64) | u128::from(s[3]);
    // NumPy: inc = stream·2 + 1; state = ((0·M + inc) + initstate)·M + inc, which is what
    // `Lcg128Xsl64::new` does.
    Pcg64::new(state, stream)
}

/// `Generator.random()`: a double in [0, 1) from the top 53 bits.
pub fn random(rng: &mut Pcg64) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
}

// NumPy's literals, verbatim (they round to the same doubles).
#[allow(clippy::excessive_precision)]
const ZIGGURAT_NOR_R: f64 = 3.654_152_885_361_008_796_351_947_251_8;
#[allow(clippy::excessive_precision)]
const ZIGGURAT_NOR_INV_R: f64 = 0.273_661_237_329_758_272_033_382_475_96;

/// `Generator.standard_normal()`: NumPy's ziggurat (`random_standard_normal`).
pub fn standard_normal(rng: &mut Pcg64) -> f64 {
    loop {
        let r = rng.next_u64();
        let idx = (r & 0xff) as usize;
        let r = r >> 8;
        let negative = r & 1 == 1;
        let rabs = (r >> 1) & 0x000f_ffff_ffff_ffff;
        let mut x = rabs as f64 * f64::from_bits(ziggurat::WI[idx]);
        if negative {
            x = -x;
        }
        if rabs < ziggurat::KI[idx] {
            return x; // ~99.3% of draws
        }
        if idx == 0 {
            // The tail beyond R, with 1 − U to avoid log(0).
            loop {
                let xx = -ZIGGURAT_NOR_INV_R * (-random(rng)).ln_1p();
                let yy = -(-random(rng)).ln_1p();
                if yy + yy > xx * xx {
                    return if (rabs >> 8) & 1 == 1 {
                        -(ZIGGURAT_NOR_R + xx)
                    } else {
                        ZIGGURAT_NOR_R + xx
                    };
                }
            }
        }
        let (f_hi, f_lo) = (
            f64::from_bits(ziggurat::FI[idx - 1]),
            f64::from_bits(ziggurat::FI[idx]),
        );
        if (f_hi - f_lo) * random(rng) + f_lo < (-0.5 * x * x).exp() {
            return x;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_are_numpys() {
        // Spot values of NumPy's ziggurat_constants.h.
        assert_eq!(ziggurat::KI[0], 0x000E_F33D_8025_EF6A);
        assert_eq!(f64::from_bits(ziggurat::FI[0]), 1.0);
        assert!(
            ziggurat::FI
                .windows(2)
                .all(|w| f64::from_bits(w[1]) < f64::from_bits(w[0]))
        );
    }
}
