#!/usr/bin/env python3
"""Read a ParaView series (series.pvd and its files) back with VTK's own XML
readers (`pip install vtk`, tests/setup.sh) and print one JSON summary: per
file its part, point and cell counts, cell types, the names of its point and
cell data and a few values to compare. Used by the e2e tests."""
import json
import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import vtk


def read(path):
    reader = vtk.vtkXMLPolyDataReader() if path.suffix == ".vtp" else vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(path))
    reader.Update()
    if reader.GetErrorCode() != 0:
        raise SystemExit(f"{path}: VTK read error {reader.GetErrorCode()}")
    return reader.GetOutput()


def arrays(data):
    return {data.GetArrayName(i): data.GetArray(i) for i in range(data.GetNumberOfArrays())}


def array_max(a, component=0):
    return max((a.GetComponent(i, component) for i in range(a.GetNumberOfTuples())), default=None)


def summary(path):
    m = read(path)
    pd, cd = arrays(m.GetPointData()), arrays(m.GetCellData())
    types = sorted({m.GetCellType(i) for i in range(m.GetNumberOfCells())})
    pts = [m.GetPoint(i) for i in range(m.GetNumberOfPoints())]
    out = {
        "points": m.GetNumberOfPoints(),
        "cells": m.GetNumberOfCells(),
        "cell_types": types,
        "point_data": sorted(pd),
        "cell_data": sorted(cd),
        "components": {k: v.GetNumberOfComponents() for k, v in {**pd, **cd}.items()},
        "finite": all(math.isfinite(c) for p in pts for c in p),
    }
    for name in ["radius", "material", "damage"]:
        if name in pd:
            out[f"max_{name}"] = array_max(pd[name])
    for name in ["wear_depth_m", "von_mises"]:
        if name in cd:
            out[f"max_{name}"] = array_max(cd[name])
    if "displacement" in pd:
        d = pd["displacement"]
        out["max_displacement_m"] = max(
            (math.sqrt(sum(d.GetComponent(i, c) ** 2 for c in range(3))) for i in range(d.GetNumberOfTuples())),
            default=0.0,
        )
    return out


def main(dir_):
    root = Path(dir_)
    files = []
    for ds in ET.parse(root / "series.pvd").getroot().iter("DataSet"):
        name = ds.get("file")
        files.append({"file": name, "time_s": float(ds.get("timestep")), "part": int(ds.get("part")),
                      **summary(root / name)})
    print(json.dumps({"files": files}))


if __name__ == "__main__":
    main(sys.argv[1])
