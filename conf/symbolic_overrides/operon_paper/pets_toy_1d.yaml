# @package dynamics_model.regressor
# The paper's operators for its toy MDP (appendix B.1.1): its reward law needs exp and abs.
allowed_symbols: add,sub,mul,div,constant,variable,sin,exp,abs
