"""Receding-horizon model predictive control baseline with previous-cycle heart motion prediction (Bebek & Cavusoglu)."""
