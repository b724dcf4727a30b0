# @package dynamics_model
# No residual members: each output is its law alone.
residual: null
