# @package dynamics_model.regressor
# Operon's settings for overrides=pets_toy_1d: the paper's toy operators, with the pole-free
# analytic quotient `aq` in place of `div` as in the plugin's defaults; the search budget is the
# plugin's default (nothing tuned for this MDP).
allowed_symbols: add,sub,mul,aq,constant,variable,sin,exp,abs
