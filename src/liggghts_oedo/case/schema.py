"""The case file: a validated description of specimen, materials, packing and test.

A case file is TOML with quantities written with their units ("25 GPa"). It is
read into a :class:`Case`, whose ``values`` are plain SI numbers keyed by dotted
names (``particle.youngs_modulus``). Every error names the file and the key.
"""
from __future__ import annotations

import copy
import difflib
import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomllib

from liggghts_oedo.case.geometry import geometry
from liggghts_oedo.core.errors import CaseError
from liggghts_oedo.core.psd import PSD
from liggghts_oedo.core.units import SI_UNIT, UnitError, to_si, ureg
from liggghts_oedo.effects import CATALOGUE, packing_relevant

# --------------------------------------------------------------------------
# Schema: section -> key -> Field. "kind" is a unit kind (see units.py) or one
# of: str, int, float, fraction, choice, stages, length_list, float_list, bool.

@dataclass(frozen=True)
class Field:
    kind: str
    default: Any = None          # in file notation ("25 GPa"); None = optional/derived
    required: bool = False
    doc: str = ""
    choices: tuple = ()
    bounds: tuple = (None, None)  # SI bounds, inclusive


F = Field
# A plate faster than this is far from quasi-static in any cell (rate-check tests speeds
# up to 1 m/s); the strain-rate bound is that speed over a 5 mm specimen.
MAX_PLATE_SPEED = 5.0
MAX_STRAIN_RATE = 1000.0
MIN_FILL_LAYERS = 2          # a specimen at least this many of its largest grains high
SCHEMA: dict[str, dict[str, Field]] = {
    "case": {
        "name": F("str", required=True, doc="short identifier, used for results/<name>/"),
        "description": F("str", "", doc="free text"),
    },
    "specimen": {
        "cell_diameter": F("length", required=True, doc="inner diameter of the ring",
                           bounds=(1e-4, 10.0)),
        "cell_height": F("length", None, doc="ring height (default: 2.5 x fill height, and "
                                                  "above the insertion cloud)"),
        "fill_height": F("length", None, doc="target settled height; or give particle_count"),
        "particle_count": F("int", None, doc="number of particles; or give fill_height",
                            bounds=(10, 50_000_000)),
    },
    "psd": {
        "sizes": F("length_list", required=True, doc="diameter of each size class"),
        "mass_fractions": F("float_list", required=True, doc="mass fraction of each class, sum 1"),
    },
    "particle": {
        "density": F("density", required=True, bounds=(100.0, 30000.0)),
        "youngs_modulus": F("pressure", required=True, bounds=(5e6, 1e13)),
        "poisson_ratio": F("float", 0.2, bounds=(0.0, 0.499)),
        "friction": F("float", 0.5, doc="particle-particle sliding friction", bounds=(0.0, 10.0)),
        "restitution": F("float", 0.5, doc="coefficient of restitution (sets the damping)",
                         bounds=(0.01, 1.0)),
    },
    "wall": {
        "youngs_modulus": F("pressure", None, doc="default: the particle modulus",
                            bounds=(5e6, 1e13)),
        "poisson_ratio": F("float", None, doc="default: the particle Poisson's ratio",
                           bounds=(0.0, 0.499)),
        "friction": F("float", 0.0, doc="particle-wall friction (ring and plates)",
                      bounds=(0.0, 10.0)),
    },
    "contact": {
        "model": F("choice", "hertz", choices=("hertz", "linear"),
                   doc="hertz: gran hertz/history; linear: hooke/stiffness from E* and kappa*"),
        "effective_modulus": F("pressure", None, doc="linear model: E* (study eq. 15)",
                               bounds=(1e5, 1e13)),
        "stiffness_ratio": F("float", 2.0, doc="linear model: kappa* = kn/ks (study eq. 16)",
                             bounds=(0.1, 100.0)),
    },
    "packing": {
        "friction": F("float", 0.2, doc="particle friction while packing (the study's mu_CA)",
                      bounds=(0.0, 10.0)),
        "youngs_modulus": F("pressure", "100 MPa", doc="soft modulus while packing",
                            bounds=(5e6, 1e13)),
        "seed": F("int", 10007, doc="random seed of the insertion (a prime > 10000 is best)",
                  bounds=(10000, 2**31 - 1)),
        "settle_kinetic_ratio": F("float", 1e-6,
                                  doc="settled when translational kinetic energy per particle < this x m g d",
                                  bounds=(1e-14, 1.0)),
        "max_settle_time": F("time", "1.5 s", doc="fail if not settled by then"),
        "insertion_volume_fraction": F("float", 0.25, bounds=(0.01, 0.45),
                                       doc="solid fraction of the random insertion cloud"),
    },
    "test": {
        "seating_stress": F("pressure", "50 kPa",
                            doc="strain origin, initial height and porosity are taken here",
                            bounds=(0.0, 1e9)),
        "plate_speed": F("velocity", None, bounds=(1e-6, MAX_PLATE_SPEED),
                         doc="top-plate speed; or give strain_rate (default: strain rate 8 /s)"),
        "strain_rate": F("rate", None, bounds=(1e-6, MAX_STRAIN_RATE),
                         doc="axial strain rate (default 8 /s, the study's); plate speed = "
                             "rate x estimated fill height"),
        "stages": F("stages", ["load to 20 MPa"],
                    doc='e.g. ["load to 10 MPa", "unload to 1 MPa", "load to strain 0.03"]'),
        "output_strain_interval": F("float", 1e-4, doc="axial strain between output rows",
                                    bounds=(1e-7, 0.05)),
        "snapshots": F("int", 12, doc="particle snapshots along the test (porosity window)",
                       bounds=(2, 10000)),
        "max_strain": F("float", 0.3, doc="a stage not reached by this strain fails",
                        bounds=(1e-4, 0.9)),
    },
    "timestep": {
        "value": F("time", None, doc="fixed timestep of the test (default: derived)"),
        "safety_factor": F("float", 0.15, doc="fraction of the critical (Rayleigh) time",
                           bounds=(1e-3, 0.5)),
    },
    "analysis": {
        "window_margin": F("float", 2.0,
                           doc="measurement cylinder keeps this many largest diameters "
                               "away from ring and plates", bounds=(0.0, 50.0)),
        "kozeny_carman_constant": F("float", 5.0, bounds=(0.1, 100.0)),
        "modulus_stress_range": F("pressure_pair", ["2 MPa", "10 MPa"],
                                  doc="stress range of the secant constrained modulus"),
    },
}

