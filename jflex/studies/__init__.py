"""Differentiable and batched studies on top of :func:`jflex.simulate`.

- :mod:`~jflex.studies.gradients`: a model from a parameter pytree, simulated and reduced
  to outputs as one jitted, differentiable function (:func:`trajectory`); the derivative modes.
- :mod:`~jflex.studies.batch`: batches of parameter sets (:func:`stack`), mapped over all
  devices (:func:`sharded_map`); on one device, ``jax.vmap`` of a :func:`trajectory`.
- :mod:`~jflex.studies.identify`: least-squares identification (:func:`fit`), by
  :mod:`~jflex.studies.levenberg_marquardt` on the host over one compiled program.
- :mod:`~jflex.studies.design`: smooth peaks, mass budgets, :func:`minimize`.
- :mod:`~jflex.studies.linearize`: linearisation, modes, Campbell diagrams.
"""

from .batch import sharded_map as sharded_map
from .batch import stack as stack
from .design import budget_areas as budget_areas
from .design import minimize as minimize
from .design import smooth_peak as smooth_peak
from .design import stepped_spin_up_beam as stepped_spin_up_beam
from .gradients import parametrize as parametrize
from .gradients import simulation_failures_raised as simulation_failures_raised
from .gradients import trajectory as trajectory
from .identify import fit as fit
from .linearize import Linearization as Linearization
from .linearize import Modes as Modes
from .linearize import campbell as campbell
from .linearize import linearize as linearize
from .linearize import modes as modes
from .linearize import steady_state as steady_state
