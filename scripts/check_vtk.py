#!/usr/bin/env python3
"""Reads a run's VTK, PVD and OBJ files with independent readers and checks them.

usage: check_vtk.py RUN_DIR

- particles.pvd (parsed as XML) lists every particles/frame_NNNN.vtu with the time that
  run.json records for that frame (relative 1e-9);
- each .vtu read by VTK itself (vtkXMLUnstructuredGridReader, what ParaView uses) and by
  meshio: point count, the arrays velocity(3) density pressure mass strain plastic_rate,
  and their values equal to the frame's PLY read by meshio (float32, exact);
- meshes.pvd (when there are meshes/frame_NNNN.vtp) with the same times; each .vtp read by
  VTK: points and triangles equal to the PLY mesh read by meshio, Normals and the point
  arrays speed, strain, plastic_rate equal to the PLY's vertex properties;
- each meshes/frame_NNNN.obj read by trimesh: the PLY's vertex and face counts, watertight,
  the same volume (relative 1e-5).

Prints one JSON line per file. Exits 1 when a check fails, 2 when vtk, meshio or trimesh
is missing (scripts/setup.sh installs them).
"""
import json
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

FRAME_ARRAYS = {"velocity": 3, "density": 1, "pressure": 1, "mass": 1, "strain": 1, "plastic_rate": 1}
MESH_ARRAYS = ["speed", "strain", "plastic_rate"]


def fail(msg):
    print(f"check_vtk.py: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def pvd_entries(path):
    root = ET.parse(path).getroot()
    if root.get("type") != "Collection":
        fail(f"{path}: not a VTK Collection")
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]


