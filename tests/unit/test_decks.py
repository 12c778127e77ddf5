"""Decks and meshes: the stored reference decks match the templates, templates are
strict, meshes are ASCII STL, contact fragments and the linear stiffness map."""
from __future__ import annotations

import math
import re
import shutil
import sys
from pathlib import Path

import jinja2
import meshio
import numpy as np
import pytest
from helpers import ROOT, SMALL_CASE

from liggghts_oedo.case.geometry import PLATE_SEGMENTS, geometry
from liggghts_oedo.case.schema import Case
from liggghts_oedo.core.errors import OedoError
from liggghts_oedo.core.templating import jinja_env
from liggghts_oedo.decks.context import (
    linear_stiffness,
    pack_context,
    plate_meshes,
    processor_grid,
    rayleigh_time,
    render_pack,
    render_test,
)
from liggghts_oedo.decks.context import test_context as oedometer_context  # not a test
from liggghts_oedo.decks.reference import render_reference_decks
from liggghts_oedo.engine.simulation import _files_hash

MM = 1e-3


@pytest.fixture(scope="module")
def hertz_case() -> Case:
    return Case.load(SMALL_CASE)


@pytest.fixture(scope="module")
def linear_case(hertz_case) -> Case:
    """The study's linear model on a 2-class PSD (50 % 0.5 mm + 50 % 2 mm)."""
    return hertz_case.with_values({
        "psd.sizes": ["0.5 mm", "2 mm"], "psd.mass_fractions": [0.5, 0.5],
        "specimen.cell_diameter": "10 mm", "contact.model": "linear",
        "contact.effective_modulus": "1.9 GPa", "contact.stiffness_ratio": 2.0})


def property_matrix(deck: str, name: str) -> np.ndarray:
    """A peratomtypepair property of a rendered deck as an n x n matrix."""
    m = re.search(rf"^fix\s+\S+\s+all\s+property/global\s+{name}\s+peratomtypepair\s+(\d+)\s+(.*)$",
                  deck, re.M)
    assert m, f"no {name} in the deck"
    n = int(m.group(1))
    return np.array(m.group(2).split(), float).reshape(n, n)


def deck_lines(deck: str, start: str) -> list[str]:
    """Lines of a deck that begin with ``start``, with runs of blanks made single."""
    lines = (" ".join(l.split()) for l in deck.splitlines())
    return [l for l in lines if l.startswith(start)]


# ---- reference decks -----------------------------------------------------------

def test_reference_decks_match_the_templates():
    render_reference_decks(ROOT / "decks", check=True)


def test_drift_is_detected_and_rerendering_cures_it(tmp_path):
    src = ROOT / "decks" / "uniform_0p7mm_hertz"
    dst = tmp_path / "decks" / "uniform_0p7mm_hertz"
    shutil.copytree(src, dst)
    render_reference_decks(tmp_path / "decks")              # whatever was stored: fresh now
    render_reference_decks(tmp_path / "decks", check=True)
    deck = dst / "test" / "oedometer.in"
    deck.write_text(deck.read_text().replace("timestep", "timestep  ", 1))
    (dst / "pack" / "bottom.stl").unlink()
    with pytest.raises(OedoError) as exc:
        render_reference_decks(tmp_path / "decks", check=True)
    assert "oedometer.in" in str(exc.value) and "bottom.stl" in str(exc.value)
    assert "render-decks" in str(exc.value)
    render_reference_decks(tmp_path / "decks")
    render_reference_decks(tmp_path / "decks", check=True)


def test_reference_case_is_the_study_table2_hertz_case():
    case = Case.load(ROOT / "decks" / "uniform_0p7mm_hertz" / "case.toml")
    assert case["particle.youngs_modulus"] == 25e9
    assert case["psd.sizes"] == [pytest.approx(0.7 * MM)]
    assert case["contact.model"] == "hertz"


