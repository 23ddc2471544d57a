"""Numerics: ODE integrators (diffrax) and static equilibrium (optimistix)."""

from .ode import AbstractODESolver as AbstractODESolver
from .ode import Explicit as Explicit
from .ode import Implicit as Implicit
from .static import static_equilibrium as static_equilibrium
