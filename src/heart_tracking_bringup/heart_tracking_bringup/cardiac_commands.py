"""The handlers of ``cardiac``'s subcommands (``cardiac``: the parser, ``main`` and the help):
each takes the parsed arguments and returns the exit code (module docstring of ``cardiac``)."""

from __future__ import annotations

from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
import sys

from .experiment import ExperimentError, load_preset
from .runner import EXIT_BAD_INPUT, EXIT_SAFETY, GraphRunner, print_progress


def _timestamp() -> str:
    return datetime.now(UTC).strftime('%Y%m%d_%H%M%S')


def _experiment_from_args(args):
    exp = load_preset(args.preset)
    changes = {}
    if getattr(args, 'bag', None):
        from .experiment import resolve_path

        changes['bag'] = resolve_path(args.bag, 'bag')
    if getattr(args, 'controller', None):
        changes['controller'] = args.controller
    if getattr(args, 'controllers', None):
        changes['controllers'] = tuple(c.strip() for c in args.controllers.split(',') if c.strip())
    if getattr(args, 'duration', None) is not None:
        changes['duration'] = float(args.duration)
    if getattr(args, 'rate', None) is not None:
        changes['control_rate'] = float(args.rate)
    if getattr(args, 'wall_clock', False):
        changes['lockstep'] = False

    exp = replace(exp, **changes) if changes else exp
    return exp.with_overrides(getattr(args, 'set', None) or [])


def _check_set_nodes(args, controllers) -> None:
    """A ``--set NODE.PARAM=VALUE`` for a node the run does not start would be silently ignored:
    refused (exit 2), naming the nodes it starts."""
    from . import graph
    from .experiment import parse_override

    nodes: list[str] = []
    for controller in controllers:
        nodes += [n for n in graph.node_order(controller) if n not in nodes]
    for text in getattr(args, 'set', None) or []:
        node = parse_override(text)[0]
        if node not in nodes:
            raise ExperimentError(f'--set {text}: {node} is not in this run (it starts {", ".join(nodes)})')


def cmd_run(args) -> int:
    exp = _experiment_from_args(args)
    _check_set_nodes(args, [exp.controller])
    out = Path(args.out) if args.out else Path('runs') / _timestamp() / exp.controller
    print(
        f'cardiac run: {exp.controller} on {exp.bag} ({"lockstep" if exp.lockstep else "wall clock"}, '
        f'{exp.control_rate:g} Hz) -> {out}',
        file=sys.stderr,
    )
    runner = GraphRunner(exp, out, progress=None if args.quiet else print_progress)
    result = runner.run()
    print(result.message, file=sys.stderr if result.exit_code else sys.stdout)
    if result.exit_code in (0, EXIT_SAFETY):
        from .scoring import format_table, score_run

        print(format_table([score_run(result.bag, exp.transient_s, result.real_time_factor, exp.controller)]))
        print(f'bag: {result.bag}')
    return result.exit_code


def cmd_compare(args) -> int:
    from .compare import run_compare

    exp = _experiment_from_args(args)
    _check_set_nodes(args, exp.controllers)
    out = Path(args.out) if args.out else Path('runs') / _timestamp()
    return run_compare(exp, out, report=not args.no_report, check=args.check)


def _names(text: str | None) -> list[str] | None:
    return [v.strip() for v in text.split(',') if v.strip()] if text else None


def cmd_suite(args) -> int:
    from .suite import load_suite, run_suite

    suite = load_suite(args.suite)
    suite = suite.select(_names(args.bags), _names(args.controllers))
    if args.rate is not None:
        from dataclasses import replace

        suite = replace(suite, base=replace(suite.base, control_rate=float(args.rate)))
    if args.jobs < 1:
        raise ExperimentError(f'--jobs must be >= 1, got {args.jobs}')
    out = Path(args.out) if args.out else Path('runs') / f'suite-{_timestamp()}'
    command = (
        'scripts/cardiac suite'
        + ''.join(
            f' {flag} {value}'
            for flag, value in (
                ('--suite', args.suite if args.suite != 'suite' else None),
                ('--bags', args.bags),
                ('--controllers', args.controllers),
                ('--duration', args.duration),
                ('--rate', args.rate),
            )
            if value is not None
        )
        + (' --graph' if args.graph else '')
        + ''.join(f' --set {o}' for o in args.set or [])
    )
    return run_suite(
        suite,
        out,
        graph=args.graph,
        duration=args.duration,
        overrides=tuple(args.set or ()),
        jobs=args.jobs,
        command=command,
        cache_dir=Path(args.cache) if args.cache else None,
        scheduler=args.scheduler,
    )


