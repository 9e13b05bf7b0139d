//! `replay IN.json OUT.json`: replays a `gymref-trajectory/1` file (env_id, env_kwargs, the reset
//! state and the actions) in our envs and writes our trajectory in the same schema, for
//! `../shared/gymref/parity.py OUT.json --fail-above 0`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use envs::gymref::{Trajectory, replay};

#[derive(Parser)]
#[command(about = "Replay a gymref-trajectory/1 file in the Rust envs")]
struct Args {
    /// Input trajectory (e.g. ../shared/gymref/golden/Hopper-expert.json).
    input: PathBuf,
    /// Where to write our trajectory.
    output: PathBuf,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let run = || -> Result<usize, envs::gymref::TrajectoryError> {
        let t = Trajectory::read(&args.input)?;
        let ours = replay(&t, &args.input.display().to_string())?;
        ours.write(&args.output)?;
        Ok(ours.steps.len())
    };
    match run() {
        Ok(n) => {
            println!(
                "replayed {n} steps of {} -> {}",
                args.input.display(),
                args.output.display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("replay: {e}");
            ExitCode::FAILURE
        }
    }
}
