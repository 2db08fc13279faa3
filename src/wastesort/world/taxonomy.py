"""The one table that says what each garbage kind (and each prop) is made of and which bin it
belongs in.

kind → material → bin. Everything else (item generation, detector classes, bin routing, TACO
conversion) reads these tables rather than keeping its own copy.
"""

from __future__ import annotations

from enum import StrEnum

from wastesort.errors import ConfigError


class Material(StrEnum):
    PAPER = "paper"
    CARDBOARD = "cardboard"
    METAL = "metal"
    PLASTIC = "plastic"
    GLASS = "glass"
    OTHER = "other"


class Bin(StrEnum):
    PAPER = "paper"
    METAL = "metal"
    PLASTIC = "plastic"
    GLASS = "glass"
    RESIDUAL = "residual"


MATERIAL_BIN: dict[Material, Bin] = {
    Material.PAPER: Bin.PAPER,
    Material.CARDBOARD: Bin.PAPER,
    Material.METAL: Bin.METAL,
    Material.PLASTIC: Bin.PLASTIC,
    Material.GLASS: Bin.GLASS,
    Material.OTHER: Bin.RESIDUAL,
}

# Order is the detector's class order: never reorder, only append.
KIND_MATERIAL: dict[str, Material] = {
    "drink_can": Material.METAL,
    "food_can": Material.METAL,
    "aerosol_can": Material.METAL,
    "plastic_bottle": Material.PLASTIC,
    "glass_bottle": Material.GLASS,
    "glass_jar": Material.GLASS,
    "drink_carton": Material.CARDBOARD,
    "cardboard_box": Material.CARDBOARD,
    "crumpled_paper": Material.PAPER,
    "paper_cup": Material.PAPER,
    "plastic_cup": Material.PLASTIC,
    "plastic_bag": Material.PLASTIC,
}

KINDS: tuple[str, ...] = tuple(KIND_MATERIAL)

# Not waste: what the grasp bench stands before the robot to be taken by a rim, a wall or a
# handle (world/props.py). The simulator's masks name what they show, so a prop has a material;
# it is never one of the detector's classes, so props stay out of KINDS.
PROP_MATERIAL: dict[str, Material] = {
    "mug": Material.OTHER,  # ceramic: the residual bin
    "bucket": Material.PLASTIC,
    "open_box": Material.CARDBOARD,
}

PROPS: tuple[str, ...] = tuple(PROP_MATERIAL)

# RGB of each bin's body, after the common European colour code, so images are easy to read.
BIN_RGBA: dict[Bin, tuple[float, float, float, float]] = {
    Bin.PAPER: (0.15, 0.35, 0.8, 1.0),
    Bin.METAL: (0.55, 0.55, 0.6, 1.0),
    Bin.PLASTIC: (0.95, 0.8, 0.1, 1.0),
    Bin.GLASS: (0.1, 0.6, 0.25, 1.0),
    Bin.RESIDUAL: (0.2, 0.2, 0.2, 1.0),
}


def material_of(kind: str) -> Material:
    """The material of a waste kind or of a prop."""
    material = KIND_MATERIAL.get(kind) or PROP_MATERIAL.get(kind)
    if material is None:
        raise ConfigError("kind", f"unknown item kind {kind!r}; known: {', '.join(KINDS)}")
    return material


def bin_of(kind: str) -> Bin:
    return MATERIAL_BIN[material_of(kind)]


def parse_bin(name: str, field: str = "bin") -> Bin:
    try:
        return Bin(name)
    except ValueError:
        known = ", ".join(b.value for b in Bin)
        raise ConfigError(field, f"unknown bin {name!r}; known: {known}") from None
