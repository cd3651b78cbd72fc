"""Cross checks of the interface perturbations (tough side, weak spot): warnings for
settings that have no effect or do not break the cell's symmetry. Stdlib only."""
from __future__ import annotations

from typing import List

# Parts of a single fiber's interface (about its centre) each symmetry models.
PRESENT = {"quarter": {"right", "top"}, "half": {"left", "right", "top"},
           "full": {"left", "right", "top", "bottom"}}
OPPOSITE = {"left": "right", "right": "left", "top": "bottom", "bottom": "top"}


def check_interface(data, kind, ok, warnings: List[str]) -> None:
    itf = data["interface"]
    if ok("interface.tough_side", "interface.tough_factor", "interface.tough_strength_factor"):
        _check_tough_side(data, kind, ok, warnings)
    if ok("interface.weak_spot_deg", "interface.weak_spot_factor"):
        _check_weak_spot(data, kind, ok, warnings)
    if ok("interface.breakable") and not itf["breakable"] and \
            not any(m["fracture"] for m in data["materials"].values()):
        warnings.append("nothing can fail: no material has fracture = true and "
                        "interface.breakable = false")


def _check_tough_side(data, kind, ok, warnings: List[str]) -> None:
    g, itf = data["geometry"], data["interface"]
    side, factor = itf["tough_side"], itf["tough_factor"]
    strength = itf["tough_strength_factor"]
    if side != "none" and factor == 1.0 and strength == 1.0:
        warnings.append(f"interface.tough_side = \"{side}\" has no effect with "
                        f"interface.tough_factor = 1")
    elif side == "none" and (factor != 1.0 or strength != 1.0):
        key, v = ("tough_factor", factor) if factor != 1.0 else \
            ("tough_strength_factor", strength)
        warnings.append(f"interface.{key} = {v:g} has no effect with "
                        f"interface.tough_side = \"none\"")
    elif side != "none" and kind == "single_fiber" and ok("geometry.symmetry"):
        present = PRESENT[g["symmetry"]]
        if side not in present:
            warnings.append(f"interface.tough_side = \"{side}\" has no effect with "
                            f"geometry.symmetry = \"{g['symmetry']}\" (that half of the "
                            f"fiber is not modelled)")
        elif OPPOSITE[side] not in present:
            warnings.append(f"interface.tough_side = \"{side}\" covers the whole modelled "
                            f"interface with geometry.symmetry = \"{g['symmetry']}\"")


def _check_weak_spot(data, kind, ok, warnings: List[str]) -> None:
    g, itf = data["geometry"], data["interface"]
    deg, factor = itf["weak_spot_deg"], itf["weak_spot_factor"]
    if deg > 0.0 and factor == 1.0:
        warnings.append(f"interface.weak_spot_deg = {deg:g} has no effect with "
                        f"interface.weak_spot_factor = 1")
    elif deg == 0.0 and factor != 1.0:
        warnings.append(f"interface.weak_spot_factor = {factor:g} has no effect with "
                        f"interface.weak_spot_deg = 0")
    elif deg > 0.0 and kind == "single_fiber" and ok("geometry.symmetry") and \
            g["symmetry"] == "quarter":
        warnings.append(f"interface.weak_spot_deg = {deg:g}: the quarter cell mirrors the "
                        f"weak spot to the left pole (two weak poles: the cell stays "
                        f"symmetric)")
