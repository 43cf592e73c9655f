"""Run under ParaView's own Python (`xvfb-run -a pvbatch paraview_check.py SPEC.json OUT.json`):
open every output kind with ParaView's readers, report array names, component names, ranges,
a Calculator on component names, and render particles + screen + CG plane into one PNG.
tests/test_paraview.py writes SPEC (files, time, PNG path) and checks the report."""
import json
import sys

from paraview import servermanager as sm
from paraview.simple import (Calculator, CSVReader, GetActiveViewOrCreate, OpenDataFile, Render,
                             ResetCamera, SaveScreenshot, Show)


def arrays(data):
    """name -> {components: [...], n: tuples, range: [[lo, hi] per component]} of point + cell data."""
    out = {}
    for attr in (data.GetPointData(), data.GetCellData()):
        for i in range(attr.GetNumberOfArrays()):
            a = attr.GetArray(i)
            if a is None:
                continue
            nc = a.GetNumberOfComponents()
            out[a.GetName()] = {"components": [a.GetComponentName(k) for k in range(nc)] if nc > 1 else [],
                                "n": a.GetNumberOfTuples(), "range": [list(a.GetRange(k)) for k in range(nc)]}
    fd = data.GetFieldData()
    fields = {}
    for i in range(fd.GetNumberOfArrays()):
        a = fd.GetAbstractArray(i)
        fields[a.GetName()] = [a.GetValue(k) if hasattr(a, "GetValue") else None
                               for k in range(min(a.GetNumberOfValues(), 200))]
    return out, {k: [str(v) for v in vs] for k, vs in fields.items()}


def blocks(obj):
    """Leaf datasets of a (composite) data object, with names (block name or index path)."""
    if obj is None:
        return []
    if not obj.IsA("vtkCompositeDataSet"):
        return [("", obj)]
    it = obj.NewIterator()
    it.SkipEmptyNodesOn()
    it.InitTraversal()
    res = []
    while not it.IsDoneWithTraversal():
        d = it.GetCurrentDataObject()
        md = it.GetCurrentMetaData() if it.HasCurrentMetaData() else None
        name = md.Get(obj.NAME()) if md is not None and md.Has(obj.NAME()) else str(it.GetCurrentFlatIndex())
        if d is not None and d.IsA("vtkDataSet"):
            res.append((name, d))
        it.GoToNextItem()
    return res


def main(spec_path, out_path):
    spec = json.load(open(spec_path))
    t = spec["time"]
    report = {"version": sm.vtkSMProxyManager.GetVersionMajor() * 100 + sm.vtkSMProxyManager.GetVersionMinor(),
              "files": {}}
    readers = {}
    for kind, path in spec["files"].items():
        if kind == "csv":
            r = CSVReader(FileName=[path])
        else:
            r = OpenDataFile(path)
        r.UpdatePipeline(t)
        readers[kind] = r
        entry = {"reader": r.GetXMLName(), "times": list(getattr(r, "TimestepValues", []) or [])}
        data = sm.Fetch(r)
        if kind == "csv":
            cols = [data.GetColumnName(i) for i in range(data.GetNumberOfColumns())]
            entry["columns"] = cols
            entry["rows"] = data.GetNumberOfRows()
            z = data.GetColumnByName("z")
            entry["z_range"] = list(z.GetRange()) if z is not None else None
        else:
            entry["blocks"] = {}
            for name, d in blocks(data):
                arr, fields = arrays(d)
                entry["blocks"][name] = {"class": d.GetClassName(), "points": d.GetNumberOfPoints(),
                                         "bounds": list(d.GetBounds()), "arrays": arr, "field": fields}
        report["files"][kind] = entry
    # the Calculator: component names as ParaView spells them, no naming conflicts
    calc = Calculator(Input=readers["plane_pvd"])
    calc.ResultArrayName = "gamma_check"
    calc.Function = "velocity_gradient_dux_dz - shear_rate"
    calc.UpdatePipeline(t)
    d = blocks(sm.Fetch(calc))[0][1]
    a = d.GetPointData().GetArray("gamma_check")
    report["calculator"] = {"range": list(a.GetRange()) if a is not None else None}
    calc2 = Calculator(Input=readers["plane_pvd"])
    calc2.ResultArrayName = "speed_small"
    calc2.Function = "mag(velocity_small)"
    calc2.UpdatePipeline(t)
    d = blocks(sm.Fetch(calc2))[0][1]
    a = d.GetPointData().GetArray("speed_small")
    report["calculator_mag"] = {"range": list(a.GetRange()) if a is not None else None}
    # one frame: particles + screen + plane together
    view = GetActiveViewOrCreate("RenderView")
    view.ViewSize = [800, 500]
    view.ViewTime = t
    Show(readers["particles_pvd"], view)
    disp = Show(readers["plane_pvd"], view)
    try:
        from paraview.simple import ColorBy
        ColorBy(disp, ("POINTS", "volume_fraction"))
    except Exception as e:                      # noqa: BLE001
        report["colour_error"] = str(e)
    view.CameraPosition = [0.03, -0.3, 0.01]
    view.CameraFocalPoint = [0.03, 0.0, 0.01]
    view.CameraViewUp = [0, 0, 1]
    ResetCamera(view)
    Render(view)
    SaveScreenshot(spec["png"], view, ImageResolution=[800, 500])
    report["png"] = spec["png"]
    json.dump(report, open(out_path, "w"), indent=1)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