# 1/s: the study's 200 mm/s on its 25 mm high specimen. The default is a strain rate, not a
# speed: whether a test is quasi-static goes by its inertial number, strain rate x d x
# sqrt(rho / p), so 200 mm/s on a 5 mm specimen is a test 5 times faster than the study's.
DEFAULT_STRAIN_RATE = 8.0

# Keys that exclude each other: setting one clears the other.
EXCLUSIVE = {"test.plate_speed": "test.strain_rate", "test.strain_rate": "test.plate_speed",
             "specimen.fill_height": "specimen.particle_count",
             "specimen.particle_count": "specimen.fill_height"}

ALIASES = {  # short names used by calibrate/sweep --param
    "youngs_modulus": "particle.youngs_modulus",
    "friction": "particle.friction",
    "poisson_ratio": "particle.poisson_ratio",
    "restitution": "particle.restitution",
    "packing_friction": "packing.friction",
    "wall_friction": "wall.friction",
    "effective_modulus": "contact.effective_modulus",
    "stiffness_ratio": "contact.stiffness_ratio",
    "plate_speed": "test.plate_speed",
    "seed": "packing.seed",
}

# Keys that define the packing: a change in any other key reuses the packing.
PACKING_KEYS = ("specimen.", "psd.", "particle.density", "particle.poisson_ratio",
                "particle.restitution", "wall.friction", "wall.poisson_ratio", "packing.",
                "timestep.safety_factor")

STAGE_RE = re.compile(
    r"^\s*(load|unload)\s+to\s+(?:(strain)\s+([-+0-9.eE]+)\s*(%?)|(.+))\s*$", re.I)


