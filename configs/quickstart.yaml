# Quick start: SparseDice on Hopper from 10 expert trajectories thinned to every 20th step
# (about 500 examples), 1e4 env steps (45k updates) with 64-unit networks (the reference uses
# 256: `--set learner.hidden=256`, about 10x slower per update). Measured here: 3.3 min wall
# (shared 2-core machine); with the default regularizer weights and pi_lr 3e-4 it peaked at
# 1349 (update 20k) and ended at 638 (expert: 3722): a few-minute run that shows the pipeline
# and the start of learning; the full budgets are in <env>-sparsedice.yaml.
#   cargo xtask fetch-demos --env Hopper
#   cargo run -p trainer -- configs/quickstart.yaml
# Writes runs/quickstart-s0/ (metrics.csv, policy.json, ...); rerunning resumes or, once
# complete, does nothing.
env: Hopper
algo: sparsedice
seed: 0
num_trajectories: 10
sampler: {kind: periodic, t: 20}
max_env_steps: 1e4
updates_per_step: 5
random_steps: 2000
start_training: 1000
eval_interval: 1000
eval_episodes: 10
checkpoint_interval: 5000
learner:
  hidden: 64
  pi_lr: 3e-4
