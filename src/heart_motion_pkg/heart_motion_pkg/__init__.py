"""Heart point-of-interest motion: coupled dual Fourier model (eq. 2), synthesizer, bag replay source node and the once-per-cycle frequency estimator (eq. 5)."""