@dataclass(frozen=True)
class Stage:
    direction: str          # "load" (plate down) or "unload" (plate up)
    target: float           # Pa for stress targets, dimensionless for strain
    kind: str               # "stress" or "strain"

    def label(self) -> str:
        t = f"{self.target/1e6:g} MPa" if self.kind == "stress" else f"strain {self.target:g}"
        return f"{self.direction} to {t}"


def parse_stage(text: str) -> Stage:
    if isinstance(text, (list, tuple)) and len(text) == 2:   # ["load", 10] in MPa
        unit = "" if isinstance(text[1], str) else " MPa"    # ["load", "10 MPa"] as given
        text = f"{text[0]} to {text[1]}{unit}"
    if not isinstance(text, str):
        raise ValueError(f"stage {text!r} is not a string like \"load to 10 MPa\"")
    m = STAGE_RE.match(text)
    if not m:
        raise ValueError(f"cannot read stage {text!r}; write \"load to 10 MPa\", "
                         "\"unload to 1 MPa\" or \"load to strain 0.02\"")
    direction = m.group(1).lower()
    if m.group(2):
        value = float(m.group(3)) / (100.0 if m.group(4) else 1.0)
        if not 0 < value < 0.9:
            raise ValueError(f"stage {text!r}: strain target must be in (0, 0.9)")
        return Stage(direction, value, "strain")
    value = to_si(m.group(5), "pressure")
    if value < 0:
        raise ValueError(f"stage {text!r}: stress target must be >= 0")
    return Stage(direction, value, "stress")


