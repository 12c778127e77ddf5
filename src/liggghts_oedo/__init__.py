"""liggghts-oedo: oedometer tests of granular specimens with LIGGGHTS.

Data flows one way: case -> decks -> run -> parsed tables -> analysis ->
comparison -> calibration -> diagnosis.

The Python API (``liggghts_oedo.api``) is importable from here: load_case, run, read_lab,
compare_with_lab, calibrate_to_lab, diagnose_lab, compression, export_vtk. It is loaded on first use, so the
command line and the submodules do not pay for it.
"""
from liggghts_oedo.core.version import __version__  # noqa: F401

API = ("load_case", "run", "read_lab", "compare_with_lab", "calibrate_to_lab", "diagnose_lab",
       "compression", "export_vtk")


def __getattr__(name):
    if name in API:
        from liggghts_oedo import api
        return getattr(api, name)
    raise AttributeError(f"module 'liggghts_oedo' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(API))
