"""The controller's copy of the quadcopter model parameters.

The defaults equal the plant FMU's (docs/architecture.md): Table 3 of the
paper (m, g, Ix, Iy, Iz) and the project's choices for the rotor constants and
arm length, which the paper does not give. A controller may be given values
that differ from the plant's to study model mismatch.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

from ._validate import finite, nonnegative, positive

#: Default thrust coefficient (N·s²); not in the paper.
CT_DEFAULT = 1.5e-5


@dataclass(frozen=True)
class QuadcopterParameters:
    """Physical parameters of the X-type quadcopter, SI units.

    Attributes
    ----------
    m : float
        Mass (kg), Table 3: 1.5.
    g : float
        Gravitational acceleration (m/s²), Table 3: 9.81.
    Ix, Iy, Iz : float
        Moments of inertia (kg·m²), Table 3: 0.0015, 0.0015, 0.005.
    l : float
        Arm length, centre of mass to rotor axis (m): 0.225 (not in the paper).
    Ct : float
        Thrust coefficient (N·s²): 1.5e-5 (not in the paper).
    Cd : float
        Rotor drag-torque coefficient (N·m·s²): 2.0e-7 (not in the paper).
    drag_x, drag_y, drag_z : float
        Linear translational drag (N·s/m): 0 (the paper neglects drag).
    Omega_max : float
        Rotor-speed limit (rad/s): sqrt(50 / (4 Ct)) so that U1 tops out at
        50 N as in [3].
    """

    m: float = 1.5
    g: float = 9.81
    Ix: float = 0.0015
    Iy: float = 0.0015
    Iz: float = 0.005
    l: float = 0.225
    Ct: float = CT_DEFAULT
    Cd: float = 2.0e-7
    drag_x: float = 0.0
    drag_y: float = 0.0
    drag_z: float = 0.0
    Omega_max: float = math.sqrt(50.0 / (4.0 * CT_DEFAULT))

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name.startswith("drag_"):
                v = nonnegative(f.name, value)
            elif f.name == "g":
                v = finite(f.name, value)
            else:
                v = positive(f.name, value)
            object.__setattr__(self, f.name, v)

    @property
    def arm(self) -> float:
        """Effective lever arm of the X frame, a = l / sqrt(2) (eq. 2)."""
        return self.l / math.sqrt(2.0)

    @property
    def U1_max(self) -> float:
        """Total thrust with every rotor at Omega_max (N)."""
        return 4.0 * self.Ct * self.Omega_max ** 2

    def mix(self, omega1: float, omega2: float, omega3: float, omega4: float):
        """Eq. (2): rotor speeds (rad/s) to (U1, U2, U3, U4). No limits applied."""
        w1, w2, w3, w4 = omega1 ** 2, omega2 ** 2, omega3 ** 2, omega4 ** 2
        a = self.arm
        return (self.Ct * (w1 + w2 + w3 + w4),
                a * self.Ct * (w1 + w2 - w3 - w4),
                a * self.Ct * (w1 - w2 - w3 + w4),
                self.Cd * (-w1 + w2 - w3 + w4))


def as_parameters(params, name: str = "params") -> QuadcopterParameters:
    """Accept a :class:`QuadcopterParameters` (or ``None`` for the defaults)."""
    if params is None:
        return QuadcopterParameters()
    if not isinstance(params, QuadcopterParameters):
        raise ValueError(f"{name} must be a QuadcopterParameters, got {params!r}")
    return params
