"""Lab oedometer tests in: a folder with curve.csv and meta.json, validated.

A lab folder holds

- ``curve.csv``: rows in test order (loading, unloading and reloading all
  included); columns ``axial_strain`` (dimensionless, from the seating point)
  and ``axial_stress_MPa``; optional ``bottom_stress_MPa``, ``porosity`` (or
  ``void_ratio``) and ``lateral_stress_MPa`` (the ring's radial stress, for K0).
  Other columns are ignored. Comma, semicolon or tab separated (a decimal comma
  with the latter two).
- ``meta.json``::

    {"specimen": {"diameter_mm": 6, "height_mm": 5.8, "initial_porosity": 0.454},
     "particles": {"sizes_mm": [0.7], "fractions": [1.0], "density_kg_m3": 2023,
                   "poisson_ratio": 0.2, "friction": 0.5},
     "test": {"type": "oedometer", "loading_rate_mm_s": 0.2, "seating_stress_kPa": 50,
              "stages": [["load", 5], ["unload", 1], ["load", 10]]},
     "columns": {"axial_strain": "1", "axial_stress_MPa": "MPa"}}

  Stage targets are in MPa. ``columns`` gives the unit of each column
  ("1" or "-" dimensionless, "%" percent, for the strain and the porosity; "MPa",
  "kPa", "Pa", "GPa" for the stresses, the bottom and lateral ones in the axial
  stress's unit unless declared).

A plain CSV without meta.json is read with column names and units given by
the caller (the command line's ``--strain-column``, ``--stress-unit``...);
its stages are then found from the stress reversals.

Nothing is converted silently: a strain column that looks like percent or a
stress column that looks like kPa, while declared otherwise, is an error that
names the file, the row and the column, and says how to declare the unit
(:mod:`.checks`); the stages and branches are :mod:`.stages`.
"""
from __future__ import annotations

import copy
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from liggghts_oedo.case.schema import (
    Case,
    _closest,
    check_file_name,
    flat_defaults,
    parse_stage,
)
from liggghts_oedo.core.columns import LATERAL, STRAIN, STRESS, branch_ranges  # noqa: F401
from liggghts_oedo.core.errors import LabDataError
from liggghts_oedo.core.psd import PSD
from liggghts_oedo.core.units import SI_UNIT, ureg
from liggghts_oedo.lab.checks import (
    SIDE_STRESSES,
    check_other_columns,
    check_seating,
    check_strain,
    check_stress,
    fail_at,
    porosity_warnings,
    start_warnings,
    strain_warnings,
    without_repeats,
)
from liggghts_oedo.lab.stages import (  # noqa: F401 (stages_from_reversals: the lab's API)
    branch_names,
    order_warnings,
    split_stages,
    stages_from_reversals,
)

OPTIONAL = ("bottom_stress_MPa", "porosity", "void_ratio", LATERAL)

STRAIN_UNITS = {"1": 1.0, "-": 1.0, "": 1.0, "dimensionless": 1.0, "fraction": 1.0,
                "%": 0.01, "percent": 0.01, "pct": 0.01, "permil": 1e-3, "‰": 1e-3}
DIMENSIONLESS = {k: v for k, v in STRAIN_UNITS.items() if v == 1.0}
STRESS_UNITS = {"MPa": 1.0, "kPa": 1e-3, "Pa": 1e-6, "GPa": 1e3, "N/mm2": 1.0,
                "N/mm^2": 1.0, "bar": 0.1, "psi": 6.894757e-3}

DEFAULT_SEATING_KPA = 50.0
DEFAULT_POROSITY = 0.40      # a representative cell's porosity when the lab states none

# The keys meta.json may hold, by section ("columns" maps the CSV's own column names).
META_KEYS = {
    "specimen": ("diameter_mm", "height_mm", "initial_porosity"),
    "particles": ("sizes_mm", "fractions", "density_kg_m3", "poisson_ratio", "friction",
                  "youngs_modulus_GPa"),
    "test": ("type", "loading_rate_mm_s", "seating_stress_kPa", "stages"),
    "columns": None,
}


