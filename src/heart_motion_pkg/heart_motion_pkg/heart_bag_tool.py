"""``heart_bag_tool``: make and inspect heart bags.

    heart_bag_tool generate <scenario.yaml> <out_bag>
    heart_bag_tool import <file.csv|file.mat> <out_bag> [--units mm|m] [--rate HZ]
                          [--time-column NAME|INDEX] [--time-units s|ms|us|ns]
                          [--columns X,Y,Z] [--variable NAME] [--point P]
                          [--time-axis auto|rows|columns] [--centre auto|mean|none]
                          [--description TEXT]
    heart_bag_tool info <bag>

The same operations are plain functions (``generate_bag``, ``import_to_bag``, ``bag_info``;
``poi_import.import_series`` reads the file, see its docstring for the layouts) for the bringup CLI. Exit status: 0 on success, 1 on bad input (message on
stderr naming the file and what is wrong), 2 on bad usage.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

import numpy as np

from .core.synthesizer import HeartScenario, synthesize
from .heart_bag import HeartBagError, HeartRecording, read_heart_bag, write_heart_bag
from .poi_import import CENTRING, TIME_AXES, TIME_SCALE_NS, UNIT_SCALE, HeartImportError, import_series
from .scenario_file import load_scenario


def recording_from_scenario(scenario: HeartScenario) -> HeartRecording:
    """Synthesize ``scenario`` into a recording with truth and provenance metadata."""
    motion = synthesize(scenario)
    metadata = {
        'source': 'synthesized',
        'scenario': scenario.name,
        'seed': str(scenario.seed),
        'sample_rate_hz': repr(float(scenario.sample_rate_hz)),
        'duration_s': repr(float(scenario.duration_s)),
        'description': scenario.description,
        'provenance': f'heart_bag_tool generate {Path(scenario.source_path).name or scenario.name}',
    }
    return HeartRecording(
        motion.stamps_ns, motion.positions, motion.truth_positions, motion.frequencies, metadata=metadata
    )


def generate_bag(scenario_path, out_bag) -> HeartRecording:
    """Synthesize the scenario file and write it as a heart bag at ``out_bag``."""
    recording = recording_from_scenario(load_scenario(scenario_path))
    write_heart_bag(out_bag, recording)
    return recording


def import_to_bag(path, out_bag, **kwargs) -> HeartRecording:
    """``import_series`` then ``write_heart_bag``."""
    recording = import_series(path, **kwargs)
    write_heart_bag(out_bag, recording)
    return recording


def bag_info(path) -> str:
    """A human-readable summary of a heart bag."""
    rec = read_heart_bag(path)
    lines = [
        f'bag: {path}',
        f'samples: {len(rec)} on /heart/poi ({rec.dropped_non_finite} non-finite dropped)',
        f'duration: {rec.duration_s:.6f} s, mean rate {rec.sample_rate_hz:.3f} Hz',
        f'first stamp: {int(rec.stamps_ns[0])} ns, frame: {rec.frame_id}',
        'peak-to-peak [mm] x/y/z: ' + ' / '.join(f'{v:.3f}' for v in np.ptp(rec.positions, axis=0) * 1e3),
        f'truth positions: {"yes" if rec.truth_positions is not None else "no"}',
    ]
    if rec.truth_frequencies is not None:
        lo = rec.truth_frequencies.min(axis=0)
        hi = rec.truth_frequencies.max(axis=0)
        lines.append(f'truth w_r: {lo[0]:.4f} .. {hi[0]:.4f} rad/s, w_c: {lo[1]:.4f} .. {hi[1]:.4f} rad/s')
    for key, value in sorted(rec.metadata.items()):
        lines.append(f'{key}: {value}')
    return '\n'.join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='heart_bag_tool', description=__doc__.split('\n\n')[0])
    sub = parser.add_subparsers(dest='command', required=True)
    gen = sub.add_parser('generate', help='synthesize a scenario YAML into a heart bag')
    gen.add_argument('scenario')
    gen.add_argument('out_bag')
    imp = sub.add_parser('import', help='turn a CSV or MATLAB .mat POI series into a heart bag')
    imp.add_argument('input')
    imp.add_argument('out_bag')
    imp.add_argument('--units', choices=sorted(UNIT_SCALE), default='m', help='position units in the file')
    imp.add_argument(
        '--rate', type=float, default=None, help='sample rate [Hz] if there is no time column (never assumed)'
    )
    imp.add_argument('--time-column', default=None, help='time column name/index (CSV) or variable (.mat)')
    imp.add_argument('--time-units', choices=sorted(TIME_SCALE_NS), default='s')
    imp.add_argument('--columns', default=None, help='position columns X,Y,Z (names or indices)')
    imp.add_argument(
        '--variable', default=None, help='.mat variable holding the positions (n x 3k or 3k x n)'
    )
    imp.add_argument(
        '--point', type=int, default=None, help='point P of a file holding several (x, y, z per point)'
    )
    imp.add_argument(
        '--time-axis',
        choices=TIME_AXES,
        default='auto',
        help='rows: one sample per row; columns: one per column; auto: from the shape (said on output)',
    )
    imp.add_argument(
        '--centre',
        choices=CENTRING,
        default='auto',
        help='subtract the mean position (the rest position); auto: only if it is > 20 mm from the origin',
    )
    imp.add_argument('--description', default='', help='free text stored in the bag (heart.description)')
    info = sub.add_parser('info', help='summarize a heart bag')
    info.add_argument('bag')
    args = parser.parse_args(argv)
    try:
        if args.command == 'generate':
            rec = generate_bag(args.scenario, args.out_bag)
            print(f'wrote {args.out_bag}: {len(rec)} samples, {rec.duration_s:.3f} s')
        elif args.command == 'import':
            rec = import_to_bag(
                args.input,
                args.out_bag,
                units=args.units,
                rate_hz=args.rate,
                time_column=args.time_column,
                time_units=args.time_units,
                columns=args.columns,
                variable=args.variable,
                point=args.point,
                time_axis=args.time_axis,
                centre=args.centre,
                description=args.description,
            )
            print(f'layout: {rec.metadata["layout"]}; point {rec.metadata["point"]}')
            print(f'centring: {rec.metadata["centring"]}')
            print(
                f'wrote {args.out_bag}: {len(rec)} samples, {rec.duration_s:.3f} s, '
                f'{rec.sample_rate_hz:.3f} Hz, {rec.dropped_non_finite} non-finite rows dropped'
            )
        else:
            print(bag_info(args.bag))
    except (HeartBagError, HeartImportError, ValueError) as exc:
        print(f'heart_bag_tool {args.command}: error: {exc}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
