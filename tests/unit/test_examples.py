"""examples/walkthrough.py, run on the small case (its run is the session's, reused)."""


from __future__ import annotations

import pytest


def test_the_api_is_importable_from_the_top_level_and_documented():
    import liggghts_oedo as lo
    from liggghts_oedo.inference import diagnose
    from liggghts_oedo.lab import compare
    for name in lo.API:
        f = getattr(lo, name)
        assert callable(f) and f.__doc__ and len(f.__doc__) > 40, name
    assert hasattr(compare, "Comparison") and hasattr(diagnose, "Diagnosis")
    with pytest.raises(AttributeError):
        lo.no_such_call
