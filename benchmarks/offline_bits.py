"""Bit-identity check for speed work on the offline loop: save every trajectory, change code, compare.

    python benchmarks/offline_bits.py save /tmp/offline_bits.npz      # before the change
    python benchmarks/offline_bits.py check /tmp/offline_bits.npz     # after: exit 1 on any difference

Runs ``heart_tracking_bringup.offline.run_offline`` (the suite preset, supervisor in the loop) for
the three controllers on bags/benchmark_heart (6 s) and bags/tachycardia (4 s) and compares theta,
dtheta, tau, applied, reference, supervised, the supervisor's states and the counters with
``np.array_equal`` (NaN equal to NaN); a differing float array is listed with its largest
absolute difference (1e-15-ish: rounding moved; larger: the run changed).
"""

from __future__ import annotations

from dataclasses import replace
import os
from pathlib import Path
import sys

import numpy as np

WORKSPACE = Path(__file__).resolve().parents[1]
CASES = (('benchmark_heart', 6.0), ('tachycardia', 4.0))
CONTROLLERS = ('output_regulator', 'mpc_controller', 'computed_torque_pd')
FIELDS = ('theta', 'dtheta', 'tau', 'applied', 'reference', 'supervised')


def main(argv: list[str]) -> int:
    if len(argv) != 2 or argv[0] not in ('save', 'check'):
        print(__doc__)
        return 2
    os.environ.setdefault('OMP_NUM_THREADS', '1')
    from heart_tracking_bringup import offline
    from heart_tracking_bringup.experiment import load_preset

    out: dict[str, np.ndarray] = {}
    for bag, duration in CASES:
        for controller in CONTROLLERS:
            exp = replace(
                load_preset('suite'), bag=WORKSPACE / 'bags' / bag, controller=controller, duration=duration
            )
            result = offline.run_offline(exp).result
            for name in FIELDS:
                out[f'{bag}/{controller}/{name}'] = getattr(result, name)
            out[f'{bag}/{controller}/states'] = np.array(result.safety_states)
            out[f'{bag}/{controller}/counters'] = np.array(sorted(result.counters.items())).astype(str)
            print(f'{bag} / {controller}: {result.stamps_ns.size} steps', flush=True)
    path = Path(argv[1])
    if argv[0] == 'save':
        np.savez(path, **out)
        print(f'saved {len(out)} arrays to {path}')
        return 0
    saved = np.load(path)
    bad = [k for k in out if not np.array_equal(out[k], saved[k], equal_nan=out[k].dtype.kind == 'f')]
    for k in bad:  # how different: a last-bit change, or a different run
        if out[k].dtype.kind == 'f' and out[k].shape == saved[k].shape:
            print(f'DIFFERENT: {k}: max |difference| {np.nanmax(np.abs(out[k] - saved[k])):.3g}')
        else:
            print(f'DIFFERENT: {k}')
    print(f'{len(bad)} of {len(out)} arrays differ' if bad else 'all trajectories bit-identical')
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
