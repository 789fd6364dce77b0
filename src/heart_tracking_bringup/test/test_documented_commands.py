"""Every `cardiac` command the README and `cardiac --help` show is checked.

Commands that start the graph (run, compare, suite, faults) take minutes, so they are checked as
far as they go before starting anything: parsed, the experiment built from the preset and the
options, every override checked against the parameters the nodes declare, the bag read. The
others (bag info, params, import, report on a placeholder excepted) are run for real, from a
directory outside the checkout.
"""

from dataclasses import replace
from pathlib import Path
import re
import shlex

import numpy as np
import pytest

from heart_tracking_bringup import cardiac
from heart_tracking_bringup.experiment import heart_bag_duration
from heart_tracking_bringup.runner import GraphRunner

ROOT = Path(__file__).resolve().parents[3]


def _documented() -> list[str]:
    lines = []
    readme = (ROOT / 'README.md').read_text()
    for block in re.findall(r'```bash\n(.*?)```', readme, re.S):
        for line in block.splitlines():
            command = line.split('#')[0].strip()
            if command.startswith('scripts/cardiac '):
                lines.append(command[len('scripts/') :])
    for line in cardiac.__doc__.splitlines():
        command = line.split('#')[0].strip()
        if line.startswith('  cardiac '):
            if '|' in command:  # 'cardiac topic list | echo X | hz Y': three commands
                head, *rest = (p.strip() for p in command.split('|'))
                lines += [head, *(f'cardiac topic {p}' for p in rest)]
            else:
                lines.append(command)
    return lines


DOCUMENTED = _documented()


def test_the_documented_commands_are_found():
    assert len(DOCUMENTED) >= 20
    assert 'cardiac run --preset short --set output_regulator.default.observer_decay_rate=3.0' in DOCUMENTED


def _check_experiment(args) -> None:
    exp = cardiac._experiment_from_args(args)
    duration = exp.duration or heart_bag_duration(exp.bag)
    for controller in [exp.controller] if args.command == 'run' else exp.controllers:
        GraphRunner(replace(exp, controller=controller), Path('unused')).check_parameters(duration)


@pytest.mark.parametrize('command', DOCUMENTED)
def test_documented_command(command, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # not the checkout: bags/... must come from the installed share
    argv = [a.replace('<timestamp>', '20260101_000000') for a in shlex.split(command)[1:]]
    if argv[0] == 'import':
        t = np.arange(600) / 257.0
        columns = np.c_[np.sin(2 * np.pi * 1.2 * t), np.cos(2 * np.pi * 1.2 * t), 0.1 * t]
        np.savetxt(tmp_path / argv[1], columns, delimiter=',', header='x,y,z', comments='')
        assert cardiac.main(argv) == 0
        assert (tmp_path / argv[2] / 'metadata.yaml').is_file()
        return
    args = cardiac.build_parser().parse_args(argv)
    if args.command in ('run', 'compare'):
        _check_experiment(args)
    elif args.command in ('suite', 'sweep'):
        from heart_tracking_bringup.suite import load_suite
        from heart_tracking_bringup.sweep import with_grid

        suite = load_suite(getattr(args, args.command))
        suite = suite.select(cardiac._names(args.bags), cardiac._names(args.controllers))
        if args.command == 'sweep':
            suite = with_grid(suite, args.grid or ())
        assert suite.cases
        for case in suite.cases:  # every grid value names a parameter its node declares
            exp = suite.experiment(case, duration=getattr(args, 'duration', None))
            GraphRunner(exp, Path('unused')).check_parameters(exp.duration or heart_bag_duration(exp.bag))
    elif args.command == 'faults':
        from heart_tracking_bringup.fault_campaign import CampaignSettings, selected

        assert selected(args.fault, args.controller, CampaignSettings())
    elif args.command == 'bag' and args.bag_command == 'info' and '20260101' not in args.bag:
        assert cardiac.main(argv) == 0 and '/heart/poi' in capsys.readouterr().out
    elif args.command == 'params':
        assert cardiac.main(argv) == 0 and 'mode' in capsys.readouterr().out.split()
    else:  # report on a placeholder, bag info on a run's bag, live topics, bag play: parsed only
        assert args.command in ('report', 'bag', 'topic')


def test_cardiac_is_a_command_in_a_shell_that_sourced_env_sh(tmp_path):
    """README and `cardiac --help`: `cardiac` works from any directory after `. scripts/env.sh`
    (it was only in install/heart_tracking_bringup/lib/heart_tracking_bringup, not on the PATH)."""
    import subprocess

    script = f'. {shlex.quote(str(ROOT / "scripts" / "env.sh"))} && cardiac params robot_sim'
    done = subprocess.run(['bash', '-c', script], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert 'control_rate' in done.stdout.split()
