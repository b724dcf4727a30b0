# scripts/bench.py: the mbrl-symbolic config every compared model starts from (CartPole, the paper's
# planner), plus what the benchmark measures. Any key given on the command line applies to every model.
defaults:
  - mbrl_symbolic
  - override overrides: pets_cartpole
  - _self_

experiment: bench
device: cpu
algorithm:
  num_particles: 20  # the paper's CartPole planner: CEM population 350, horizon 15, 5 iterations (pets_cartpole)
measure:
  out: /tmp/mbrl_symbolic_bench  # bench.json, the training rounds' and the PETS runs' folders
  parts: [train, plan, throughput]  # of train, plan, throughput, pets and table (the table alone)
  models: [symbolic, mlp, zero]  # dynamics_model options to compare; zero: no change predicted, at no cost
  sizes: [200, 1000, 5000]  # training transitions per round
  n_test: 5000  # held-out transitions for the NMSE
  operon_threads: 2  # dynamics_model.regressor.n_threads of the symbolic model; null: the shipped default
  mlp_epochs: 2000  # training-round epochs (paper: up to 2000, patience 25); PETS keeps the overrides' own
  plan_steps: 10  # timed environment steps of the planner
  batch_sizes: [350, 7000]  # ModelEnv.step batch sizes (350 x 20 particles)
  repeats: 20  # ModelEnv.step calls per batch size
  pets_steps: 400  # environment steps of the PETS run
  tiny: false  # a seconds-long smoke configuration of every part (CI)
