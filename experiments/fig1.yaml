# Fig. 1 of the paper: ValueDICE from dense demonstrations against the same 10 trajectories
# subsampled (Uniform, Periodic, Snippets) at comparable example counts.
experiment: fig1
title: "Fig. 1: ValueDICE, dense vs subsampled demonstrations (10 trajectories)"
claim: "Subsampling the demonstrations hurts ValueDICE; even Periodic(2) already does."
config: configs/{env}-valuedice.yaml
expert_return: {Hopper: 3722.0, HalfCheetah: 4145.3, Walker2d: 5385.9, Ant: 4797.6}
set: {num_trajectories: 10}
axes:
  env: [hopper, halfcheetah, walker2d, ant]
  sampler:
    dense: {sampler: {kind: dense}}                                # 10 000 examples
    p2: {sampler: {kind: periodic, t: 2, offset: random}}          # 5 000
    uniform05: {sampler: {kind: uniform, p: 0.05}}                 # ≈ 500
    p20: {sampler: {kind: periodic, t: 20, offset: random}}        # 500
    snippets10: {sampler: {kind: snippets, len: 10, p: 0.05}}      # ≈ 500, in runs of 10
    p100: {sampler: {kind: periodic, t: 100, offset: random}}      # 100
labels:
  dense: dense (10k)
  p2: Periodic(2) (5k)
  uniform05: Uniform(0.05) (≈500)
  p20: Periodic(20) (500)
  snippets10: Snippets(10; 0.05) (≈500)
  p100: Periodic(100) (100)
  hopper: Hopper
  halfcheetah: HalfCheetah
figure: {x: env_step, cols: env, series: sampler}
scales:
  reduced:
    seeds: [0, 1, 2]
    set: {learner.hidden: 64, max_env_steps: 8000, eval_interval: 500}
    axes: {env: [hopper, halfcheetah]}
  paper:
    seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
