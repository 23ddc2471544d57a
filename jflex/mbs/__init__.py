"""Multibody systems: bodies, markers, joints, drivers, loads, graph assembly."""

from . import assemble as assemble
from . import constraints as constraints
from .body import AbstractBody as AbstractBody
from .body import FlexibleBody as FlexibleBody
from .body import RigidBody as RigidBody
from .driver import PointForce as PointForce
from .driver import RateSteps as RateSteps
from .driver import SpinUp as SpinUp
from .fe_body import FEModalBody as FEModalBody
from .joint import Cylindrical as Cylindrical
from .joint import Fixed as Fixed
from .joint import Free as Free
from .joint import Joint as Joint
from .joint import PointOnLine as PointOnLine
from .joint import PointOnPlane as PointOnPlane
from .joint import Prismatic as Prismatic
from .joint import Revolute as Revolute
from .joint import Spherical as Spherical
from .joint import Universal as Universal
from .marker import Frame as Frame
from .modal import AbstractModalBody as AbstractModalBody
from .modal import ModalBody as ModalBody
from .model import Model as Model