def read_text_file(path: Path) -> str:
    """A text input (case file) as UTF-8, a byte-order mark allowed; a file in another
    encoding, or a binary one, is a CaseError that says so."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise CaseError(path, "", f"cannot be read: {exc.strerror}") from None
    if b"\0" in raw:
        raise CaseError(path, "", "is a binary file, not a TOML case file")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise CaseError(path, "", f"is not UTF-8 text (byte 0x{raw[exc.start]:02x} on line "
                        f"{line}); save it as UTF-8, e.g. `iconv -f latin1 -t utf-8`") from None


NAME_RE = re.compile(r"^[^./\\\x00-\x1f][^/\\\x00-\x1f]{0,199}$")


def check_file_name(name: str, file, key: str) -> str:
    """A case name becomes a folder name (results/<name>/): one plain path component,
    not hidden, no separators or control characters."""
    if not NAME_RE.match(name):
        raise CaseError(file, key, f"{name!r} is not usable as a folder name (results/<name>/): "
                        "write a non-empty name without '/', '\\' or control characters that "
                        "does not start with '.', e.g. \"uniform_0p7mm_hertz\"")
    return name


def _closest(name: str, valid) -> str:
    close = difflib.get_close_matches(name, list(valid), n=3, cutoff=0.5)
    hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    return f"{hint} Valid keys: {', '.join(sorted(valid))}."


def _convert(f: Field, raw, file, key):
    def fail(msg):
        raise CaseError(file, key, msg)
    try:
        if f.kind in ("str",):
            if not isinstance(raw, str):
                fail(f"must be a string, got {raw!r}")
            return raw
        if f.kind == "choice":
            if raw not in f.choices:
                fail(f"{raw!r} is not valid; choose one of {', '.join(f.choices)}" +
                     _closest(str(raw), f.choices).split(" Valid")[0])
            return raw
        if f.kind == "int":
            if isinstance(raw, float) and raw.is_integer():   # 20011.0 from a command line
                raw = int(raw)
            if isinstance(raw, bool) or not isinstance(raw, int):
                fail(f"must be a whole number, got {raw!r}")
            value = int(raw)
        elif f.kind in ("float", "fraction"):
            if isinstance(raw, bool) or not isinstance(raw, (int, float)):
                fail(f"must be a plain number (no unit), got {raw!r}")
            value = float(raw)
        elif f.kind == "length_list":
            if not isinstance(raw, list) or not raw:
                fail(f'must be a non-empty list like ["0.5 mm", "2 mm"], got {raw!r}')
            return [to_si(v, "length") for v in raw]
        elif f.kind == "float_list":
            if not isinstance(raw, list) or not raw or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) for v in raw):
                fail(f"must be a non-empty list of numbers like [0.5, 0.5], got {raw!r}")
            return [float(v) for v in raw]
        elif f.kind == "pressure_pair":
            if not isinstance(raw, list) or len(raw) != 2:
                fail(f'must be two stresses like ["2 MPa", "10 MPa"], got {raw!r}')
            lo, hi = (to_si(v, "pressure") for v in raw)
            if not 0 <= lo < hi:
                fail(f"needs 0 <= low < high, got {raw!r}")
            return [lo, hi]
        elif f.kind == "stages":
            if not isinstance(raw, list) or not raw:
                fail('must be a non-empty list like ["load to 10 MPa", "unload to 1 MPa"]')
            return [parse_stage(s).__dict__ for s in raw]
        else:
            value = to_si(raw, f.kind)
    except (UnitError, ValueError) as exc:
        if isinstance(exc, CaseError):
            raise
        fail(str(exc))
    return _in_bounds(f, raw, value, file, key)


def _in_bounds(f: Field, raw, value: float, file, key) -> float:
    lo, hi = f.bounds
    if value != value or (lo is not None and value < lo) or (hi is not None and value > hi):
        unit = SI_UNIT.get(f.kind, "SI units")
        shown = f"{raw:~P}" if hasattr(raw, "magnitude") else repr(raw)
        raise CaseError(file, key, f"{shown} is out of range; valid: "
                        f"{lo if lo is not None else '-inf'} .. "
                        f"{hi if hi is not None else 'inf'} ({unit})")
    return value


def flat_defaults() -> dict:
    return {f"{s}.{k}": f for s, keys in SCHEMA.items() for k, f in keys.items()}


@dataclass
class Case:
    """A validated case: ``values`` holds SI numbers under dotted keys."""
    values: dict
    source: str = "<memory>"
    effects: dict = field(default_factory=dict)   # effect name -> {param: SI value}

    # ---- construction -------------------------------------------------
    @classmethod
    def load(cls, path) -> "Case":
        path = Path(path)
        if path.is_dir():
            path = path / "case.toml"
        if not path.exists():
            raise CaseError(path, "", "no such case file")
        try:
            data = tomllib.loads(read_text_file(path))
        except tomllib.TOMLDecodeError as exc:
            raise CaseError(path, "", f"not valid TOML: {exc}") from None
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data: dict, source: str = "<memory>") -> "Case":
        data = copy.deepcopy(data)
        # top-level name/description may sit at the top or in [case]
        top = {k: data.pop(k) for k in list(data) if not isinstance(data[k], dict)}
        data.setdefault("case", {}).update(top)
        effects_raw = data.pop("effects", {})
        for section in data:
            if section not in SCHEMA:
                raise CaseError(source, section, "unknown section." +
                                _closest(section, list(SCHEMA) + ["effects"]))
        values = {}
        name = data["case"].get("name")
        if isinstance(name, str):
            check_file_name(name, source, "name")
        for section, keys in SCHEMA.items():
            given = data.get(section, {})
            if not isinstance(given, dict):
                raise CaseError(source, section, "must be a table")
            for k in given:
                if k not in keys:
                    raise CaseError(source, f"{section}.{k}", "unknown key." + _closest(k, keys))
            for k, f in keys.items():
                key = f"{section}.{k}"
                if k in given:
                    values[key] = _convert(f, given[k], source, key)
                elif f.required:
                    raise CaseError(source, key, f"is required ({f.doc or f.kind})")
                elif f.default is not None:
                    values[key] = _convert(f, f.default, source, key)
                else:
                    values[key] = None
        case = cls(values=values, source=source)
        case.effects = _validate_effects(effects_raw, source)
        case._check_consistency()
        return case

    def _check_consistency(self):
        v, src = self.values, self.source
        try:
            PSD(tuple(v["psd.sizes"]), tuple(v["psd.mass_fractions"]))
        except ValueError as exc:
            key = "psd.mass_fractions" if "fraction" in str(exc) else "psd.sizes"
            if len(v["psd.sizes"]) != len(v["psd.mass_fractions"]):
                key = "psd"
            raise CaseError(src, key, str(exc)) from None
        if (v["specimen.fill_height"] is None) == (v["specimen.particle_count"] is None):
            raise CaseError(src, "specimen", "give exactly one of fill_height and particle_count")
        dmax = max(v["psd.sizes"])
        if v["specimen.cell_diameter"] < 4 * dmax:
            raise CaseError(src, "specimen.cell_diameter",
                            f"{v['specimen.cell_diameter']*1e3:g} mm is narrower than 4 "
                            f"particle diameters ({4*dmax*1e3:g} mm); a ring that narrow "
                            "is no oedometer")
        if v["contact.model"] == "linear" and v["contact.effective_modulus"] is None:
            raise CaseError(src, "contact.effective_modulus",
                            'model "linear" needs the effective modulus E*, e.g. "1.9 GPa"')
        if v["contact.model"] == "hertz" and self.effects.get("size_dependent_stiffness") is None:
            pass
        ch, fh = v["specimen.cell_height"], v["specimen.fill_height"]
        if fh is not None and fh < MIN_FILL_LAYERS * dmax:
            raise CaseError(src, "specimen.fill_height",
                            f"{fh*1e3:g} mm is less than {MIN_FILL_LAYERS} of the largest grains "
                            f"({MIN_FILL_LAYERS*dmax*1e3:g} mm): no specimen to compress; give "
                            f"at least {MIN_FILL_LAYERS*dmax*1e3:g} mm, or a particle_count")
        if ch is not None and fh is not None and ch < 1.2 * fh:
            raise CaseError(src, "specimen.cell_height",
                            "must be at least 1.2 x fill_height to leave room for the plate")
        if v["test.plate_speed"] is not None and v["test.strain_rate"] is not None:
            raise CaseError(src, "test", "give plate_speed or strain_rate, not both")
        stages = self.stages
        if stages[0].direction != "load":
            raise CaseError(src, "test.stages", "the first stage must be a load stage")
        seat = v["test.seating_stress"]
        first = stages[0]
        if first.kind == "stress" and first.target <= seat:
            raise CaseError(src, "test.stages",
                            f"the first load target ({first.target/1e6:g} MPa) must exceed "
                            f"the seating stress ({seat/1e6:g} MPa)")
        for i, (a, b) in enumerate(zip(stages, stages[1:]), start=2):
            if a.kind == b.kind == "stress":
                if b.direction == "load" and b.target <= a.target and a.direction == "load":
                    raise CaseError(src, "test.stages",
                                    f"stage {i} ({b.label()}) loads to less than stage {i-1}")
                if b.direction == "unload" and b.target >= a.target:
                    raise CaseError(src, "test.stages",
                                    f"stage {i} ({b.label()}) must unload below {a.label()}")

    # ---- access -------------------------------------------------------
    def __getitem__(self, key):
        return self.values[key]

    @property
    def name(self) -> str:
        return self.values["case.name"]

    @property
    def psd(self) -> PSD:
        return PSD(tuple(self.values["psd.sizes"]), tuple(self.values["psd.mass_fractions"]))

    @property
    def stages(self) -> list[Stage]:
        """The stages of the record (what a lab curve of this test shows)."""
        return [Stage(**s) for s in self.values["test.stages"]]

    @property
    def prelude_stages(self) -> list[Stage]:
        """The stages the effects run before the record (Effect.prelude), in order."""
        out = []
        for name, params in self.effects.items():
            eff = CATALOGUE.get(name)
            if eff is not None and eff.prelude is not None:
                out += [parse_stage(t) for t in eff.prelude(self, params)]
        return out

    @property
    def run_stages(self) -> list[Stage]:
        """The stages the deck runs after seating: the effects' prelude, then the record's."""
        return self.prelude_stages + self.stages

    @property
    def plate_speed(self) -> float:
        """Top-plate speed (m/s): given, or the strain rate (given, else
        DEFAULT_STRAIN_RATE) x the estimated fill height."""
        v = self.values
        if v["test.plate_speed"] is not None:
            return v["test.plate_speed"]
        rate = v["test.strain_rate"] if v["test.strain_rate"] is not None else DEFAULT_STRAIN_RATE
        return rate * geometry(self).fill_height_estimate

    def wall_value(self, key: str) -> float:
        """Wall property, defaulting to the particle's (the documented default)."""
        v = self.values[f"wall.{key}"]
        return self.values[f"particle.{key}"] if v is None else v

    # ---- variation ----------------------------------------------------
    def resolve_key(self, key: str) -> str:
        key = ALIASES.get(key, key)
        if key.startswith("effects."):
            _, eff, par = (key.split(".") + ["", ""])[:3]
            if eff not in CATALOGUE or par not in CATALOGUE[eff].parameters:
                raise CaseError(self.source, key, "unknown effect parameter." + _closest(
                    key, [f"effects.{e}.{p}" for e, x in CATALOGUE.items() for p in x.parameters]))
            return key
        if key not in self.values:
            numeric = [k for k, f in flat_defaults().items()
                       if f.kind not in ("str", "choice", "stages", "length_list",
                                         "float_list", "pressure_pair")]
            raise CaseError(self.source, key, "is not a case key." +
                            _closest(key, numeric + list(ALIASES)))
        return key

    def get(self, key: str):
        key = self.resolve_key(key)
        if key.startswith("effects."):
            _, eff, par = key.split(".")
            return self.effects.get(eff, {}).get(par)
        return self.values[key]

    def with_values(self, changes: dict) -> "Case":
        """A copy with some values replaced (SI numbers, or strings with units)."""
        new = Case(values=dict(self.values), source=self.source,
                   effects=copy.deepcopy(self.effects))
        for key, value in changes.items():
            key = self.resolve_key(key)
            if key.startswith("effects."):
                _, eff, par = key.split(".")
                new.effects.setdefault(eff, {})[par] = _effect_value(eff, par, value, self.source,
                                                                     si_numbers=True)
                continue
            f = flat_defaults()[key]
            if key in EXCLUSIVE and value is not None:
                new.values[EXCLUSIVE[key]] = None
            if not isinstance(value, (int, float)) or isinstance(value, bool) or f.kind in (
                    "int", "stages", "choice", "str", "length_list", "float_list", "pressure_pair"):
                new.values[key] = _convert(f, value, self.source, key)
            else:   # an SI number: the same bounds as in a file
                new.values[key] = _in_bounds(f, value, float(value), self.source, key)
        new._check_consistency()
        return new

    def with_effect(self, name: str, params: dict | None = None) -> "Case":
        if name not in CATALOGUE:
            raise CaseError(self.source, f"effects.{name}", "unknown effect." +
                            _closest(name, CATALOGUE))
        new = Case(values=dict(self.values), source=self.source,
                   effects=copy.deepcopy(self.effects))
        eff = CATALOGUE[name]
        merged = {p: spec.default for p, spec in eff.parameters.items()}
        merged.update(new.effects.get(name, {}))
        for p, v in (params or {}).items():
            if p not in eff.parameters:
                raise CaseError(self.source, f"effects.{name}.{p}", "unknown parameter." +
                                _closest(p, eff.parameters))
            merged[p] = _effect_value(name, p, v, self.source, si_numbers=True)
        new.effects[name] = merged
        return new

    # ---- identity -----------------------------------------------------
    def definition(self) -> dict:
        """Everything that defines the run, in SI, JSON-ready (name excluded)."""
        d = {k: v for k, v in self.values.items() if not k.startswith("case.")}
        d["effects"] = {k: self.effects[k] for k in sorted(self.effects)}
        return d

    def packing_definition(self) -> dict:
        d = {k: v for k, v in self.values.items() if k.startswith(PACKING_KEYS)}
        d["particle.youngs_modulus_for_timestep"] = None  # packing uses its own modulus
        d["effects"] = packing_relevant(self.effects)
        return d

    def to_toml(self) -> str:
        """Write the case back as TOML with units (readable, round-trips)."""
        return dump_toml(self)


