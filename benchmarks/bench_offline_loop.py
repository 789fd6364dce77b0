"""Speed of the offline core loop as ``cardiac suite`` / ``cardiac sweep`` run it, per controller.

    OMP_NUM_THREADS=1 python benchmarks/bench_offline_loop.py                # 10 s of bags/benchmark_heart
    OMP_NUM_THREADS=1 python benchmarks/bench_offline_loop.py --duration 30  # the whole bag

Each case is ``heart_tracking_bringup.offline.run_offline`` (the graph's parameters, the real
frequency estimator, robot_sim's plant and safety supervisor in the loop; equal to the lockstep
graph to 1e-9 m), run 1 + ``--repeat`` times in this process. Prints per controller, as
real-time factors per core (simulated s / CPU s of this process: steady on a shared machine,
where wall time is not; the best of the runs):

* loop: ``run_lockstep`` alone (the estimator, controller, supervisor and plant cores);
* case, cold: the whole case with the heart bag read (the first case of a bag on a worker);
* case, warm: the whole case with the bag's stream memoized (every further case of that bag).

Targets (issue 13): loop >= 20x for the output regulator, >= 10x for the MPC. Run it on an
otherwise idle machine for figures worth quoting; the machine's load is printed.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import os
from pathlib import Path
import sys
import time

WORKSPACE = Path(__file__).resolve().parents[1]
BAG = WORKSPACE / 'bags' / 'benchmark_heart'
CONTROLLERS = ('output_regulator', 'mpc_controller', 'computed_torque_pd')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=10.0, help='simulated seconds per case')
    parser.add_argument('--controllers', default=','.join(CONTROLLERS), help='comma-separated')
    parser.add_argument('--repeat', type=int, default=2, help='warm runs per controller (the best counts)')
    args = parser.parse_args(argv)
    os.environ.setdefault('OMP_NUM_THREADS', '1')
    from heart_tracking_bringup import offline
    from heart_tracking_bringup.experiment import load_preset

    print(
        f'machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} (1 min); '
        f'bag {BAG.name}, {args.duration:g} s per case, 1 kHz, supervisor in the loop',
        flush=True,
    )
    loop_walls: list[float] = []
    run_lockstep = offline.run_lockstep

    def timed(*a, **k):  # the loop's own CPU time (also on code without OfflineRun.loop_wall_s)
        start = time.process_time()
        try:
            return run_lockstep(*a, **k)
        finally:
            loop_walls.append(time.process_time() - start)

    offline.run_lockstep = timed
    for controller in args.controllers.split(','):
        exp = replace(load_preset('suite'), bag=BAG, controller=controller, duration=args.duration)
        for memo in ('_stream', '_bag_duration'):  # cold: the bag is read (absent before issue 13)
            if hasattr(offline, memo):
                getattr(offline, memo).cache_clear()
        walls = []
        for _ in range(1 + args.repeat):
            start = time.process_time()
            offline.run_offline(exp)
            walls.append((time.process_time() - start, loop_walls[-1]))
        cold = walls[0][0]
        warm = min(w for w, _ in walls[1:])
        loop = min(w for _, w in walls)
        print(
            f'offline loop  {controller:18s}  loop RTF {args.duration / loop:5.2f}x   case RTF cold '
            f'{args.duration / cold:5.2f}x, warm {args.duration / warm:5.2f}x   ({args.duration:g} s: '
            f'loop {loop:.2f} s, case {cold:.2f} s / {warm:.2f} s)',
            flush=True,
        )
    return 0


if __name__ == '__main__':
    sys.exit(main())
