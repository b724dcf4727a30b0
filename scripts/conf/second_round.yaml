# scripts/second_round.py: the mbrl-symbolic config (the symbolic model on the toy MDP), plus what one
# job (one seed) measures.
defaults:
  - mbrl_symbolic
  - _self_

experiment: second_round
device: cpu
measure:
  out: exp/second_round
  first: 200  # random transitions before the first round
  more: 200  # random transitions more (another seed's) before the second

hydra:
  callbacks:
    summary:
      _target_: _sweep.Summary
      script: second_round
