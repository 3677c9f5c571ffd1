"""Structural materials as data (SI units).

Values are typical handbook minimums (ASM / MatWeb data sheets for the tempers named); the
yield strength is what the safety factors are computed against.
"""

from dataclasses import dataclass


@dataclass(frozen=True)
class Material:
    """An isotropic structural material.

    Attributes
    ----------
    name : str
        Key used in design files (e.g. ``aluminium_6061_t6``).
    density : float
        kg/m^3.
    yield_strength : float
        Tensile yield strength, Pa.
    ultimate_strength : float
        Tensile ultimate strength, Pa.
    elastic_modulus : float
        Young's modulus, Pa.
    """

    name: str
    density: float
    yield_strength: float
    ultimate_strength: float
    elastic_modulus: float


MATERIALS = {
    m.name: m
    for m in (
        Material('aluminium_6061_t6', 2700.0, 276e6, 310e6, 68.9e9),
        Material('aluminium_5052_h32', 2680.0, 193e6, 228e6, 70.3e9),
        Material('aluminium_6082_t6', 2700.0, 260e6, 310e6, 70.0e9),
        Material('aluminium_7075_t6', 2810.0, 503e6, 572e6, 71.7e9),
        Material('steel_s235', 7850.0, 235e6, 360e6, 210e9),
        Material('steel_c45', 7850.0, 340e6, 620e6, 210e9),
        Material('stainless_304', 8000.0, 215e6, 505e6, 193e9),
    )
}


def material(name):
    """Return the :class:`Material` called ``name``; ``KeyError`` names the known ones."""
    try:
        return MATERIALS[name]
    except KeyError:
        raise KeyError(
            f"unknown material {name!r} (known: {', '.join(sorted(MATERIALS))})") from None
