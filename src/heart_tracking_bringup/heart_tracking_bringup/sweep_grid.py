"""The cases of a sweep: a ``sweep:`` / ``suite:`` mapping expanded into ``SuiteCase`` rows
(bags, seeded scenarios, controllers, the ``grid:`` axes, explicit ``cases:``; file format in
``sweep``'s module docstring) and command-line ``--grid`` axes crossed into a suite."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import replace
import hashlib
import itertools
import os
from pathlib import Path
from typing import Any

from .experiment import CONTROLLERS, Experiment, ExperimentError, parse_value
from .suite import Suite, SuiteCase, _case

SWEEP_KEYS = {'bags', 'scenarios', 'seeds', 'controllers', 'grid', 'cases'}


def _axes(path: Path, grid: Any) -> list[tuple[str, str, list[Any]]]:
    """``grid:`` as [(node, parameter, values)], validated."""
    from .experiment import NODE_PACKAGES

    if grid is None:
        return []
    if not isinstance(grid, Mapping):
        raise ExperimentError(f'{path}: sweep.grid must map NODE.PARAMETER to a list of values, got {grid!r}')
    axes = []
    for name, values in grid.items():
        node, _, param = str(name).partition('.')
        if not param or node not in NODE_PACKAGES:
            raise ExperimentError(
                f'{path}: sweep.grid key {name!r} must be NODE.PARAMETER with NODE one of '
                f'{sorted(NODE_PACKAGES)}'
            )
        if not isinstance(values, list) or not values:
            raise ExperimentError(f'{path}: sweep.grid.{name} must be a non-empty list, got {values!r}')
        axes.append((node, param, list(values)))
    return axes


def expand_cases(spec: Mapping[str, Any], base: Experiment, path: Path) -> tuple[SuiteCase, ...]:
    """The cases of a ``sweep:`` / ``suite:`` mapping (module docstring), in order: bag, then
    controller, then the grid (the first axis slowest), then the explicit ``cases``."""
    unknown = sorted(set(spec) - SWEEP_KEYS)
    if unknown:
        raise ExperimentError(f'{path}: unknown sweep key(s) {unknown} (known: {sorted(SWEEP_KEYS)})')
    axes = _axes(path, spec.get('grid'))
    controllers = spec.get('controllers') or base.controllers
    # Hearts: replayed bags, then synthesized scenarios, one heart per seed.
    hearts: list[tuple[Any, dict[str, dict[str, Any]], str]] = [
        (bag, {}, '') for bag in spec.get('bags') or []
    ]
    hearts += _scenario_hearts(path, spec, base)
    cases: list[SuiteCase] = []
    for bag, heart_parameters, label in hearts:
        for controller in controllers:
            mine = [(n, p, v) for n, p, v in axes if n == controller or n not in CONTROLLERS]
            for combo in itertools.product(*(values for _, _, values in mine)):
                parameters: dict[str, dict[str, Any]] = {n: dict(v) for n, v in heart_parameters.items()}
                for (node, param, _), value in zip(mine, combo, strict=True):
                    parameters.setdefault(node, {})[param] = value
                swept = tuple((f'{n}.{p}', value) for (n, p, _), value in zip(mine, combo, strict=True))
                entry = {'bag': bag, 'controller': controller, 'parameters': parameters, 'label': label}
                cases.append(_case(path, entry, swept))
    cases += [_case(path, entry) for entry in spec.get('cases') or []]
    if not cases:
        raise ExperimentError(f'{path}: the sweep has no case (give bags or cases)')
    return tuple(cases)


def scenario_dir() -> Path:
    """Where seeded scenario files are written: $CARDIAC_SCENARIO_DIR, else ~/.cache/cardiac/scenarios."""
    env = os.environ.get('CARDIAC_SCENARIO_DIR')
    return Path(env) if env else Path.home() / '.cache' / 'cardiac' / 'scenarios'


def seeded_scenario(scenario: Path, seed: int | None) -> Path:
    """``scenario`` (a config/scenarios file) with its ``scenario.seed`` replaced, written under
    ``scenario_dir()`` with its content's hash in the name (so a case key covers the content)."""
    import yaml

    doc = yaml.safe_load(scenario.read_text())
    if not isinstance(doc, dict) or not isinstance(doc.get('scenario'), dict):
        raise ExperimentError(f"{scenario}: expected a top-level 'scenario:' mapping")
    if seed is not None:
        doc['scenario']['seed'] = int(seed)
    text = yaml.safe_dump(doc, sort_keys=False)
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    out = scenario_dir() / f'{scenario.stem}-seed{doc["scenario"].get("seed")}-{digest}.yaml'
    if not out.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(f'.tmp{os.getpid()}')
        tmp.write_text(text)
        os.replace(tmp, out)
    return out


def _scenario_hearts(path: Path, spec: Mapping[str, Any], base: Experiment):
    """(bag, heart_source parameters, label) per scenario x seed: heart_source synthesizes the
    seeded scenario (``scenario_path``) instead of replaying a bag (the base bag stays the
    experiment's, unused)."""
    from .experiment import resolve_path

    scenarios = spec.get('scenarios') or []
    seeds = spec.get('seeds')
    if seeds is not None and (
        not isinstance(seeds, list) or not all(isinstance(v, int) and not isinstance(v, bool) for v in seeds)
    ):
        raise ExperimentError(f'{path}: sweep.seeds must be a list of integers, got {seeds!r}')
    if seeds and not scenarios:
        raise ExperimentError(f'{path}: sweep.seeds needs sweep.scenarios (bags have their recorded heart)')
    if scenarios and base.duration <= 0.0:
        raise ExperimentError(f'{path}: scenario cases need experiment.duration > 0 [s]')
    hearts = []
    for text in scenarios:
        scenario = resolve_path(text, 'scenario')
        if not scenario.is_file():
            raise ExperimentError(f'{path}: sweep.scenarios entry {text!r} is not a file ({scenario})')
        for seed in seeds or [None]:
            seeded = seeded_scenario(scenario, seed)
            label = scenario.stem if seed is None else f'{scenario.stem}-seed{seed}'
            hearts.append(
                (str(base.bag), {'heart_source': {'bag_path': '', 'scenario_path': str(seeded)}}, label)
            )
    return hearts


def with_grid(suite: Suite, texts: Iterable[str]) -> Suite:
    """``suite`` with command-line axes ``NODE.PARAMETER=V1,V2,...`` (or ``=[V1, V2]``) crossed
    into every case they apply to."""
    cases = list(suite.cases)
    for text in texts:
        if '=' not in text:
            raise ExperimentError(f'--grid {text!r}: expected NODE.PARAMETER=V1,V2,...')
        name, _, raw = text.partition('=')
        values = parse_value(raw) if raw.strip().startswith('[') else [parse_value(v) for v in raw.split(',')]
        ((node, param, values),) = _axes(Path('--grid'), {name: values})
        expanded = []
        for case in cases:
            if node in CONTROLLERS and node != case.controller:
                expanded.append(case)
                continue
            for value in values:
                parameters = {n: dict(v) for n, v in case.parameters.items()}
                parameters.setdefault(node, {})[param] = value
                expanded.append(replace(case, parameters=parameters, swept=(*case.swept, (name, value))))
        cases = expanded
    return replace(suite, cases=tuple(cases))
