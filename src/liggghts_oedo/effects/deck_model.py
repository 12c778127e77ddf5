"""The contact model of one deck as effects edit it: material tables and the pair style.

decks.context builds both from a case, each effect's deck hook edits them in place
(catalogue.EffectContext), and decks renders them. Types 1..n_classes are the size
classes, type n_classes + 1 the walls (ring and plates); tables are per type or per
type pair, SI.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class LinearStiffness:
    """hooke/stiffness per type pair: normal and tangential stiffness (N/m), their
    damping coefficients (1/s, multiplied by the effective mass in LIGGGHTS) and the
    effective mass (kg)."""
    kn: np.ndarray
    kt: np.ndarray
    gamman: np.ndarray
    gammat: np.ndarray
    meff: np.ndarray

    def tables(self) -> dict[str, np.ndarray]:
        """The four property/global tables LIGGGHTS reads, by their names."""
        return {"kn": self.kn, "kt": self.kt, "gamman": self.gamman, "gammat": self.gammat}


@dataclass(frozen=True)
class StiffBranch:
    """A branch of an effect's law stiffer than the baseline's (a linear unloading): its
    per-pair stiffness (N/m) and effective mass (kg) bound the critical time."""
    kn: np.ndarray
    meff: np.ndarray

    def critical_time(self) -> float:
        return float(np.sqrt(np.asarray(self.meff) / np.asarray(self.kn)).min())


@dataclass
class Materials:
    """The deck's material properties (LIGGGHTS property/global), with what the timestep
    needs to know of an effect's changes."""
    n_classes: int
    youngs_modulus: list[float]          # per type (Pa)
    poissons_ratio: list[float]          # per type
    restitution: np.ndarray              # per type pair
    friction: np.ndarray                 # per type pair
    # further properties an effect's law reads: LIGGGHTS name -> (style, value), style
    # "peratomtypepair" (a table), "peratomtype" (a list) or "scalar" (a text)
    extra: dict[str, tuple[str, object]] = field(default_factory=dict)
    linear: LinearStiffness | None = None     # the linear contact model's stiffness
    stiff_branch: StiffBranch | None = None   # an effect's branch stiffer than Hertz's
    # an effect's law whose stiffest branch is this many times the Hertz tangent
    # stiffness at the same overlap (EEPA's unloading: k2/k1); the critical time of the
    # Hertz contacts shrinks by its square root
    hertz_stiffening: float = 1.0
    # an effect that shrinks particles (crushing): the smallest radius it allows, as a
    # fraction of the original (the critical time scales with it)
    min_radius_factor: float = 1.0

    @property
    def n_types(self) -> int:
        return self.n_classes + 1

    @property
    def wall_type(self) -> int:
        """The walls' LIGGGHTS type (1-based)."""
        return self.n_types

    @property
    def class_moduli(self) -> list[float]:
        """Young's modulus of each size class (Pa)."""
        return list(self.youngs_modulus[:self.n_classes])

    def pair_table(self, value: float) -> np.ndarray:
        """A per-type-pair table of one value."""
        return np.full((self.n_types, self.n_types), float(value))


@dataclass
class ContactModel:
    """The pair style: LIGGGHTS' normal, tangential and rolling models, the model
    keywords, and a sentence the deck prints."""
    normal: str
    tangential: str
    description: str
    rolling: str = ""
    keywords: str = ""

    def pair_args(self, keywords: bool = True) -> str:
        """Model arguments of pair_style gran; ``keywords=False`` for fix wall/gran, which
        takes the model keywords (limitForce ...) only after its mesh list (LIGGGHTS 3.8:
        "Unknown argument or wrong keyword order: 'mesh'" otherwise)."""
        s = f"model {self.normal} tangential {self.tangential}"
        if self.rolling:
            s += f" rolling_friction {self.rolling}"
        if self.keywords and keywords:
            s += f" {self.keywords}"
        return s
