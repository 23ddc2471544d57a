"""The application's service layer: one run of an example from a :class:`RunSpec`
through the stages plan -> build -> simulate -> outputs -> compare -> write
(:mod:`jflex.runner.stages`), and the pieces ``jflex run``, ``jflex sweep`` and
``jflex reproduce`` share: parameters (:mod:`~jflex.runner.parameters`), times, solver
and output folder (:mod:`~jflex.runner.settings`), progress
(:mod:`~jflex.runner.progress`), failures (:mod:`~jflex.runner.failures`) and the
result (:mod:`~jflex.runner.summary`)."""

from .failures import out_of_memory_as_error as out_of_memory_as_error
from .failures import short_reason as short_reason
from .files import plot_columns as plot_columns
from .parameters import MODEL_CHOICES as MODEL_CHOICES
from .parameters import NO_REFERENCE as NO_REFERENCE
from .parameters import element_text as element_text
from .parameters import is_number as is_number
from .parameters import parse_value as parse_value
from .parameters import reference_applies as reference_applies
from .parameters import resolve_parameters as resolve_parameters
from .progress import CompileTimer as CompileTimer
from .progress import Heartbeat as Heartbeat
from .progress import log_to as log_to
from .settings import MAX_SAVE_TIMES as MAX_SAVE_TIMES
from .settings import choose_solver as choose_solver
from .settings import example_step as example_step
from .settings import make_solver as make_solver
from .settings import reference_spacing as reference_spacing
from .settings import save_times as save_times
from .settings import time_grid as time_grid
from .stages import Plan as Plan
from .stages import RunSpec as RunSpec
from .stages import run as run
from .stages import run_example as run_example
from .summary import RunResult as RunResult
from .summary import device_text as device_text
from .summary import format_run as format_run
from .summary import versions as versions
