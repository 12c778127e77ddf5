"""Helpers shared by the unit, engine and slow tests of paraview."""

from __future__ import annotations

import xml.etree.ElementTree as ET


def pvd_entries(path):
    return [(float(d.get("timestep")), path.parent / d.get("file"))
            for d in ET.parse(path).getroot().iter("DataSet")]
