"""Control tables for the driver, read from the data files in sim/dxl/.

The JSON beside the virtual chain (sim/dxl/xm430_w350.json) is the project's
single source of register addresses; the driver loads it through `sim.dxl`
(controller may import sim, never the other way round).
"""

from __future__ import annotations

from controller.bus.errors import BusConfigError
from sim.dxl.control_table import ControlTable, Reg, Register, load_control_table

__all__ = ["ControlTable", "Reg", "Register", "control_table_for", "known_models"]

_MODELS = {"XM430-W350": "xm430_w350"}  # model name -> data file stem


def known_models() -> dict[str, int]:
    """Supported model names and their model numbers."""
    return {name: load_control_table(stem).model_number for name, stem in _MODELS.items()}


def control_table_for(model: str | int) -> ControlTable:
    """The table for a model name ('XM430-W350') or model number (1020)."""
    for name, stem in _MODELS.items():
        table = load_control_table(stem)
        if model == name or model == table.model_number or str(model) == str(table.model_number):
            return table
    raise BusConfigError(f"unknown servo model {model!r}; known models are: "
                         + ", ".join(f"{n} ({k})" for n, k in known_models().items()))