def cmd_sweep(args) -> int:
    import os

    from .suite import load_suite
    from .sweep import default_cache_dir, run_sweep, with_grid

    suite = load_suite(args.sweep)
    suite = with_grid(suite.select(_names(args.bags), _names(args.controllers)), args.grid or ())
    if args.rate is not None:
        suite = replace(suite, base=replace(suite.base, control_rate=float(args.rate)))
    if args.graph:
        suite = replace(suite, cases=tuple(replace(c, graph=True) for c in suite.cases))
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise ExperimentError(f'--workers must be >= 1, got {workers}')
    if args.scheduler and not args.scheduler.startswith(('tcp://', 'tls://', 'inproc://', 'ws://', 'wss://')):
        raise ExperimentError(f'--scheduler must be an address like tcp://HOST:PORT, got {args.scheduler!r}')
    out = Path(args.out) if args.out else Path('runs') / f'sweep-{_timestamp()}'
    cache = None if args.no_cache else Path(args.cache) if args.cache else default_cache_dir()
    command = (
        'scripts/cardiac sweep ' + ' '.join(sys.argv[2:]) if sys.argv[1:2] == ['sweep'] else 'cardiac sweep'
    )
    code, _ = run_sweep(
        suite,
        out,
        duration=args.duration,
        overrides=tuple(args.set or ()),
        cache_dir=cache,
        scheduler=args.scheduler,
        workers=workers,
        host=args.host,
        command=command.strip(),
        strict=args.strict,
        figures=not args.no_figures,
    )
    return code


def cmd_faults(args) -> int:
    import time

    from .fault_campaign import CampaignSettings, format_table, run_campaign, selected

    settings = CampaignSettings()
    if args.bag:
        from heart_motion_pkg.heart_bag import read_heart_bag

        from .experiment import resolve_path

        settings = replace(settings, bag=resolve_path(args.bag, 'bag'))
        read_heart_bag(settings.bag)  # a missing or bad heart bag: exit 2 before any run starts
    if args.duration is not None:
        settings = replace(settings, duration_s=float(args.duration))
    if not settings.duration_s > settings.fault_s:
        raise ExperimentError(
            f'--duration {settings.duration_s:g} s: the faults strike at {settings.fault_s:g} s of the '
            'run, so it must be longer'
        )
    try:
        pairs = selected(args.fault, args.controller, settings)
    except ValueError as exc:
        raise ExperimentError(str(exc)) from None
    out = Path(args.out) if args.out else Path('runs') / f'faults_{_timestamp()}'
    t0 = time.monotonic()
    rows = run_campaign(pairs, out, settings, say=lambda text: print(text, file=sys.stderr, flush=True))
    table = format_table(rows)
    (out / 'table.md').write_text(table + '\n')
    print(table)
    print(f'{len(rows)} runs in {time.monotonic() - t0:.0f} s; evidence in {out}', file=sys.stderr)
    return 0 if all(r.passed for r in rows) else 5


def cmd_report(args) -> int:
    from .report import write_report

    path = write_report(
        [Path(p) for p in args.runs], Path(args.out) if args.out else None, transient_s=args.transient
    )
    print(f'report: {path}')
    return 0


def cmd_params(args) -> int:
    from .parameter_names import declared_parameters

    print('\n'.join(sorted(declared_parameters(args.node))))
    return 0


def cmd_bag(args) -> int:
    from . import bag_tools
    from .experiment import resolve_path

    args.bag = str(resolve_path(args.bag, 'bag'))
    if args.bag_command == 'info':
        try:
            print(bag_tools.bag_info(Path(args.bag)))
        except bag_tools.BagError as exc:
            print(f'cardiac bag info: error: {exc}', file=sys.stderr)
            return EXIT_BAD_INPUT
        return 0
    return bag_tools.play(
        Path(args.bag), rate=args.rate, topics=args.topics or None, loop=args.loop, clock=args.clock
    )


def cmd_topic(args) -> int:
    from . import topic_tools

    if args.topic_command == 'list':
        return topic_tools.topic_list(wait=args.wait)
    if args.topic_command == 'echo':
        return topic_tools.topic_echo(
            args.topic,
            count=1 if args.once else args.count,
            no_arr=args.no_arr,
            truncate_length=args.truncate_length,
        )
    return topic_tools.topic_hz(args.topic, window=args.window, duration=args.duration)


def cmd_import(args) -> int:
    from heart_motion_pkg import heart_bag_tool

    return heart_bag_tool.main(['import', *args.rest])
