"""Print the markdown tables of docs/physics.md: inputs and derived values of the default torus and
the presets, from :meth:`kkgym.physics.params.TorusParams.summary`.

Usage: ``python scripts/physics_table.py`` (prints to stdout; paste into docs/physics.md).
"""

from __future__ import annotations

import math

from kkgym.physics.params import PRESETS, Model, TorusParams

#: (summary key, label, unit, note) in print order.
DERIVED: list[tuple[str, str, str, str]] = [
    ("eps", "ε = d/D", "-", ""),
    ("L", "L = ln(8/ε)", "-", ""),
    ("V", "V = π² D d² / 4", "m³", ""),
    ("m_f", "m_f = ρ_f V", "kg", ""),
    ("m", "m = Γ m_f", "kg", ""),
    ("I1", "I1 = I2", "kg m²", ""),
    ("I3", "I3", "kg m²", "the printed I3 in the `paper` preset"),
    ("g_xy", "g_xy (Table 1)", "-", ""),
    ("c1", "c1 (T1,2 = −c1 Ω1,2)", "N m s", "eq. (9)"),
    ("c3", "c3 (T3 = −c3 Ω3)", "N m s", "eq. (8)"),
    ("c1/I1", "c1/I1", "1/s", "decay rate of Ω1,2"),
    ("c3/I3", "ω3 = c3/I3", "1/s", "eq. (13)"),
    ("t_g", "t_g = sqrt(D / (|Γ−1| g))", "s", "default memory time τ"),
    ("delta", "δ = sqrt(ν τ / (π D²))", "-", ""),
    ("B_U*delta", "B_U δ", "-", ""),
    ("A", "A = Γ / (Γ + 1/2 + B_U δ)", "-", "eq. (1)"),
    ("initial_acceleration", "|Γ−1| g / (Γ + 1/2 + B_U δ)", "m/s²", "from rest, Ω = 0"),
    ("Ga", "Ga = sqrt(g D³ |1−Γ|) / ν", "-", ""),
    ("T_g", "T_g = m_f |Γ−1| g D", "N m", "torque scale"),
    ("terminal_speed_axial", "flat terminal speed", "m/s", "∞ when drag is off"),
]

INPUTS: list[tuple[str, str]] = [
    ("D", "m"), ("d", "m"), ("gamma", "-"), ("rho_f", "kg/m³"), ("nu", "m²/s"), ("g", "m/s²"),
    ("B_U", "-"), ("drag", ""), ("inertia", ""), ("torque_model", ""),
]


def fmt(x: object) -> str:
    """Four significant digits for floats; enum values and booleans as words."""
    if isinstance(x, bool):
        return "on" if x else "off"
    if hasattr(x, "value"):
        return str(x.value)  # type: ignore[attr-defined]
    if isinstance(x, float):
        if math.isnan(x):
            return "—"
        if math.isinf(x):
            return "∞"
        if x != 0.0 and not 1e-3 <= abs(x) < 1e5:
            return f"{x:.3e}"
        return f"{x:.4g}"
    return str(x)


def cell(text: str) -> str:
    """Escape the pipes of |Γ−1| so that they do not split a markdown table cell."""
    return text.replace("|", "\\|")


def tables(presets: dict[str, TorusParams]) -> str:
    """Two markdown tables (inputs, derived values), one column per preset."""
    names = list(presets)
    head = "| quantity | unit | " + " | ".join(f"`{n}`" for n in names) + " |"
    rule = "|---|---|" + "---:|" * len(names)
    out = ["**Inputs**", "", head, rule]
    for field, unit in INPUTS:
        out.append(f"| `{field}` | {unit} | "
                   + " | ".join(fmt(getattr(presets[n], field)) for n in names) + " |")
    out += ["", "**Derived** (`TorusParams.summary()`)", "", head + " note |", rule + "---|"]
    summaries = {n: presets[n].summary() for n in names}
    for key, label, unit, note in DERIVED:
        out.append(f"| {cell(label)} | {unit} | "
                   + " | ".join(fmt(summaries[n][key]) for n in names) + f" | {cell(note)} |")
    return "\n".join(out)


def main() -> None:
    # The paper model's presets; the Kirchhoff model's are tabulated by
    # scripts/kirchhoff_validation.py --table (docs/physics.md §10.2).
    print(tables({n: p for n, p in PRESETS.items() if p.model is Model.PAPER}))


if __name__ == "__main__":
    main()
