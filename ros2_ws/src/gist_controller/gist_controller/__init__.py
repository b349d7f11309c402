"""Model-free generalized super-twisting control with signum-type iterative learning."""
