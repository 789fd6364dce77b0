"""Read synthesis scenarios from config/scenarios/*.yaml into the core's ``HeartScenario``."""

from __future__ import annotations

from pathlib import Path

import yaml

from .core.synthesizer import HeartScenario, scenario_from_dict


def load_scenario(path) -> HeartScenario:
    """Read and validate a scenario YAML file; ``ValueError`` names the file and the bad field."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ValueError(f'scenario {str(path)!r}: cannot read ({exc.strerror or exc})') from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f'scenario {str(path)!r}: not valid YAML ({exc})') from None
    return scenario_from_dict(data, str(path))
