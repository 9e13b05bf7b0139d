//! faer f32 GEMM rate on the update's shapes (row-major operands), wall and per CPU-second.
use sparsedice_core::linalg::{self, gemm};
use std::time::Instant;

fn cpu() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid out-pointer; the clock exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + 1e-9 * ts.tv_nsec as f64
}

fn main() {
    let shapes = [
        (256usize, 256usize, 256usize, false, false),
        (1792, 256, 256, false, false),
        (1792, 256, 256, false, true),
        (256, 1792, 256, true, false),
        (768, 256, 256, false, false),
        (896, 256, 256, false, false),
        (15, 1792, 256, true, false),
        (1792, 15, 256, false, false),
        (512, 256, 15, false, true),
        (256, 768, 256, true, false),
        (768, 256, 256, false, true),
    ];
    for (m, k, n, ta, tb) in shapes {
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
        let (t, c0) = (Instant::now(), cpu());
        for _ in 0..reps {
            gemm(&mut c, opa, opb, false);
        }
        let s = t.elapsed().as_secs_f64() / reps as f64;
        let cs = (cpu() - c0) / reps as f64;
        let f = 2.0 * (m * n * k) as f64;
        println!(
            "{m}x{k}x{n} ta={ta} tb={tb}: {:.1} GFLOP/s wall, {:.1} per cpu-second",
            f / s / 1e9,
            f / cs / 1e9
        );
    }
}
