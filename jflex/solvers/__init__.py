"""Numerics: the integrator interface (:class:`AbstractIntegrator`), ODE integrators
(diffrax), the generalized-alpha DAE integrator, the Newton's method it shares with static
equilibrium (`newton`), and static equilibrium."""

from .generalized_alpha import GeneralizedAlpha as GeneralizedAlpha
from .integrator import MODES as MODES
from .integrator import AbstractIntegrator as AbstractIntegrator
from .integrator import Integration as Integration
from .ode import AbstractODESolver as AbstractODESolver
from .ode import Baumgarte as Baumgarte
from .ode import Explicit as Explicit
from .ode import Implicit as Implicit
from .registry import SOLVERS as SOLVERS
from .registry import default_solver as default_solver
from .static import static_equilibrium as static_equilibrium