def _validate_effects(raw: dict, source) -> dict:
    if not raw:
        return {}
    if not isinstance(raw, dict):
        raise CaseError(source, "effects", "must be a table of effect tables")
    out = {}
    for name, params in raw.items():
        if name not in CATALOGUE:
            raise CaseError(source, f"effects.{name}", "unknown effect." + _closest(name, CATALOGUE))
        eff = CATALOGUE[name]
        params = params or {}
        for p in params:
            if p not in eff.parameters:
                raise CaseError(source, f"effects.{name}.{p}", "unknown parameter." +
                                _closest(p, eff.parameters))
        vals = {p: spec.default for p, spec in eff.parameters.items()}
        for p, v in params.items():
            vals[p] = _effect_value(name, p, v, source)
        out[name] = vals
    return out


def _effect_value(eff_name, par, value, source, si_numbers=False):
    """An effect parameter in SI, bounds-checked. Case files write units out;
    ``si_numbers`` (with_values, with_effect) also takes a bare number as SI."""
    spec = CATALOGUE[eff_name].parameters[par]
    key = f"effects.{eff_name}.{par}"
    try:
        if spec.kind == "float" or (si_numbers and isinstance(value, (int, float))
                                    and not isinstance(value, bool)):
            v = float(value)
        else:
            v = to_si(value, spec.kind)
    except (UnitError, ValueError) as exc:
        raise CaseError(source, key, str(exc)) from None
    if not spec.lo <= v <= spec.hi:
        raise CaseError(source, key, f"{value!r} out of range [{spec.lo:g}, {spec.hi:g}] "
                        f"({spec.unit})")
    return v