# ---- templates are strict ------------------------------------------------------

@pytest.mark.parametrize("template, context, drop", [
    ("pack.in.j2", pack_context, ("timestep",)),
    ("pack.in.j2", pack_context, ("settle", "chunk")),
    ("oedometer.in.j2", oedometer_context, ("plate_speed",)),
    ("oedometer.in.j2", oedometer_context, ("contact", "pair_args")),
])
def test_missing_template_variable_raises(hertz_case, template, context, drop):
    ctx = context(hertz_case).template_variables()
    jinja_env().get_template(template).render(**ctx)          # complete: renders
    target = ctx
    for k in drop[:-1]:
        target[k] = dict(target[k])
        target = target[k]
    del target[drop[-1]]
    with pytest.raises(jinja2.UndefinedError, match=drop[-1]):
        jinja_env().get_template(template).render(**ctx)


def test_environment_is_strict():
    assert jinja_env().undefined is jinja2.StrictUndefined


# ---- meshes ---------------------------------------------------------------------

@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # meshio's binary probe
def test_plate_meshes_are_ascii_stl_readable_by_meshio(hertz_case, tmp_path):
    geo = geometry(hertz_case)
    texts = plate_meshes(geo)
    assert set(texts) == {"bottom.stl", "top.stl"}
    for name, text in texts.items():
        text.encode("ascii")                                   # ASCII, not binary
        assert text.lstrip().startswith("solid") and "facet normal" in text
        path = tmp_path / name
        path.write_text(text)
        mesh = meshio.read(path)
        tri = mesh.cells_dict["triangle"]
        assert len(tri) == PLATE_SEGMENTS
        p = mesh.points[tri]                                   # (n, 3, 3)
        normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        # plates at z = 0, bottom facing up and top facing down (into the specimen)
        assert np.all(mesh.points[:, 2] == 0)
        sign = 1 if name == "bottom.stl" else -1
        assert np.all(sign * normal[:, 2] > 0)
        # the polygon's edges lie on the ring's circle or outside it: the plate covers it
        mid = 0.5 * (p[:, 1, :2] + p[:, 2, :2])
        assert np.allclose(np.hypot(mid[:, 0], mid[:, 1]), geo.radius)
        area = 0.5 * np.linalg.norm(normal, axis=1).sum()
        assert area > geo.area


def test_ring_is_an_analytic_cylinder_and_the_area_a_circle(hertz_case):
    geo = geometry(hertz_case)
    R = hertz_case["specimen.cell_diameter"] / 2
    assert geo.radius == R
    assert geo.area == pytest.approx(math.pi * R * R, rel=1e-15)
    for deck in (render_test(hertz_case).files["oedometer.in"],
                 render_pack(hertz_case).files["pack.in"]):
        assert deck_lines(deck, "fix ring") == [
            f"fix ring all wall/gran model hertz tangential history primitive type 2 "
            f"zcylinder {R:.10g} 0 0 store_force yes"]
        assert "ring.stl" not in deck


def test_decks_carry_their_meshes(hertz_case):
    assert set(render_pack(hertz_case).files) == {"pack.in", "bottom.stl"}
    assert set(render_test(hertz_case).files) == {"oedometer.in", "bottom.stl", "top.stl"}


# ---- contact fragments -----------------------------------------------------------

def test_hertz_fragment(hertz_case):
    test = render_test(hertz_case).files["oedometer.in"]
    assert deck_lines(test, "pair_style") == ["pair_style gran model hertz tangential history"]
    assert deck_lines(test, "fix walls") == [
        "fix walls all wall/gran model hertz tangential history mesh n_meshes 2 meshes bottom top"]
    assert deck_lines(test, "hard_particles") == ["hard_particles yes"]   # 25 GPa > 1 GPa
    pack = render_pack(hertz_case).files["pack.in"]
    assert deck_lines(pack, "pair_style") == ["pair_style gran model hertz tangential history"]
    assert deck_lines(pack, "fix walls") == [
        "fix walls all wall/gran model hertz tangential history mesh n_meshes 1 meshes bottom"]
    assert deck_lines(pack, "hard_particles") == []                       # 100 MPa packing


