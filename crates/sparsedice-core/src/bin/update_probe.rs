//! `update-probe CASE.npz OUT.npz [--share] [--threads N] [--f64]`: runs one update on a
//! reference case (every random draw from the case) and writes our values under the
//! reference's key names, for `ref_update.py compare OUT.npz REF.npz --rtol 1e-3 --atol 1e-5`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use sparsedice_core::case::{Case, run_case};
use sparsedice_core::npz;

#[derive(Parser)]
#[command(about = "Write our update's terms, gradients and intermediates for a reference case")]
struct Args {
    case: PathBuf,
    out: PathBuf,
    /// Reuse actor samples like the learner does (only exact on `--share-eps` cases).
    #[arg(long)]
    share: bool,
    /// Split the batch over this many shards.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Run the f64 instantiation instead of the f32 one the learner uses.
    #[arg(long)]
    f64: bool,
}

fn main() -> ExitCode {
    let a = Args::parse();
    let run = || -> Result<usize, sparsedice_core::CoreError> {
        let case = Case::load(&a.case)?;
        let out = if a.f64 {
            run_case::<f64>(&case, a.share, a.threads.max(1))
        } else {
            run_case::<f32>(&case, a.share, a.threads.max(1))
        };
        npz::write(&a.out, &out)?;
        Ok(out.len())
    };
    match run() {
        Ok(n) => {
            println!("wrote {n} keys to {}", a.out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
