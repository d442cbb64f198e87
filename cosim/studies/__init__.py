"""Many runs: comparisons over seeds and controllers, the Monte Carlo initialisation, the paper's Table I."""
