"""Field export for ParaView (format coding only; the fields come from ``fom.postprocess``).

Writes one VTU per snapshot, a ParaView collection (.pvd) over time and an XDMF time
series (XML data, no HDF5 needed). Meshes are quadratic triangles (VTK triangle6) in
the meridian plane: x = r, y = z.
"""
from __future__ import annotations

from pathlib import Path

import meshio
import numpy as np

from oomech.io import atomic_path


def write_series(directory, points, cells, snapshots, times, stem="fields"):
    """points (n, 2); cells (ne, 6) triangle6; snapshots: list of (point_data, cell_data)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    pts3 = np.column_stack([points, np.zeros(len(points))])
    files = []
    for k, ((pdata, cdata), t) in enumerate(zip(snapshots, times)):
        name = directory / f"{stem}_{k:04d}.vtu"
        m = meshio.Mesh(pts3, [("triangle6", cells)], point_data=pdata,
                        cell_data={key: [val] for key, val in cdata.items()})
        with atomic_path(name, suffix=".vtu") as tmp:
            meshio.write(tmp, m, file_format="vtu")
        files.append((t, name.name))
    pvd = directory / f"{stem}.pvd"
    body = "\n".join(f'    <DataSet timestep="{t:.6g}" part="0" file="{f}"/>' for t, f in files)
    with atomic_path(pvd, suffix=".pvd") as tmp:
        tmp.write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
                       f"  <Collection>\n{body}\n  </Collection>\n</VTKFile>\n")
    xdmf = directory / f"{stem}.xdmf"
    with atomic_path(xdmf, suffix=".xdmf") as tmp:
        with meshio.xdmf.TimeSeriesWriter(tmp, data_format="XML") as w:
            w.write_points_cells(pts3, [("triangle6", cells)])
            for (pdata, cdata), t in zip(snapshots, times):
                w.write_data(float(t), point_data=pdata, cell_data={key: [val] for key, val in cdata.items()})
    return pvd, xdmf
