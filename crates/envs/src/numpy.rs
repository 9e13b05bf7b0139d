//! NumPy's float64 summation, reproduced so that rewards match Gymnasium to the last bit.

/// `np.sum(a)` for a contiguous float64 array: NumPy's pairwise summation (`pairwise_sum_DOUBLE`),
/// started from the additive identity 0. Below 8 values this is a plain left-to-right sum; up to
/// 128 it runs 8 interleaved partial sums; above, it splits in two (at a multiple of 8).
pub fn sum(a: &[f64]) -> f64 {
    0.0 + pairwise(a)
}

fn pairwise(a: &[f64]) -> f64 {
    let n = a.len();
    if n < 8 {
        let mut res = 0.0;
        for &x in a {
            res += x;
        }
        res
    } else if n <= 128 {
        let mut r = [0.0; 8];
        r.copy_from_slice(&a[..8]);
        let whole = n - n % 8;
        let mut i = 8;
        while i < whole {
            for j in 0..8 {
                r[j] += a[i + j];
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for &x in &a[whole..] {
            res += x;
        }
        res
    } else {
        let mut n2 = n / 2;
        n2 -= n2 % 8;
        pairwise(&a[..n2]) + pairwise(&a[n2..])
    }
}

/// `np.sum(np.square(a))` without allocating: squares into `scratch` first (same rounding).
pub fn sum_of_squares(a: &[f64], scratch: &mut Vec<f64>) -> f64 {
    scratch.clear();
    scratch.extend(a.iter().map(|x| x * x));
    sum(scratch)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_sums_are_left_to_right() {
        let a = [1e16, 1.0, -1e16];
        assert_eq!(sum(&a), (1e16 + 1.0) - 1e16);
    }

    #[test]
    fn blocks_of_eight_are_interleaved() {
        // 9 values: the tree over the first 8, then the 9th added; left to right loses every 1.0.
        let a = [1e16, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, -1e16];
        let expected: f64 = (((1e16 + 1.0) + (1.0 + 1.0)) + ((1.0 + 1.0) + (1.0 + 1.0))) + -1e16;
        assert_eq!(sum(&a), expected);
        assert_ne!(sum(&a), a.iter().fold(0.0, |s, x| s + x));
    }
}