@dataclass
class LabTest:
    """A validated lab oedometer test. Curve stresses in MPa, strain dimensionless."""
    name: str
    curve: pd.DataFrame            # axial_strain, axial_stress_MPa, [...], stage, branch
    stages: list                   # list of Stage (stress targets, Pa)
    path: Path | None = None
    specimen: dict = field(default_factory=dict)    # diameter_m, height_m, initial_porosity
    particles: dict = field(default_factory=dict)   # sizes_m, fractions, density, ...
    test: dict = field(default_factory=dict)        # loading_rate_m_s, seating_stress_Pa
    notes: list = field(default_factory=list)
    warnings: list = field(default_factory=list)   # the data may be right: said, not refused

    @property
    def initial_porosity(self) -> float | None:
        n = self.specimen.get("initial_porosity")
        if n is None and "porosity" in self.curve:
            n = float(self.curve["porosity"].iloc[0])
        return n

    @property
    def seating_stress(self) -> float:
        """Pa."""
        return self.test.get("seating_stress_Pa", DEFAULT_SEATING_KPA * 1e3)

    def stage_labels(self) -> list[str]:
        return [s.label() for s in self.stages]

    def branches(self) -> list[tuple[int, int, str]]:
        """(first row, last row + 1, label) of each branch, in test order."""
        return branch_ranges(self.curve["stage"].to_numpy(), self.curve["branch"].to_numpy())


# ---------------------------------------------------------------------------
# reading


def read_lab(path, *, strain_column: str | None = None, stress_column: str | None = None,
             strain_unit: str | None = None, stress_unit: str | None = None,
             stages=None, seating_stress_kPa: float | None = None,
             meta: dict | None = None) -> LabTest:
    """Read and validate a lab test: a folder (curve.csv + meta.json) or a plain CSV.

    Keyword options override meta.json (and stand in for it with a plain CSV):
    column names, their units, the stage protocol (["load", MPa] pairs or
    "load to 10 MPa" strings) and the seating stress.
    """
    path = Path(path)
    csv_path, meta_path, name, meta = _lab_files(path, meta)
    mfile = meta_path or "meta"
    _check_meta_keys(meta, mfile)
    columns = _section(meta, "columns", mfile)
    _check_units_given(columns, mfile)
    strain_col = strain_column or STRAIN
    stress_col = stress_column or STRESS
    s_unit = strain_unit if strain_unit is not None else columns.get(strain_col, columns.get(STRAIN))
    p_unit = stress_unit if stress_unit is not None else columns.get(stress_col, columns.get(STRESS))
    curve = _curve(_read_csv(csv_path), csv_path, mfile, columns, strain_col, stress_col)

    specimen = _specimen(meta, mfile)
    particles = _particles(meta, mfile)
    test_meta = _section(meta, "test", mfile)
    if test_meta.get("type", "oedometer") != "oedometer":
        fail_at(mfile, f"[test.type] is {test_meta['type']!r}; only \"oedometer\" tests are read")
    _to_units(curve, csv_path, columns, (strain_col, s_unit), (stress_col, p_unit))
    notes = []

    declared = stages is not None or test_meta.get("stages") is not None
    stage_list = (_stages(stages, "the stages given (--lab-stages)") if stages is not None
                  else _stages(test_meta.get("stages"), f"{mfile}: [test.stages]"))
    check_strain(curve, csv_path, strain_col, specimen.get("initial_porosity"), s_unit)
    warnings = strain_warnings(curve, csv_path, strain_col, s_unit)
    check_stress(curve, csv_path, stress_col, stage_list, p_unit)
    check_other_columns(curve, csv_path, notes)
    test = _test_conditions(test_meta, mfile, curve, seating_stress_kPa, notes)
    if stage_list is None:
        stage_list = stages_from_reversals(curve[STRESS].to_numpy())
        notes.append("stages found from the stress reversals: " +
                     ", ".join(s.label() for s in stage_list))
    check_seating(test["seating_stress_Pa"], stage_list, seating_stress_kPa is not None, mfile)
    warnings += order_warnings(curve, csv_path, stage_list, declared)
    warnings += porosity_warnings(curve, specimen, mfile, csv_path)
    warnings += start_warnings(curve, test["seating_stress_Pa"], csv_path)
    cuts = split_stages(curve[STRESS].to_numpy(), stage_list, csv_path)
    stage_col = np.zeros(len(curve), int)
    for k, (a, b) in enumerate(cuts, start=1):
        stage_col[a:b] = k
    curve["stage"] = stage_col
    curve["branch"] = branch_names(stage_list, stage_col)
    curve = without_repeats(curve, notes)
    return LabTest(name=name, curve=curve, stages=stage_list, path=path, specimen=specimen,
                   particles=particles, test=test, notes=notes, warnings=warnings)


