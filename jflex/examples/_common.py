"""What the paper's examples share: the beam's keyword parameters and their construction."""

from __future__ import annotations

from .. import mbs
from ..fem import Beam, BeamSection

BEAM_DOCS = dict(
    length=("m", "beam length L", "positive"),
    area=("m^2", "cross-section area A", "positive"),
    density=("kg/m^3", "density rho", "positive"),
    second_moment=("m^4", "second moment of area, both bending planes", "positive"),
    second_moment_y=(
        "m^4",
        "Iy = int z^2 dA (bending along z_b); overrides second_moment",
        "positive",
    ),
    second_moment_z=(
        "m^4",
        "Iz = int y^2 dA (bending along y_b); overrides second_moment",
        "positive",
    ),
    torsion_constant=("m^4", "torsion constant J (default Iy + Iz)", "positive"),
    youngs_modulus=("Pa", "Young's modulus E", "positive"),
    shear_modulus=("Pa", "shear modulus G", "positive"),
    n_elements=("", "number of beam elements", "count"),
    frames=(
        "",
        "floating frames carrying the beam, each on its share of the elements (1: the "
        "paper's FFR beam; more for large deflections)",
        "count",
    ),
    modes=(
        "",
        "reduce the beam to its lowest normal modes on one floating frame (mbs.ModalBody; "
        "0: the nodal beam)",
        "count0",
    ),
    formulation=("", "'nonlinear' (foreshortening) or 'linear'"),
    rotary_inertia=("", "Rayleigh (True) or Euler-Bernoulli (False) beam"),
    damping_mass=(
        "1/s",
        "Rayleigh damping a (force -(a M_ff + b K_f) q_f_dot)",
        "nonnegative",
    ),
    damping_stiffness=(
        "s",
        "Rayleigh damping b (force -(a M_ff + b K_f) q_f_dot)",
        "nonnegative",
    ),
)


def make_beam(
    *,
    length,
    area,
    density,
    second_moment,
    second_moment_y,
    second_moment_z,
    torsion_constant,
    youngs_modulus,
    shear_modulus,
    n_elements,
    formulation,
    rotary_inertia,
    damping_mass=0.0,
    damping_stiffness=0.0,
) -> Beam:
    """A clamped-free beam from the examples' keyword parameters (SI units)."""
    Iy = second_moment if second_moment_y is None else second_moment_y
    Iz = second_moment if second_moment_z is None else second_moment_z
    section = BeamSection(
        E=youngs_modulus, G=shear_modulus, rho=density, A=area, Iy=Iy, Iz=Iz, J=torsion_constant
    )
    return Beam(
        length,
        section,
        n_elements,
        formulation=formulation,
        rotary_inertia=rotary_inertia,
        damping_mass=damping_mass,
        damping_stiffness=damping_stiffness,
    )


def beam_body(name: str, beam: Beam, *, frames: int = 1, modes: int = 0, **markers):
    """The body of an example's beam: nodal on `frames` floating frames
    (:class:`jflex.mbs.FlexibleBody`), or reduced to its `modes` lowest normal modes
    (:class:`jflex.mbs.ModalBody`, one frame) where `modes` > 0; `markers` as both take."""
    if modes:
        if frames != 1:
            raise ValueError(
                f"body {name!r}: modes={modes} reduces the beam on one floating frame; "
                f"it cannot be combined with frames={frames}"
            )
        return mbs.ModalBody(name, beam, modes, **markers)
    return mbs.FlexibleBody(name, beam, frames=frames, **markers)
