use sparsedice_core::linalg::{self, gemm};
use std::time::Instant;
fn main() {
    for &(m, k, n, ta, tb) in &[
        (256usize, 256usize, 256usize, false, false),
        (1792, 256, 256, false, false),
        (1792, 256, 256, false, true),
        (256, 1792, 256, true, false),
        (768, 256, 256, false, false),
    ] {
        let a = vec![0.5f32; m * k];
        let b = vec![0.25f32; k * n];
        let mut c = vec![0f32; m * n];
        let opa = if ta {
            linalg::t(&a, k, m)
        } else {
            linalg::n(&a, m, k)
        };
        let opb = if tb {
            linalg::t(&b, n, k)
        } else {
            linalg::n(&b, k, n)
        };
        for _ in 0..3 {
            gemm(&mut c, opa, opb, false);
        }
        let reps = 30;
        let t = Instant::now();
        for _ in 0..reps {
            gemm(&mut c, opa, opb, false);
        }
        let s = t.elapsed().as_secs_f64() / reps as f64;
        println!(
            "{m}x{k}x{n} ta={ta} tb={tb}: {:.1} GFLOP/s",
            2.0 * (m * n * k) as f64 / s / 1e9
        );
    }
}
