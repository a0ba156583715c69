"""The list-valued parameters of ``agent_node`` (pure): ``robots`` as namespaces, and ``shift`` and
``layout`` as one evaluation per named condition."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from sar_sim.arena import LAYOUTS, PAPER_LAYOUT
from sar_sim.randomization import SHIFTS

ALL_CONDITIONS, NOMINAL = "all", "nominal"  # -p shift:=all, -p layout:=all


def robot_list(value: Any) -> list[str]:
    """``robots`` as absolute namespaces: a list or a comma-separated string ('' / []: one robot,
    the node's own namespace)."""
    items = value if isinstance(value, (list, tuple)) else str(value).split(",")
    namespaces = ["/" + str(item).strip().strip("/") for item in items if str(item).strip().strip("/")]
    if len(set(namespaces)) != len(namespaces):
        raise ValueError(f"robots must not repeat a namespace, got {namespaces}")
    return namespaces


def evaluation_list(value: str, known: Mapping[str, Any], what: str, default: str) -> list[str]:
    """-p shift / -p layout: '' (the default condition), one name, a comma-separated list (``default``
    names the default condition too), or ``all``: the default, then every other. One evaluation each,
    in order; the default is '' in the list."""
    others = [name for name in known if name != default]
    names = [default, *others] if value == ALL_CONDITIONS else [v.strip() for v in value.split(",")]
    names = ["" if name == default else name for name in names]
    unknown = [name for name in names if name and name not in known]
    if unknown or len(set(names)) != len(names):
        raise ValueError(f"{what} must be '', {ALL_CONDITIONS}, or a list of distinct names of {', '.join(others)} "
                         f"(and {default}), got '{value}'")
    return names


def shift_list(value: str) -> list[str]:
    """-p shift: nominal, then every shift of the suite with ``all``."""
    return evaluation_list(value, SHIFTS, "shift", NOMINAL)


def layout_list(value: str) -> list[str]:
    """-p layout: the paper's, then every other layout with ``all``; each with every shift of -p shift."""
    return evaluation_list(value, LAYOUTS, "layout", PAPER_LAYOUT)
