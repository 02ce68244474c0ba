"""RUN.xdmf: the run as a point cloud per frame, for ParaView and VisIt, over the H5MD datasets of RUN.h5.

XDMF 3 describes data that lives in HDF5 files; this one is a temporal collection of grids, one per frame: the
particle centres as the geometry (a polyvertex, one vertex per particle) and velocity, radius and the fixed flag as
point attributes. The numbers stay in RUN.h5: each frame's positions and velocities are HDF5 virtual datasets in
`/xdmf` that map slice k of `particles/all/{position,velocity}/value` (no copy), since readers such as meshio read a
whole dataset rather than XDMF hyperslabs. Radius and fixed are time-independent and referenced directly.
"""
from __future__ import annotations

from xml.sax.saxutils import escape

import h5py
import numpy as np

FRAME_SERIES = ("position", "velocity")
# XDMF's NumberType and Precision of a numpy dtype
_TYPES = {np.dtype(np.float64): ("Float", 8), np.dtype(np.int64): ("Int", 8), np.dtype(np.int8): ("Int", 1)}


def write_views(f: h5py.File, h5_name: str) -> str:
    """Add the per-frame virtual datasets to the open run `f` and return the XDMF text that points at them
    (the HDF5 file named `h5_name`, relative to the XDMF file beside it)."""
    g = f["particles/all"]
    frames, n = g["position/value"].shape[:2]
    views = f.require_group("xdmf")
    for name in FRAME_SERIES:
        source = h5py.VirtualSource(".", f"particles/all/{name}/value", shape=(frames, n, 3))   # '.': this file
        group = views.require_group(name)
        for k in range(frames):
            layout = h5py.VirtualLayout(shape=(n, 3), dtype=np.float64)
            layout[:] = source[k]
            group.create_virtual_dataset(f"{k:06d}", layout)

    def item(path, dataset):
        number, precision = _TYPES[np.dtype(dataset.dtype)]
        dims = " ".join(str(s) for s in dataset.shape)
        return (f'<DataItem Dimensions="{dims}" NumberType="{number}" Precision="{precision}" Format="HDF">'
                f'{escape(h5_name)}:{path}</DataItem>')

    times = g["position/time"][()]
    ids, radius, fixed = g["id"], g["radius"], g["fixed"]
    lines = ['<?xml version="1.0"?>', '<Xdmf Version="3.0">', "<Domain>",
             '<Grid Name="particles" GridType="Collection" CollectionType="Temporal">']
    for k, t in enumerate(times):
        position = views[f"position/{k:06d}"]
        velocity = views[f"velocity/{k:06d}"]
        lines += [f'<Grid Name="frame {k}" GridType="Uniform">', f'<Time Value="{float(t)!r}"/>',
                  f'<Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1">'
                  f'{item("/particles/all/id", ids)}</Topology>',
                  f'<Geometry GeometryType="XYZ">{item(position.name, position)}</Geometry>',
                  f'<Attribute Name="velocity" AttributeType="Vector" Center="Node">'
                  f'{item(velocity.name, velocity)}</Attribute>',
                  f'<Attribute Name="radius" AttributeType="Scalar" Center="Node">'
                  f'{item("/particles/all/radius", radius)}</Attribute>',
                  f'<Attribute Name="fixed" AttributeType="Scalar" Center="Node">'
                  f'{item("/particles/all/fixed", fixed)}</Attribute>',
                  "</Grid>"]
    lines += ["</Grid>", "</Domain>", "</Xdmf>", ""]
    return "\n".join(lines)
