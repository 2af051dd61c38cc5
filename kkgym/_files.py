"""Reading the project's JSON and YAML files with errors that name the file (ValueError), for every
layer above the physics."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def read_yaml(p: Path, what: str) -> Any:
    """The contents of the YAML file ``p``; ValueError naming it (as ``what``, e.g. "sweep file")
    when it cannot be read or is not valid YAML."""
    import yaml

    try:
        return yaml.safe_load(p.read_text())
    except OSError as err:
        raise ValueError(f"cannot read {what} {p}: {err}") from None
    except yaml.YAMLError as err:
        raise ValueError(f"{what} {p} is not valid YAML: {err}") from None



def read_json(path: str | Path, what: str) -> Any:
    """JSON from ``path``, or a ValueError naming the file."""
    p = Path(path)
    try:
        return json.loads(p.read_text())
    except FileNotFoundError:
        raise ValueError(f"{what} {p} does not exist") from None
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{what} {p} is corrupt or unreadable: {err}") from None
