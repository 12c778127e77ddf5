"""The effect catalogue: each physical effect is one unit.

An effect has parameters (units, bounds, default), a one-line statement of
what it models, the signature it leaves in an oedometer curve, and a way to
act: deck lines (rendered into the test deck), material changes, or a
post-processing step on the parsed curve. Absent from the case = off, and
"off" renders nothing.

The signature is also machine-checkable: ``signature_features`` maps curve
features (defined in :mod:`liggghts_oedo.effects.signatures`) to the
direction the effect moves them (+1 up, -1 down) against the same model
without it. A lab-minus-model residual of those features that points the same
way is what the effect can explain; :meth:`Effect.signature_score` says how
well a residual agrees (+1 fully, 0 no evidence, -1 contradicts).

An effect is one module of this package that defines ``EFFECT`` (see
:class:`EffectModule`); the package imports every such module, so adding an
effect is writing that module and nothing else.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol

from liggghts_oedo.effects.deck_model import ContactModel, Materials
from liggghts_oedo.effects.signatures import FEATURE_SCALES, FEATURES


@dataclass(frozen=True)
class Param:
    kind: str            # unit kind (units.py) or "float"
    default: float       # SI
    lo: float            # SI bounds used by calibration
    hi: float
    unit: str = ""       # display unit
    log_scale: bool = False
    doc: str = ""
    fit: bool = True     # False: a convention or numerical setting, not calibrated
    off: float | None = None   # the value at which the effect does nothing (SI), if any
    # bounds as multiples of the lab's peak stress when fitted against a lab (a
    # strength far below it collapses the specimen, far above it nothing happens:
    # only the band between says anything), kept inside lo..hi
    lab_bounds: tuple[float, float] | None = None

    def bounds_for(self, peak_stress: float | None) -> tuple[float, float]:
        """(lo, hi) to search against a lab loaded to ``peak_stress`` (Pa)."""
        if self.lab_bounds is None or not peak_stress or peak_stress <= 0:
            return self.lo, self.hi
        lo = min(max(self.lo, self.lab_bounds[0] * peak_stress), self.hi)
        hi = max(min(self.hi, self.lab_bounds[1] * peak_stress), self.lo)
        return (lo, hi) if lo < hi else (self.lo, self.hi)


@dataclass
class EffectContext:
    """What a deck hook may edit while one deck is built.

    ``materials`` and ``contact`` are the deck's material tables and pair style
    (deck_model; built by decks.context), edited in place; ``lines`` are deck lines
    rendered once after the model set-up, ``loop_lines`` lines run after every chunk
    of every stage (test deck only). ``geometry`` is the case's cell
    (case.geometry.Geometry; not imported here, the case floor lies above effects).
    """
    phase: str                  # "pack" or "test"
    materials: Materials
    contact: ContactModel
    lines: list[str]
    loop_lines: list[str]
    geometry: Any


# (ctx, case, params) -> None: edits the deck being built (``params``: the effect's SI values)
DeckHook = Callable[[EffectContext, Any, dict], None]
# (curve, case, params) -> curve: acts on the parsed curve of a finished run
PostprocessHook = Callable[[Any, Any, dict], Any]
# (case, params) -> stage texts ("load to 20 MPa"): a stress history run before the record
PreludeHook = Callable[[Any, dict], list]


@dataclass(frozen=True)
class Effect:
    """One physical effect. Hooks (either or both):

    - ``materials``: a :data:`DeckHook`, called for the test deck, and for the
      packing deck too when ``affects_packing``; it decides by ``ctx.phase``;
    - ``postprocess``: a :data:`PostprocessHook`, called on the parsed curve;
    - ``prelude``: a :data:`PreludeHook`, stages the deck runs after seating and before
      the case's own (the specimen's history before its record starts); the effect's
      postprocess cuts them from the curve (``Case.run_stages`` lists them all).

    ``engine_scripts``: files a rendered deck runs mid-run (``shell``); their bytes
    define a run as the templates do (they enter engine.simulation.templates_version).
    """
    name: str
    models: str                     # one line: what it models
    signature: str                  # what it leaves in a stress-strain curve
    parameters: dict = field(default_factory=dict)   # name -> Param
    needs_dem: bool = True          # False: acts on the parsed curve only
    affects_packing: bool = False   # True: the packing must be redone
    min_sizes: int = 1              # size classes a specimen needs for the effect to act
    materials: DeckHook | None = None
    postprocess: PostprocessHook | None = None
    prelude: PreludeHook | None = None
    # feature name (signatures.FEATURES) -> +1 / -1: direction against the baseline
    signature_features: dict = field(default_factory=dict)
    engine_scripts: tuple[Path, ...] = ()
    # effects that model one mechanism by different laws share a family (the name of
    # its first law): a diagnosis asked for one law tries them all (family_members)
    family: str = ""

    @property
    def moves_porosity(self) -> bool:
        """Its strength changes the initial porosity the record starts at (declared as a
        feature it moves): a fit matches the lab's porosity at each strength by the
        packing friction, as the baseline's does without it."""
        return "initial_porosity" in self.signature_features

    def fit_parameters(self) -> dict:
        """The parameters a calibration should vary (``fit=True``)."""
        return {k: p for k, p in self.parameters.items() if p.fit}

    def signature_score(self, residual: dict, scales: dict | None = None) -> float:
        """Agreement of a lab-minus-model feature residual with this signature.

        ``residual``: feature -> lab value minus model value (features missing
        or None are skipped). ``scales``: feature -> the size of a residual that
        counts as clear (e.g. the packing-to-packing scatter); default
        ``signatures.FEATURE_SCALES``. Each declared feature contributes
        direction * tanh(residual / scale); the score is their mean, in
        [-1, 1], and 0.0 when no declared feature can be checked.
        """
        terms = [math.tanh(x) for x in signed_misses(self.signature_features, residual, scales)]
        return sum(terms) / len(terms) if terms else 0.0

    def signature_z(self, residual: dict, scales: dict | None = None) -> float:
        """How far a lab-minus-model feature residual lies along this signature, in
        standard errors of noise alone: ``signature_z`` of its declared features."""
        return signature_z(self.signature_features, residual, scales)


