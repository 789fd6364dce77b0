"""The compiled kernels are ready before a run starts: a run compiles nothing.

The numba kernels (robot_sim_pkg.core.robot_kernels, regulator_pkg.core.harmonic_kernels and
control_kernels, tracking_common_pkg.core.hermite_kernel) compile on their first call for the argument types they
see (~1 s the first time, ~0.1 s from numba's cache). The objects that use them call each
module's ``warm_up`` when they are built, so a control step never waits for a compilation; that
only holds if ``warm_up`` passes the very types a run passes (a float array that is read-only, a
slice's layout, an int for a float). Checked in a fresh interpreter (no other test's calls in
it): after the warm-ups, offline runs of the three controllers on a 257 Hz and a 25 Hz heart
leave every kernel with the signatures it had.
"""

import json
from pathlib import Path
import subprocess
import sys

WORKSPACE = Path(__file__).resolve().parents[3]

SCRIPT = """
import json, sys
from dataclasses import replace
from pathlib import Path
from numba.core.registry import CPUDispatcher
from heart_tracking_bringup import offline
from heart_tracking_bringup.experiment import load_preset
from regulator_pkg.core import control_kernels, harmonic_kernels
from robot_sim_pkg.core import robot_kernels
from tracking_common_pkg.core import hermite_kernel

modules = (robot_kernels, harmonic_kernels, control_kernels, hermite_kernel)
for module in modules:
    module.warm_up()


def signatures():
    return {
        f'{m.__name__}.{name}': [str(s) for s in d.signatures]
        for m in modules
        for name, d in vars(m).items()
        if isinstance(d, CPUDispatcher)
    }


before = signatures()
bags = Path(sys.argv[1]) / 'bags'
for bag in ('benchmark_heart', 'video_rate_25hz'):
    for controller in ('output_regulator', 'mpc_controller', 'computed_torque_pd'):
        exp = replace(load_preset('suite'), bag=bags / bag, controller=controller, duration=4.0)
        run = offline.run_offline(exp)
        assert run.result.stamps_ns.size == 4000, run.result.stamps_ns.size
after = signatures()
print(json.dumps({'before': before, 'after': after}))
"""


def test_a_run_after_the_warm_ups_compiles_no_kernel_again():
    done = subprocess.run(
        [sys.executable, '-c', SCRIPT, str(WORKSPACE)], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-3000:]
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    before, after = seen['before'], seen['after']
    assert before.keys() == after.keys() and len(before) >= 20  # every module's kernels were found
    for name in (
        'robot_sim_pkg.core.robot_kernels.rk4',
        'robot_sim_pkg.core.robot_kernels.step_ahead',
        'robot_sim_pkg.core.robot_kernels.inverse_position',
        'robot_sim_pkg.core.robot_kernels.partial_sum_correction',
        'regulator_pkg.core.harmonic_kernels.riccati_step',
        'regulator_pkg.core.harmonic_kernels.held_gain_and_sums',
        'regulator_pkg.core.harmonic_kernels.position_sum',
        'regulator_pkg.core.control_kernels.engaged_command',
        'regulator_pkg.core.control_kernels.computed_torques',
    ):
        assert before[name], f'{name} was not warmed up'
    added = {name: after[name][len(before[name]) :] for name in after if after[name] != before[name]}
    assert not added, f'compiled during the runs (warm_up passes other types): {added}'
