"""The macro strain path of a run: which components of eps = (eps_xx, eps_yy, gamma_xy)
are prescribed, and their values as functions of the load parameter.

The load parameter is eps_xx, the average strain along the load axis x (`loading.path =
"shear"`, periodic cells: gamma_xy, with sigma_xx = sigma_yy = 0). The scene's
`loading.biaxial_ratio` n prescribes eps_yy = n eps_xx as well (n = 0: eps_yy is not
prescribed and the average stress sigma_yy is zero, the top edge is free). Boundary values
follow from the macro strain through the displacement constraints (fem/constraints.py):
this is the one place where a load becomes a strain.
"""
from __future__ import annotations

import numpy as np


# the history columns of the load parameter and its conjugate stress, per path
LOAD_COLUMNS = {"tension": ("strain_x", "stress_x"), "shear": ("strain_xy", "stress_xy")}


class Loading:
    def __init__(self, direction, controlled, path: str = "tension"):
        """eps = load * direction on the `controlled` components; the others are free."""
        self.direction = np.asarray(direction, dtype=float)
        self.controlled = np.asarray(controlled, dtype=bool)
        self.path = path
        self.component = 2 if path == "shear" else 0   # the load parameter's component

    @classmethod
    def from_params(cls, lp) -> "Loading":
        if lp.path == "shear":
            # periodic cells only (the scene checks): gamma_xy, with eps_xx, eps_yy free
            return cls((0.0, 0.0, 1.0), (False, False, True), "shear")
        n = float(lp.biaxial_ratio)
        return cls((1.0, n, 0.0), (True, n != 0.0, False))

    def macro_strain(self, load: float) -> np.ndarray:
        """(eps_xx, eps_yy, gamma_xy) at `load`; 0 on the free components."""
        return np.where(self.controlled, float(load) * self.direction, 0.0)

    def conjugate_stress(self, sigma: np.ndarray) -> np.ndarray:
        """The average stress with the free components' zero made exact (on a free
        component the reactions do no work: there is no stress to report)."""
        return np.where(self.controlled, sigma, 0.0)