def test_linear_fragment(linear_case):
    test = render_test(linear_case).files["oedometer.in"]
    args = "model hooke/stiffness tangential history limitForce on"
    assert deck_lines(test, "pair_style") == [f"pair_style gran {args}"]
    # wall/gran takes the model keywords after the mesh list (LIGGGHTS 3.8 refuses them before)
    assert deck_lines(test, "fix walls") == [
        "fix walls all wall/gran model hooke/stiffness tangential history mesh n_meshes 2 meshes "
        "bottom top limitForce on"]
    assert deck_lines(test, "fix ring")[0].endswith("store_force yes limitForce on")
    # the packing is always Hertz with the soft packing modulus
    pack = render_pack(linear_case).files["pack.in"]
    assert deck_lines(pack, "pair_style") == ["pair_style gran model hertz tangential history"]
    assert "kn" not in pack.split()


def test_friction_matrices(hertz_case):
    case = hertz_case.with_values({"wall.friction": 0.1})
    mu_test = property_matrix(render_test(case).files["oedometer.in"], "coefficientFriction")
    mu_pack = property_matrix(render_pack(case).files["pack.in"], "coefficientFriction")
    assert mu_test.tolist() == [[0.5, 0.1], [0.1, 0.1]]       # particle 0.5, wall 0.1
    assert mu_pack.tolist() == [[0.2, 0.1], [0.1, 0.1]]       # packing friction mu_CA = 0.2


# ---- the study's linear model -------------------------------------------------------

def test_linear_stiffness_on_two_classes(linear_case):
    """k_n = pi r_min^2 E* / (r_i + r_j) between particles, pi r E* against a wall,
    k_s = k_n / kappa*, types 1, 2 = 0.5 and 2 mm, type 3 = walls."""
    deck = render_test(linear_case).files["oedometer.in"]
    kn = property_matrix(deck, "kn")
    kt = property_matrix(deck, "kt")
    E = 1.9e9
    r = [0.25 * MM, 1.0 * MM]
    expect = np.zeros((2, 2))
    for i in range(2):
        for j in range(2):
            expect[i, j] = math.pi * min(r[i], r[j]) ** 2 * E / (r[i] + r[j])
    assert kn[:2, :2] == pytest.approx(expect, rel=1e-9)
    assert kn[0, 0] == pytest.approx(math.pi * r[0] * E / 2, rel=1e-9)
    assert kn[:2, 2] == pytest.approx([math.pi * r[0] * E, math.pi * r[1] * E], rel=1e-9)
    assert np.array_equal(kn, kn.T)
    assert kt[:2, :3] == pytest.approx(kn[:2, :3] / 2.0, rel=1e-9)
    # damping from the restitution coefficient e = 0.5: gamma = 2 zeta sqrt(k_n / m_eff)
    gamma = property_matrix(deck, "gamman")
    m = [2023 * 4 / 3 * math.pi * x ** 3 for x in r]
    zeta = -math.log(0.5) / math.sqrt(math.pi ** 2 + math.log(0.5) ** 2)
    meff01 = m[0] * m[1] / (m[0] + m[1])
    assert gamma[0, 1] == pytest.approx(2 * zeta * math.sqrt(kn[0, 1] / meff01), rel=1e-9)
    assert gamma[1, 2] == pytest.approx(2 * zeta * math.sqrt(kn[1, 2] / m[1]), rel=1e-9)