def stable_hash(obj) -> str:
    text = json.dumps(obj, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


_DISPLAY = {"length": "mm", "pressure": "MPa", "density": "kg/m^3", "velocity": "mm/s",
            "time": "s", "energy": "J", "rate": "1/s"}


def _fmt_value(f: Field, v):
    if f.kind in _DISPLAY:
        unit = _DISPLAY[f.kind]
        if f.kind == "pressure" and abs(v) >= 1e9:
            unit = "GPa"
        mag = ureg.Quantity(v, SI_UNIT[f.kind]).to(unit).magnitude
        return json.dumps(f"{mag:.10g} {unit}")
    if f.kind == "length_list":
        return "[" + ", ".join(json.dumps(f"{x*1e3:.10g} mm") for x in v) + "]"
    if f.kind == "pressure_pair":
        return "[" + ", ".join(json.dumps(f"{x/1e6:.10g} MPa") for x in v) + "]"
    if f.kind == "stages":
        return "[" + ", ".join(json.dumps(Stage(**s).label()) for s in v) + "]"
    if f.kind == "float_list":
        return "[" + ", ".join(f"{x:.10g}" for x in v) + "]"
    if f.kind in ("str", "choice"):
        return json.dumps(v)
    if f.kind == "int":
        return str(int(v))
    return f"{v:.10g}"


def dump_toml(case: Case) -> str:
    lines = [f"name = {json.dumps(case.name)}"]
    if case.values.get("case.description"):
        lines.append(f"description = {json.dumps(case.values['case.description'])}")
    for section, keys in SCHEMA.items():
        if section == "case":
            continue
        lines.append(f"\n[{section}]")
        for k, f in keys.items():
            v = case.values[f"{section}.{k}"]
            if v is not None:
                lines.append(f"{k} = {_fmt_value(f, v)}")
    if case.effects:
        for name, params in case.effects.items():
            lines.append(f"\n[effects.{name}]")
            for p, v in params.items():
                spec = CATALOGUE[name].parameters[p]
                if spec.kind == "float":
                    lines.append(f"{p} = {v:.10g}")
                else:
                    lines.append(f"{p} = {_fmt_value(Field(spec.kind), v)}")
    return "\n".join(lines) + "\n"