def _lab_files(path: Path, meta: dict | None) -> tuple[Path, Path | None, str, dict]:
    """(curve file, meta.json or None, the test's name, the meta data) of a lab folder
    or a plain CSV; ``meta`` given stands in for meta.json."""
    if not path.exists():
        raise LabDataError(f"{path}: no such lab folder or file")
    if not path.is_dir():
        return path, None, path.stem, _meta_object(meta or {}, None)
    csv_path = path / "curve.csv"
    if not csv_path.exists():
        raise LabDataError(f"{path}: no curve.csv in the lab folder (a lab folder holds "
                           "curve.csv and meta.json)")
    meta_path = path / "meta.json"
    if meta is None and meta_path.exists():
        try:
            meta = json.loads(meta_path.read_bytes().decode("utf-8-sig"))
        except UnicodeDecodeError as exc:
            raise LabDataError(f"{meta_path}: not UTF-8 text (byte {exc.start}); save it "
                               "as UTF-8") from None
        except json.JSONDecodeError as exc:
            raise LabDataError(f"{meta_path}: not valid JSON ({exc})") from None
    name = path.resolve().name   # "." names the folder it is
    return csv_path, meta_path, name, _meta_object(meta or {}, meta_path)


def _meta_object(meta, meta_path) -> dict:
    if not isinstance(meta, dict):
        raise LabDataError(f"{meta_path}: must hold a JSON object")
    return meta


def _curve(table: pd.DataFrame, csv_path: Path, mfile, columns: dict, strain_col: str,
           stress_col: str) -> pd.DataFrame:
    """The strain, stress and optional columns of the CSV, as numbers in its units."""
    for col in (strain_col, stress_col):
        if col not in table.columns:
            fail_at(csv_path, f"missing column {col!r}; the columns are "
                  f"{', '.join(map(repr, table.columns))} (name yours with --strain-column/"
                  "--stress-column, or rename them to axial_strain and axial_stress_MPa)")
    for col in columns:   # a misspelled column would drop its unit declaration silently
        if col not in table.columns and col not in (STRAIN, STRESS):
            raise LabDataError(f"{mfile}: [columns.{col}] names no column of {csv_path}." +
                               _closest(col, table.columns).replace("Valid keys", "Its columns"))
    curve = pd.DataFrame({STRAIN: _numeric(table, strain_col, csv_path),
                          STRESS: _numeric(table, stress_col, csv_path)})
    for col in OPTIONAL:
        if col in table.columns:
            curve[col] = _numeric(table, col, csv_path)
    if len(curve) < 5:
        fail_at(csv_path, f"only {len(curve)} data rows; a curve needs at least 5")
    return curve


def _to_units(curve: pd.DataFrame, csv_path: Path, columns: dict, strain: tuple,
              stress: tuple):
    """Strain to a fraction, stresses to MPa, in place (``strain``, ``stress``: the
    column's name in the CSV and its declared unit)."""
    (strain_col, s_unit), (stress_col, p_unit) = strain, stress
    curve[STRAIN] = curve[STRAIN] * _unit_factor(s_unit, STRAIN_UNITS, csv_path, strain_col,
                                                 "strain")
    stress_factor = _unit_factor(p_unit, STRESS_UNITS, csv_path, stress_col, "stress")
    curve[STRESS] = curve[STRESS] * stress_factor
    for col in SIDE_STRESSES:   # in the axial stress's unit unless declared
        if col in curve:
            curve[col] *= _unit_factor(columns.get(col, p_unit), STRESS_UNITS, csv_path, col,
                                       "stress")
    if "porosity" in curve:     # a fraction, or declared in percent
        curve["porosity"] *= _unit_factor(columns.get("porosity"), STRAIN_UNITS, csv_path,
                                          "porosity", "porosity")
    if "void_ratio" in curve:   # a plain number: only its dimensionless spellings
        _unit_factor(columns.get("void_ratio"), DIMENSIONLESS, csv_path, "void_ratio",
                     "void ratio")


