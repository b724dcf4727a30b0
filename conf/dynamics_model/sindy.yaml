# @package _global_
# The symbolic ensemble with pysindy as its regression backend.
defaults:
  - symbolic
  - override /symbolic_regressor: sindy
