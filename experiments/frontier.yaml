# Beyond the paper: the fewest examples at which the recommended method (DAC + LN critics,
# configs/<env>.yaml), the short-run method (SparseDice + state slope) and DAC still reach 80% of
# the expert (Hopper, 10 trajectories, Periodic(t) for t = 20 … 500: 500 down to 20 examples).
experiment: frontier
title: "Frontier: the recommended method and SparseDice + state slope from 500 down to 20 examples (Hopper)"
claim: "(Not the paper's.) The recommended method reaches 80% of the expert down to some example count; which one?"
config: configs/{env}-{method}.yaml
expert_return: {Hopper: 3722.0, HalfCheetah: 4145.3, Walker2d: 5385.9, Ant: 4797.6}
# The recommended arm's t20 and t100 runs are fig3's (same resolved configs): with --results
# they are copied from results/fig3, not trained again.
reuse: [fig3]
set: {num_trajectories: 10}
axes:
  env: [hopper]
  method:
    recommended: {config: "configs/{env}.yaml"}
    sparsedice: {}
    dac: {}
  t:
    t20: {sampler: {kind: periodic, t: 20, offset: random}}
    t50: {sampler: {kind: periodic, t: 50, offset: random}}
    t100: {sampler: {kind: periodic, t: 100, offset: random}}
    t200: {sampler: {kind: periodic, t: 200, offset: random}}
    t500: {sampler: {kind: periodic, t: 500, offset: random}}
labels:
  recommended: DAC + LN critics (recommended)
  sparsedice: SparseDice + state slope
  dac: DAC
  t20: Periodic(20), 500 examples
  t50: Periodic(50), 200
  t100: Periodic(100), 100
  t200: Periodic(200), 50
  t500: Periodic(500), 20
figure: {x: env_step, cols: method, series: t}
scales:
  # The short-run method at hidden 64 and 8k env steps; the recommended method at hidden 256
  # to 30k env steps at 1 update per env step, actor lr 5e-5, as in fig3's reduced scale (its
  # t20 and t100 runs are fig3's, by `reuse`; the configs' 5 updates per env step are in results/sparse,
  # dacln-h-p*); the reference DAC only at the paper scale (fig3 measures it at t20 and t100).
  reduced:
    seeds: [0, 1, 2]
    set: {max_env_steps: 8000, eval_interval: 500}
    axes:
      method:
        recommended: {max_env_steps: 30000, eval_interval: 1000, updates_per_step: 1, learner.pi_lr: 5e-5}
        sparsedice: {learner.hidden: 64}
  paper:
    seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