def signed_misses(features: dict, residual: dict, scales: dict | None = None) -> list:
    """direction x residual / scale for each of the ``features`` (feature -> +1 / -1) the
    residual shows (None and non-finite skipped); ``scales`` default
    ``signatures.FEATURE_SCALES``."""
    scales = {**FEATURE_SCALES, **(scales or {})}
    return [direction * r / scales[feat] for feat, direction in features.items()
            if (r := residual.get(feat)) is not None and math.isfinite(r)]


def signature_z(features: dict, residual: dict, scales: dict | None = None) -> float:
    """sum(direction x residual / (sqrt 2 x scale)) / sqrt(n) over the ``features``
    (feature -> +1 / -1) the residual shows: standard normal under noise alone when each
    scale is the feature's packing-to-packing standard deviation, since lab and model are
    each one packing (their difference has sqrt 2 times its scatter). 0.0 when no feature
    can be checked; negative where the lab goes against the signature."""
    terms = signed_misses(features, residual, scales)
    return sum(terms) / math.sqrt(2.0 * len(terms)) if terms else 0.0


class EffectModule(Protocol):
    """What a module of this package provides to be an effect: ``EFFECT``, its
    :class:`Effect`, registered (``EFFECT = register(Effect(...))``)."""
    EFFECT: Effect


CATALOGUE: dict[str, Effect] = {}


def register(effect: Effect) -> Effect:
    unknown = set(effect.signature_features) - set(FEATURES)
    if unknown:
        raise ValueError(f"effect {effect.name}: unknown signature features {sorted(unknown)}; "
                         f"known: {', '.join(FEATURES)}")
    CATALOGUE[effect.name] = effect
    return effect


def family_of(name: str) -> str:
    """The family of a catalogue effect (its own name when it has none); a name outside
    the catalogue (a pair "A+B", "none") is its own family."""
    eff = CATALOGUE.get(name)
    return (eff.family or eff.name) if eff is not None else name


def family_members(name: str) -> list[str]:
    """Every catalogue effect of the family of ``name``, ``name`` first."""
    fam = family_of(name)
    return [name] + [n for n in CATALOGUE if n != name and family_of(n) == fam]


def with_gauge_strain(curve, extra):
    """The curve with ``extra`` axial strain the gauge reads beside the specimen's (the
    frame, the bedding): the specimen's own strain kept as ``specimen_axial_strain``."""
    curve = curve.copy()
    if "specimen_axial_strain" not in curve:
        curve["specimen_axial_strain"] = curve["axial_strain"]
    curve["axial_strain"] = curve["axial_strain"] + extra
    return curve


def packing_relevant(effects: dict) -> dict:
    return {k: v for k, v in sorted(effects.items())
            if k in CATALOGUE and CATALOGUE[k].affects_packing}