def _test_conditions(test_meta: dict, mfile, curve: pd.DataFrame,
                     seating_stress_kPa: float | None, notes: list) -> dict:
    """The loading rate (when given) and the seating stress (given, else the curve's
    first stress, the choice added to ``notes``), in SI."""
    test = {}
    if "loading_rate_mm_s" in test_meta:
        test["loading_rate_m_s"] = _positive(test_meta, "loading_rate_mm_s", mfile, "test") * 1e-3
    seat_kpa = seating_stress_kPa
    if seat_kpa is None and test_meta.get("seating_stress_kPa") is not None:
        seat_kpa = test_meta["seating_stress_kPa"]
        if isinstance(seat_kpa, bool) or not isinstance(seat_kpa, (int, float)) \
                or not 0 <= seat_kpa < math.inf:
            raise LabDataError(f"{mfile}: [test.seating_stress_kPa] must be a number >= 0 "
                               f"(kPa), got {seat_kpa!r}")
    if seat_kpa is None:
        seat_kpa = round(float(curve[STRESS].iloc[0]) * 1e3, 6)
        if not seat_kpa > 0:
            seat_kpa = DEFAULT_SEATING_KPA
        notes.append(f"seating stress not given: taken as the first stress of the curve, "
                     f"{seat_kpa:g} kPa")
    test["seating_stress_Pa"] = float(seat_kpa) * 1e3
    return test


def csv_dialect(text: str) -> tuple[str, str]:
    """(separator, decimal mark) of a CSV from its first lines: the separator among comma,
    semicolon and tab that splits the header and every following line alike (a comma
    first), and a decimal comma where the separator is not a comma and the numbers
    carry one."""
    lines = [x for x in text.splitlines() if x.strip() and not x.lstrip().startswith("#")][:6]
    if not lines:
        return ",", "."
    header, rows = lines[0], lines[1:]
    for sep in (",", ";", "\t"):
        n = header.count(sep)
        if n and all(r.count(sep) == n for r in rows):
            break
    else:
        counts = {d: header.count(d) for d in (",", ";", "\t")}
        sep = max(counts, key=counts.get) if max(counts.values()) else ","
    decimal = "," if sep != "," and any(re.search(r"\d,\d", r) for r in rows) else "."
    return sep, decimal


def _read_csv(path: Path) -> pd.DataFrame:
    try:
        head = path.read_bytes()[:16384].decode("utf-8-sig", errors="replace")
    except IsADirectoryError:
        raise LabDataError(f"{path}: is a folder, not a CSV file") from None
    except OSError as exc:
        raise LabDataError(f"{path}: cannot be read: {exc.strerror}") from None
    sep, decimal = csv_dialect(head)
    try:
        table = pd.read_csv(path, comment="#", skipinitialspace=True, sep=sep, decimal=decimal)
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        shown = {",": "comma", ";": "semicolon", "\t": "tab"}[sep]
        raise LabDataError(f"{path}: cannot read as a {shown}-separated CSV (a row with more "
                           f"fields than the header?): {str(exc).strip()}") from None
    except pd.errors.EmptyDataError:
        raise LabDataError(f"{path}: the file is empty") from None
    table.columns = [str(c).strip().lstrip("\ufeff") for c in table.columns]
    return table


def _check_meta_keys(meta: dict, file):
    """Unknown meta.json keys fail with the closest valid names: a misspelled key would
    otherwise drop what it says (a unit declaration, the specimen size) silently."""
    for key, value in meta.items():
        if key not in META_KEYS:
            raise LabDataError(f"{file}: [{key}] unknown key." + _closest(key, META_KEYS))
        valid = META_KEYS[key]
        if valid is None or not isinstance(value, dict):
            continue
        for k in value:
            if k not in valid:
                raise LabDataError(f"{file}: [{key}.{k}] unknown key." + _closest(k, valid))


