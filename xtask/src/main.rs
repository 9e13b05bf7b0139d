//! `cargo xtask <task>`: project chores.
//!
//! - `fetch-demos [--env NAME]... [--mirror DIR|URL] [--dest DIR] [--force]`: fetch, validate and
//!   record the ValueDICE expert files (see `xtask::fetch`).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use xtask::fetch::{self, FetchOptions, Outcome, Source};

#[derive(Parser)]
#[command(name = "cargo xtask", about = "sparsedice project tasks")]
struct Cli {
    #[command(subcommand)]
    task: Task,
}

#[derive(Subcommand)]
enum Task {
    /// Download the ValueDICE expert demonstrations (Ant, HalfCheetah, Hopper, Walker2d),
    /// validate them and record their sha256 in DEST/manifest.json.
    FetchDemos {
        /// Fetch only this env (repeatable): Ant, HalfCheetah, Hopper, Walker2d.
        #[arg(long = "env", value_name = "NAME")]
        envs: Vec<String>,
        /// A directory or http(s) base URL holding <Env>-v2.npz (e.g. ../shared/experts/datasets).
        #[arg(long, value_name = "DIR|URL", default_value = fetch::DEFAULT_BASE_URL)]
        mirror: String,
        /// Where the files and manifest.json go.
        #[arg(long, value_name = "DIR", default_value = "data/demos")]
        dest: PathBuf,
        /// Fetch again even if a verified copy is present.
        #[arg(long)]
        force: bool,
    },
}

fn main() -> ExitCode {
    match Cli::parse().task {
        Task::FetchDemos {
            envs,
            mirror,
            dest,
            force,
        } => {
            let mut opts = FetchOptions::new(Source::parse(&mirror), &dest);
            if !envs.is_empty() {
                opts.envs = envs;
            }
            opts.force = force;
            opts.progress = true;
            match fetch::fetch(&opts) {
                Ok(done) => {
                    for (file, outcome) in done {
                        let (what, e) = match &outcome {
                            Outcome::Present(e) => ("present ", e),
                            Outcome::Fetched(e) => ("fetched ", e),
                        };
                        println!(
                            "{what} {} ({} trajectories, {} examples, sha256 {})",
                            dest.join(&file).display(),
                            e.trajectories,
                            e.examples,
                            e.sha256
                        );
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::FAILURE
                }
            }
        }
    }
}