def test_timestep_is_a_fraction_of_the_critical_time(hertz_case, linear_case):
    ctx = oedometer_context(hertz_case).template_variables()
    G = 25e9 / (2 * 1.2)
    t_rayleigh = math.pi * 0.35e-3 * math.sqrt(2023 / G) / (0.1631 * 0.2 + 0.8766)
    assert rayleigh_time(0.35e-3, 2023, 25e9, 0.2) == pytest.approx(t_rayleigh, rel=1e-12)
    assert float(ctx["timestep"]) == pytest.approx(0.15 * t_rayleigh, rel=1e-9)
    # packing: the soft packing modulus sets the timestep
    t_pack = math.pi * 0.35e-3 * math.sqrt(2023 / (1e8 / 2.4)) / (0.1631 * 0.2 + 0.8766)
    assert float(pack_context(hertz_case).template_variables()["timestep"]) == pytest.approx(0.15 * t_pack, rel=1e-9)
    # linear: the stiffest, lightest contact, sqrt(m_eff / k_n)
    lin = oedometer_context(linear_case).template_variables()
    stiffness = linear_stiffness(linear_case)
    assert float(lin["timestep"]) == pytest.approx(
        0.15 * np.sqrt(stiffness.meff / stiffness.kn).min(), rel=1e-9)
    # a timestep given in the case is used as given
    fixed = hertz_case.with_values({"timestep.value": "3e-8 s"})
    assert float(oedometer_context(fixed).template_variables()["timestep"]) == pytest.approx(3e-8)


def test_processor_grid_suits_the_specimen_shape(hertz_case):
    """The pour is always cut across the axis; the test along it only when the
    specimen is taller than pi/4 of its diameter (the smaller face between ranks)."""
    geo = geometry(hertz_case)
    D = 2 * geo.radius
    assert processor_grid("pack", geo) == "* * 1"
    assert processor_grid("test", geo, 0.5 * D) == "* * 1"
    assert processor_grid("test", geo, 0.8 * D) == "1 1 *"
    assert "processors      * * 1" in render_pack(hertz_case).files["pack.in"]
    tall = render_test(hertz_case, packed_zmax=2 * D).files["oedometer.in"]
    assert "processors      1 1 *" in tall
    # before the box exists, as LIGGGHTS requires
    assert tall.index("processors") < tall.index("read_data")


def test_the_processor_grid_is_not_part_of_a_runs_hash():
    """Like the number of ranks, the grid splits the work and leaves the run as it is."""
    deck = "units si\nprocessors      {}\nread_data packed.data\n"
    assert _files_hash({"d.in": deck.format("* * 1")}) == _files_hash({"d.in": deck.format("1 1 *")})
    assert _files_hash({"d.in": deck.format("* * 1")}) != _files_hash({"d.in": deck.format("* * 1") + "run 1\n"})


def test_where_the_install_keeps_python_and_the_crushing_script_is_not_part_of_a_runs_hash(
        hertz_case, monkeypatch):
    """A crushing deck names this install's Python and crushing_step.py by absolute path;
    the same run from another checkout or venv must find the same run in the store (a
    run store made from one checkout was redone from another: the paths keyed it)."""
    from liggghts_oedo.effects import particle_crushing
    from liggghts_oedo.engine import simulation

    on = hertz_case.with_effect("particle_crushing", {"strength": 30e6})
    here = _files_hash(render_test(on).files)
    assert sys.executable in render_test(on).files["oedometer.in"]
    moved = Path("/elsewhere/src/liggghts_oedo/effects/crushing_step.py")
    monkeypatch.setattr(sys, "executable", "/other/venv/bin/python")
    monkeypatch.setattr(particle_crushing, "SCRIPT", moved)
    monkeypatch.setattr(simulation.effects, "ENGINE_SCRIPTS", (moved,))
    deck = render_test(on).files["oedometer.in"]
    assert "/other/venv/bin/python" in deck and str(moved) in deck
    assert _files_hash(render_test(on).files) == here
    assert _files_hash(render_test(hertz_case.with_effect(
        "particle_crushing", {"strength": 31e6})).files) != here