def _numeric(table: pd.DataFrame, col: str, file) -> np.ndarray:
    raw = table[col]
    values = pd.to_numeric(raw, errors="coerce").to_numpy(float)
    bad = np.nonzero(~np.isfinite(values))[0]
    if bad.size:
        i = int(bad[0])
        what = raw.iloc[i]
        what = "empty (NaN)" if (what is None or (isinstance(what, float) and math.isnan(what))
                                 or str(what).strip() == "") else f"{what!r} is not a number"
        more = f" ({bad.size} such rows)" if bad.size > 1 else ""
        fail_at(file, f"value is {what}{more}; every row needs a finite number", row=i, column=col)
    return values


def _check_units_given(columns: dict, file):
    """A column listed in [columns] names its unit: a null would silently read as the
    default unit, which is what a user who wrote the key did not mean."""
    for col, unit in columns.items():
        if unit is None or isinstance(unit, (bool, list, dict)):
            fail_at(file, f"[columns.{col}] is {json.dumps(unit)}; give the column's unit as "
                    "a string (\"MPa\", \"kPa\", \"1\", \"%\"), or leave the key out for the "
                    "default")


def _unit_factor(unit, table: dict, file, col, what) -> float:
    if unit is None:
        return 1.0
    u = str(unit).strip()
    if u not in table:
        fail_at(file, f"unknown {what} unit {unit!r}; use one of "
              f"{', '.join(repr(k) for k in table if k)}", column=col)
    return table[u]


def _section(meta, key, file) -> dict:
    sec = meta.get(key, {})
    if not isinstance(sec, dict):
        raise LabDataError(f"{file}: [{key}] must be a JSON object")
    return sec


def _positive(sec, key, file, section, allow_none=False):
    v = sec.get(key)
    if v is None and allow_none:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0 or not math.isfinite(v):
        raise LabDataError(f"{file}: [{section}.{key}] must be a positive number, got {v!r}")
    return float(v)


def _specimen(meta, file) -> dict:
    sec = _section(meta, "specimen", file)
    out = {}
    if "diameter_mm" in sec:
        out["diameter_m"] = _positive(sec, "diameter_mm", file, "specimen") * 1e-3
    if "height_mm" in sec:
        out["height_m"] = _positive(sec, "height_mm", file, "specimen") * 1e-3
    if sec.get("initial_porosity") is not None:
        n = sec["initial_porosity"]
        if isinstance(n, bool) or not isinstance(n, (int, float)) or not 0 < n < 1:
            hint = " (a porosity in percent? write it as a fraction)" if isinstance(
                n, (int, float)) and 1 <= n < 100 else ""
            raise LabDataError(f"{file}: [specimen.initial_porosity] must be a fraction in "
                               f"(0, 1), got {n!r}{hint}")
        out["initial_porosity"] = float(n)
    return out


