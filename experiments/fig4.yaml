# Fig. 4 of the paper: diversity at a fixed budget: the same expected number of examples
# (500) drawn from K = 10, 30, 50 or 100 source trajectories.
experiment: fig4
title: "Fig. 4: diversity at a fixed budget of 500 examples"
claim: "At a fixed number of examples, drawing them from more source trajectories helps."
config: configs/{env}-{method}.yaml
expert_return: {Hopper: 3722.0, HalfCheetah: 4145.3, Walker2d: 5385.9, Ant: 4797.6}
set: {sampler: {kind: diversity, budget: 500}}
axes:
  env: [hopper, halfcheetah, walker2d, ant]
  method: [sparsedice-paper, valuedice]
  k:
    k10: {num_trajectories: 10}
    k30: {num_trajectories: 30}
    k50: {num_trajectories: 50}
    k100: {num_trajectories: 100}
labels:
  sparsedice-paper: SparseDice (paper)
  valuedice: ValueDICE
  k10: K = 10
  k30: K = 30
  k50: K = 50
  k100: K = 100
  hopper: Hopper
figure: {x: env_step, cols: method, series: k}
scales:
  reduced:
    seeds: [0, 1, 2]
    set: {learner.hidden: 64, max_env_steps: 8000, eval_interval: 500}
    axes: {env: [hopper]}
  paper:
    seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
    axes: {env: [hopper]}
