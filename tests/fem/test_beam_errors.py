"""Invalid sections, beams and markers raise ValueError naming what is wrong."""

import math

import numpy as np
import pytest
from helpers import fat_section

from jflex.fem import Beam, BeamSection

GOOD = dict(E=2.0, G=1.0, rho=1.0, A=0.5, Iy=0.1, Iz=0.2, J=0.3)


@pytest.mark.parametrize("field", ["E", "G", "rho", "A", "Iy", "Iz", "J"])
@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf])
def test_section_fields_must_be_positive(field, value):
    with pytest.raises(ValueError, match=rf"BeamSection: {field} must be finite and positive"):
        BeamSection(**{**GOOD, field: value})


def test_section_default_J_is_checked_from_its_parts():
    with pytest.raises(ValueError, match="Iz must be"):
        BeamSection(E=1.0, G=1.0, rho=1.0, A=1.0, Iy=0.1, Iz=-0.1)


@pytest.mark.parametrize("length", [0.0, -2.0, math.nan])
def test_length_must_be_positive(length):
    with pytest.raises(ValueError, match="Beam: length must be finite and positive"):
        Beam(length, fat_section(), 2)


@pytest.mark.parametrize("n", [0, -1, 2.0, True, "3"])
def test_element_count(n):
    with pytest.raises(ValueError, match="n_elements"):
        Beam(1.0, fat_section(), n)


def test_unknown_formulation_and_reference():
    with pytest.raises(ValueError, match="unknown formulation 'nonlinaer'"):
        Beam(1.0, fat_section(), 2, formulation="nonlinaer")
    with pytest.raises(ValueError, match="unknown reference condition 'free-free'"):
        Beam(1.0, fat_section(), 2, reference="free-free")


def test_inconsistent_sections_and_fractions():
    with pytest.raises(ValueError, match="section must be a BeamSection"):
        Beam(1.0, [], 2)
    with pytest.raises(ValueError, match="2 sections for 3 elements"):
        Beam(1.0, [fat_section(), fat_section()], 3)
    with pytest.raises(ValueError, match="section_of_element"):
        Beam(1.0, [fat_section(), fat_section()], 2, section_of_element=[0, 2])
    with pytest.raises(ValueError, match="element_fractions"):
        Beam(1.0, fat_section(), 2, element_fractions=[0.5, 0.6])
    with pytest.raises(ValueError, match="element_fractions"):
        Beam(1.0, fat_section(), 2, element_fractions=[1.2, -0.2])


def test_bad_quadrature_and_damping():
    with pytest.raises(ValueError, match="quadrature order"):
        Beam(1.0, fat_section(), 2, quadrature_order=0)
    with pytest.raises(ValueError, match="damping_mass must be finite and >= 0"):
        Beam(1.0, fat_section(), 2, damping_mass=-1.0)
    with pytest.raises(ValueError, match="damping_stiffness must be finite and >= 0"):
        Beam(1.0, fat_section(), 2, damping_stiffness=-1e-3)


@pytest.mark.parametrize("fraction", [1.5, -0.1, 1.0 + 1e-9])
def test_marker_outside_the_beam(fraction):
    beam = Beam(1.0, fat_section(), 2)
    q = np.zeros(beam.n_coords)
    with pytest.raises(ValueError, match="outside the beam"):
        beam.locate(fraction)
    with pytest.raises(ValueError, match="outside the beam"):
        beam.marker_frame(q, fraction)


@pytest.mark.parametrize("field", ["E", "G", "rho", "A", "Iy", "Iz", "J"])
@pytest.mark.parametrize("value", [[7.0], [1.0, 2.0], np.ones((2, 2))])
def test_section_fields_must_be_scalars(field, value):
    """An array where a number belongs (e.g. ``BeamSection(E=[7e10])``, or sections built
    from arrays of different lengths) is named at construction, not when it breaks later."""
    with pytest.raises(ValueError, match=rf"BeamSection: {field} must be a scalar, got shape"):
        BeamSection(**{**GOOD, field: value})


@pytest.mark.parametrize("name", ["damping_mass", "damping_stiffness", "length"])
@pytest.mark.parametrize("value", [math.nan, math.inf, [1.0, 2.0]])
def test_beam_values_are_finite_scalars(name, value):
    kwargs = {name: value} if name != "length" else {}
    length = value if name == "length" else 1.0
    with pytest.raises(ValueError, match=rf"Beam: {name} must be"):
        Beam(length, fat_section(), 2, **kwargs)