def _particles(meta, file) -> dict:
    sec = _section(meta, "particles", file)
    out = {}
    if "sizes_mm" in sec:
        sizes = sec["sizes_mm"]
        if not isinstance(sizes, list) or not sizes or not all(
                isinstance(x, (int, float)) and x > 0 for x in sizes):
            raise LabDataError(f"{file}: [particles.sizes_mm] must be a list of positive "
                               f"diameters in mm, got {sizes!r}")
        fr = sec.get("fractions", [1.0] * len(sizes) if len(sizes) == 1 else None)
        if not isinstance(fr, list) or len(fr) != len(sizes) or not all(
                isinstance(x, (int, float)) and x >= 0 for x in fr):
            raise LabDataError(f"{file}: [particles.fractions] must be one mass fraction per "
                               f"size ({len(sizes)}), got {fr!r}")
        if abs(sum(fr) - 1) > 1e-3:
            hint = " (percent? write fractions that sum to 1)" if abs(sum(fr) - 100) < 0.1 else ""
            raise LabDataError(f"{file}: [particles.fractions] must sum to 1, they sum to "
                               f"{sum(fr):g}{hint}")
        order = np.argsort(sizes)
        out["sizes_m"] = [float(sizes[i]) * 1e-3 for i in order]
        out["fractions"] = [float(fr[i]) / sum(fr) for i in order]
    if "density_kg_m3" in sec:
        out["density"] = _positive(sec, "density_kg_m3", file, "particles")
        if not 100 <= out["density"] <= 30000:
            hint = (f" (g/cm3? {out['density']:g} g/cm3 is {out['density'] * 1000:g} kg/m3)"
                    if out["density"] < 100 else "")
            raise LabDataError(f"{file}: [particles.density_kg_m3] {out['density']:g} kg/m3 is "
                               f"no grain density (100-30000 kg/m3){hint}")
    for key, lo, hi in (("poisson_ratio", 0.0, 0.499), ("friction", 0.0, 10.0)):
        if sec.get(key) is not None:
            v = sec[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= v <= hi:
                raise LabDataError(f"{file}: [particles.{key}] must be in [{lo:g}, {hi:g}], "
                                   f"got {v!r}")
            out[key] = float(v)
    if sec.get("youngs_modulus_GPa") is not None:
        out["youngs_modulus"] = _positive(sec, "youngs_modulus_GPa", file, "particles") * 1e9
    return out


def _stages(raw, where) -> list | None:
    """The stages of a lab test; ``where`` names where they were given (a file's key, or
    an option)."""
    if raw is None:
        return None
    if not isinstance(raw, list) or not raw:
        raise LabDataError(f"{where} must be a list like "
                           "[[\"load\", 5], [\"unload\", 1], [\"load\", 10]] (MPa)")
    out = []
    for i, st in enumerate(raw, start=1):
        try:
            stage = parse_stage(st)
        except ValueError as exc:
            raise LabDataError(f"{where} stage {i}: {exc}") from None
        if stage.kind != "stress":
            raise LabDataError(f"{where} stage {i}: lab stages are stress targets in MPa")
        out.append(stage)
    if out[0].direction != "load":
        raise LabDataError(f"{where}: the first stage must be a load stage")
    return out


# ---------------------------------------------------------------------------
# lab -> case

MAX_PARTICLES = 3000
MIN_CELL_DIAMETERS = 12      # scaled-down cell keeps at least this many d50 across
MIN_SPECIMEN_DIAMETER = 1e-3  # m: below this a lab diameter is a unit slip, not a specimen


def lab_psd(particles: dict, template_case: Case | None):
    """The lab's PSD (its particles.sizes_mm and fractions), else the case's."""
    if "sizes_m" in particles:
        return PSD(tuple(particles["sizes_m"]), tuple(particles["fractions"]))
    return template_case.psd


def representative_specimen(psd, initial_porosity: float | None, max_particles: int,
                            notes: list) -> dict:
    """A cell for a lab that does not state its specimen size: ``max_particles`` spheres,
    as tall as it is wide (at least MIN_CELL_DIAMETERS d50 across), at the lab's initial
    porosity, else DEFAULT_POROSITY; the choice is added to ``notes``. Without the size
    the particle count is a choice, not the lab's, so the porosity only sets the cell."""
    n0 = initial_porosity if initial_porosity is not None else DEFAULT_POROSITY
    vp = psd.mean_particle_volume()
    # a hair under the cap, so rounding never takes the count over it
    D = (4 * max_particles * (1 - 1e-9) * vp / ((1 - n0) * math.pi)) ** (1 / 3)
    D = max(D, MIN_CELL_DIAMETERS * psd.percentile_diameter(50), 4.2 * float(psd.d.max()))
    N = (1 - n0) * math.pi * D ** 3 / 4 / vp
    notes.append(f"the lab does not state its specimen size (specimen.diameter_mm and "
                 f"height_mm): a representative cell {D * 1e3:.4g} mm wide and tall holds "
                 f"{N:,.0f} particles (--max-particles {max_particles:,}) at porosity {n0:g}" +
                 ("" if initial_porosity is not None else
                  " (no initial porosity stated either: a typical value; calibrate the packing)"))
    return {"diameter_m": D, "height_m": D, "initial_porosity": n0}


def case_from_lab(lab: LabTest, template_case: Case | None = None, *,
                  max_particles: int = MAX_PARTICLES, name: str | None = None,
                  notes: list | None = None) -> Case:
    """A case matching the lab test: geometry, PSD, material and the stage protocol.

    The particle count follows from the lab specimen (diameter, height at
    seating, initial porosity): N = (1 - n0) A H0 / v_mean. When that exceeds
    ``max_particles`` the cell is scaled down, keeping its height/diameter
    ratio and at least MIN_CELL_DIAMETERS d50 across, and the change is
    recorded in ``notes`` (and in the case description). What the lab does not
    give (modulus, packing, timestep, plate speed...) comes from
    ``template_case`` or the case defaults; the lab's loading rate is not used,
    since a DEM test runs far faster than a lab (the template's plate speed or strain
    rate is kept, without a template the default strain rate, 8 /s; the energy gate of
    each run says whether it is slow enough).
    """
    notes = notes if notes is not None else []
    src = str(lab.path or lab.name)
    if template_case is None:
        notes.append("no template case: particle Young's modulus starts at "
                     f"{NO_TEMPLATE_MODULUS / 1e9:g} GPa (calibrate it)")
    sp = _lab_specimen(lab, template_case, max_particles, notes, src)
    psd = lab_psd(lab.particles, template_case)
    _check_sizes(lab, psd, sp["diameter_m"], src)
    cell = _cell(psd, sp, max_particles, notes)
    if "loading_rate_m_s" in lab.test:
        notes.append(f"lab loading rate {lab.test['loading_rate_m_s'] * 1e3:g} mm/s not used: "
                     f"the DEM plate moves at the case's plate speed or strain rate")
    values = _lab_values(lab, name or f"lab_{lab.name}", cell)
    source = f"case-from-lab {src}"
    check_file_name(values["case.name"], source, "name")
    if template_case is None:
        return Case.from_dict(_with_units(
            {"particle.youngs_modulus": NO_TEMPLATE_MODULUS, **values}), source=source)
    # the lab's specimen replaces the template's whole [specimen]
    base = Case(values={**template_case.values, "specimen.cell_height": None,
                        "specimen.fill_height": None},
                source=source, effects=copy.deepcopy(template_case.effects))
    return base.with_values(values)


NO_TEMPLATE_MODULUS = 25e9   # Pa: the particle modulus of a case without a template


def _lab_specimen(lab: LabTest, template_case: Case | None, max_particles: int,
                  notes: list, src: str) -> dict:
    """The lab's specimen, or a representative one when it gives no size; refused
    when what the case needs is missing."""
    sp, pa = lab.specimen, lab.particles
    if not ("diameter_m" in sp and "height_m" in sp) and ("sizes_m" in pa or template_case):
        sp = representative_specimen(lab_psd(pa, template_case), lab.initial_porosity,
                                     max_particles, notes)
    missing = [k for k, have in (("specimen.diameter_mm", "diameter_m" in sp),
                                 ("specimen.height_mm", "height_m" in sp),
                                 ("specimen.initial_porosity", "initial_porosity" in sp))
               if not have]
    if template_case is None:
        missing += [k for k, have in (("particles.sizes_mm", "sizes_m" in pa),
                                      ("particles.density_kg_m3", "density" in pa)) if not have]
    if missing:
        raise LabDataError(f"{src}: meta.json lacks {', '.join(missing)}, needed to build the "
                           "case" + ("" if template_case is not None else
                                     " (or give a template case)"))
    return sp


def _check_sizes(lab: LabTest, psd: PSD, diameter: float, src: str):
    """Refuse particles too big for the ring, blaming the number a unit slip explains:
    sizes in micrometres, or the specimen's diameter in metres."""
    dmax = float(psd.d.max())
    if 4 * dmax <= diameter:
        return
    where = (lab.path / "meta.json") if lab.path is not None and lab.path.is_dir() else src
    if 4 * dmax <= diameter * 1e3 and diameter < MIN_SPECIMEN_DIAMETER:
        raise LabDataError(f"{where}: [specimen.diameter_mm] {diameter * 1e3:g} mm is no "
                           f"oedometer specimen (the largest particle is {dmax * 1e3:g} mm): "
                           f"a diameter in metres? diameter_mm takes millimetres "
                           f"({diameter * 1e3:g} m is {diameter * 1e6:g} mm)")
    raise LabDataError(f"{where}: [particles.sizes_mm] the largest size, {dmax * 1e3:g} mm, "
                       f"is more than a quarter of the specimen diameter "
                       f"({diameter * 1e3:g} mm): sizes in micrometres? sizes_mm takes "
                       "millimetres (700 um is 0.7)")


@dataclass(frozen=True)
class _Cell:
    """The DEM cell of a lab specimen: its diameter, particle count and the scale
    applied to the lab's specimen."""
    diameter: float
    particles: int
    scale: float


def _cell(psd: PSD, sp: dict, max_particles: int, notes: list) -> _Cell:
    """The lab specimen's particle count, the cell scaled down when it exceeds
    ``max_particles`` (the change added to ``notes``)."""
    D, H, n0 = sp["diameter_m"], sp["height_m"], sp["initial_porosity"]
    N = (1 - n0) * math.pi * D ** 2 / 4 * H / psd.mean_particle_volume()
    d50 = psd.percentile_diameter(50)
    if N <= max_particles:
        return _Cell(D, int(round(N)), 1.0)
    scale = (max_particles / N) ** (1 / 3)
    floor = max(MIN_CELL_DIAMETERS * d50, 4.2 * psd.d.max()) / D
    if scale < floor:
        scale = min(1.0, floor)
    N_new = N * scale ** 3
    msg = (f"the lab specimen ({D * 1e3:.4g} mm x {H * 1e3:.4g} mm) holds about {N:,.0f} "
           f"particles; scaled the cell by {scale:.3g} to {D * scale * 1e3:.4g} mm x "
           f"{H * scale * 1e3:.4g} mm (same height/diameter ratio, "
           f"{D * scale / d50:.1f} d50 across): {N_new:,.0f} particles")
    if N_new > max_particles * 1.01:
        msg += (f", still above {max_particles:,} because the cell keeps at least "
                f"{MIN_CELL_DIAMETERS} d50 across")
    notes.append(msg)
    return _Cell(D * scale, int(round(N_new)), scale)


def _lab_values(lab: LabTest, name: str, cell: _Cell) -> dict:
    """What the lab sets in the case: SI values under dotted case keys."""
    pa = lab.particles
    desc = f"built from lab test {lab.name} by case-from-lab"
    if cell.scale != 1.0:
        desc += f"; cell scaled by {cell.scale:.3g} to keep the particle count moderate"
    values = {"case.name": name, "case.description": desc}
    if "sizes_m" in pa:
        values["psd.sizes"] = [ureg.Quantity(d, "m") for d in pa["sizes_m"]]
        values["psd.mass_fractions"] = [float(f) for f in pa["fractions"]]
    if "density" in pa:
        values["particle.density"] = pa["density"]
    for key in ("poisson_ratio", "friction"):
        if key in pa:
            values[f"particle.{key}"] = pa[key]
    if "youngs_modulus" in pa:
        values["particle.youngs_modulus"] = pa["youngs_modulus"]
    values.update({"specimen.cell_diameter": cell.diameter,
                   "specimen.particle_count": cell.particles,
                   "test.stages": [s.label() for s in lab.stages],
                   "test.seating_stress": lab.seating_stress})
    return values


def _with_units(values: dict) -> dict:
    """SI values under dotted keys as the sections of a case: numbers of a physical
    kind as quantities in SI units, the way Case.from_dict takes them."""
    flat = flat_defaults()
    data: dict = {}
    for key, v in values.items():
        kind = flat[key].kind
        if kind in SI_UNIT and isinstance(v, (int, float)) and not isinstance(v, bool):
            v = ureg.Quantity(v, SI_UNIT[kind])
        section, k = key.split(".", 1)
        data.setdefault(section, {})[k] = v
    return data
