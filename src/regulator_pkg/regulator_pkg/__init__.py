"""Output regulator for heart motion tracking: internal model (eqs. 16-41), observer (eq. 43) and control law (eq. 42)."""
