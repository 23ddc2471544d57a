"""Finite elements: quadrature, sections, the FFR 3D Rayleigh beam (its point kinematics in
:mod:`jflex.fem.kinematics`) and its body terms."""

from . import ffr as ffr
from . import kinematics as kinematics
from . import operators as operators
from .beam import Beam as Beam
from .fe_model import FEModel as FEModel
from .ffr import BodyInertia as BodyInertia
from .quadrature import gauss_legendre as gauss_legendre
from .reference import REFERENCE_CONDITIONS as REFERENCE_CONDITIONS
from .reference import kept_dofs as kept_dofs
from .section import BeamSection as BeamSection