def main():
    try:
        import numpy as np
        import vtk
        from vtk.util.numpy_support import vtk_to_numpy
        import meshio
        import trimesh
    except ImportError as e:
        print(f"check_vtk.py: {e} (scripts/setup.sh installs vtk, meshio, trimesh)", file=sys.stderr)
        return 2
    run = Path(sys.argv[1])
    times = [f["time"] for f in json.loads((run / "run.json").read_text())["frames"]]
    entries = pvd_entries(run / "particles.pvd")
    vtus = sorted((run / "particles").glob("frame_*.vtu"))
    if len(entries) != len(vtus) or not vtus:
        fail(f"particles.pvd lists {len(entries)} files, particles/ holds {len(vtus)} .vtu")
    for t, rel in entries:
        n = int(Path(rel).stem.split("_")[1])
        if abs(t - times[n]) > 1e-9 * max(1.0, abs(times[n])):
            fail(f"{rel}: pvd time {t} but run.json says {times[n]}")
        path = run / rel
        r = vtk.vtkXMLUnstructuredGridReader()
        r.SetFileName(str(path))
        r.Update()
        grid = r.GetOutput()
        pd = grid.GetPointData()
        names = {pd.GetArrayName(i): pd.GetArray(i).GetNumberOfComponents() for i in range(pd.GetNumberOfArrays())}
        if names != FRAME_ARRAYS:
            fail(f"{rel}: VTK sees arrays {names}")
        ply = meshio.read(run / "particles" / f"frame_{n:04d}.ply")
        pts = vtk_to_numpy(grid.GetPoints().GetData())
        if pts.shape != ply.points.shape or not np.array_equal(pts, ply.points.astype(np.float32)):
            fail(f"{rel}: VTK points differ from the PLY frame's")
        if grid.GetNumberOfCells() != len(pts):
            fail(f"{rel}: {grid.GetNumberOfCells()} cells for {len(pts)} points")
        fd = grid.GetFieldData().GetArray("TIME")
        if fd is None or abs(fd.GetValue(0) - times[n]) > 1e-9 * max(1.0, abs(times[n])):
            fail(f"{rel}: TIME field data missing or not run.json's {times[n]}")
        m = meshio.read(path)
        if len(m.points) != len(pts):
            fail(f"{rel}: meshio reads {len(m.points)} points")
        pdp = ply.point_data
        want = {
            "velocity": np.stack([pdp["vx"], pdp["vy"], pdp["vz"]], axis=1),
            "density": pdp["density"], "pressure": pdp["pressure"], "mass": pdp["mass"],
            "strain": pdp["strain"], "plastic_rate": pdp["plastic_rate"],
        }
        for name, w in want.items():
            a = vtk_to_numpy(pd.GetArray(name))
            b = np.asarray(m.point_data[name])
            if not (np.array_equal(a, w.astype(np.float32)) and np.array_equal(b.reshape(a.shape), a)):
                fail(f"{rel}: array {name} differs between VTK, meshio and the PLY frame")
        print(json.dumps({"file": rel, "points": len(pts), "time": times[n], "arrays": sorted(names)}))
    vtps = sorted((run / "meshes").glob("frame_*.vtp")) if (run / "meshes").is_dir() else []
    if vtps:
        entries = pvd_entries(run / "meshes.pvd")
        if len(entries) != len(vtps):
            fail(f"meshes.pvd lists {len(entries)} files, meshes/ holds {len(vtps)} .vtp")
        for t, rel in entries:
            n = int(Path(rel).stem.split("_")[1])
            if abs(t - times[n]) > 1e-9 * max(1.0, abs(times[n])):
                fail(f"{rel}: pvd time {t} but run.json says {times[n]}")
            r = vtk.vtkXMLPolyDataReader()
            r.SetFileName(str(run / rel))
            r.Update()
            poly = r.GetOutput()
            ply = meshio.read(run / "meshes" / f"frame_{n:04d}.ply")
            pts = vtk_to_numpy(poly.GetPoints().GetData())
            tris = vtk_to_numpy(poly.GetPolys().GetConnectivityArray()).reshape(-1, 3)
            if not (np.array_equal(pts, ply.points.astype(np.float32)) and np.array_equal(tris, ply.cells_dict["triangle"])):
                fail(f"{rel}: points or triangles differ from the PLY mesh's")
            pd = poly.GetPointData()
            normals = vtk_to_numpy(pd.GetNormals())
            want_n = np.stack([ply.point_data[k] for k in ("nx", "ny", "nz")], axis=1)
            if not np.array_equal(normals, want_n.astype(np.float32)):
                fail(f"{rel}: Normals differ from the PLY's nx ny nz")
            for name in MESH_ARRAYS:
                arr = pd.GetArray(name)
                if arr is None or not np.array_equal(vtk_to_numpy(arr), ply.point_data[name].astype(np.float32)):
                    fail(f"{rel}: point array {name} missing or not the PLY's")
            print(json.dumps({"file": rel, "points": len(pts), "triangles": len(tris), "time": times[n],
                              "arrays": MESH_ARRAYS}))
    for obj in sorted((run / "meshes").glob("frame_*.obj")) if (run / "meshes").is_dir() else []:
        o = trimesh.load(obj, process=False, force="mesh")
        p = trimesh.load(obj.with_suffix(".ply"), process=False, force="mesh")
        if (len(o.vertices), len(o.faces)) != (len(p.vertices), len(p.faces)):
            fail(f"{obj.name}: {len(o.vertices)} vertices, {len(o.faces)} faces; the PLY has {len(p.vertices)}, {len(p.faces)}")
        if not (o.is_watertight and o.is_winding_consistent):
            fail(f"{obj.name}: not watertight or not consistently wound")
        if abs(o.volume - p.volume) > 1e-5 * abs(p.volume):
            fail(f"{obj.name}: volume {o.volume} but the PLY's is {p.volume}")
        vn = sum(1 for line in obj.open() if line.startswith("vn "))
        if vn != len(o.vertices):
            fail(f"{obj.name}: {vn} vertex normals for {len(o.vertices)} vertices")
        print(json.dumps({"file": f"meshes/{obj.name}", "vertices": len(o.vertices), "faces": len(o.faces),
                          "volume": o.volume}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
