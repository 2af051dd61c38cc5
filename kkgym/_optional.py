"""Lazy imports of optional heavy dependencies, failing with the extra to install."""

from __future__ import annotations

from typing import Any


def pyplot(extra: str, interactive: bool = False) -> Any:
    """matplotlib.pyplot, on the Agg backend unless ``interactive``; ImportError naming ``extra``."""
    try:
        import matplotlib

        if not interactive:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError as err:  # pragma: no cover - exercised only without the extra
        raise ImportError(
            f"this needs matplotlib: install the extra with `pip install \"kkgym[{extra}]\"`"
        ) from err
    return plt
