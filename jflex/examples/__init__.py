"""The paper's examples as models with every physical parameter a keyword (SI units)."""

from ._registry import EXAMPLES as EXAMPLES
from ._registry import Example as Example
from ._registry import get_example as get_example
from ._registry import reference_dir as reference_dir
from .manipulator import manipulator_outputs as manipulator_outputs
from .manipulator import spatial_manipulator as spatial_manipulator
from .slider_crank import CrankTorque as CrankTorque
from .slider_crank import slider_crank as slider_crank
from .slider_crank import slider_crank_outputs as slider_crank_outputs
from .solid_link import solid_link as solid_link
from .solid_link import solid_link_outputs as solid_link_outputs
from .spin_up import spin_up_beam as spin_up_beam
from .spin_up import spin_up_outputs as spin_up_outputs
from .spin_up import stiff_spin_up_beam as stiff_spin_up_beam
