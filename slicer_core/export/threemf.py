"""3MF package of a result with the Slice Extension: one slice stack, one slice per layer.

The package is written directly (an OPC zip of three parts); lib3mf reads it back in the
tests. Building it through lib3mf's Python binding took 3 s for a 1M-point / 200-layer
result (one ctypes call per vertex), against the 0.5 s an export may take.
"""

from __future__ import annotations

import io
import zipfile

import numpy as np
import orjson

from slicer_core.export.printable import (
    PrintLayer,
    bounds,
    decimals,
    millimetres_per_unit,
    number,
    printable_layers,
)
from slicer_core.result import SliceResult

CORE = "http://schemas.microsoft.com/3dmanufacturing/core/2015/02"
SLICE = "http://schemas.microsoft.com/3dmanufacturing/slice/2015/07"
MODEL_PATH = "3D/3dmodel.model"
_MODEL_TYPE = "application/vnd.ms-package.3dmanufacturing-3dmodel+xml"
_RELS_TYPE = "application/vnd.openxmlformats-package.relationships+xml"
_START_PART = "http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # fixed: the same result gives the same bytes
_CONTENT_TYPES = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    '<Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types">'
    f'<Default Extension="rels" ContentType="{_RELS_TYPE}"/>'
    f'<Default Extension="model" ContentType="{_MODEL_TYPE}"/></Types>\n'
)
_RELS = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    '<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">'
    f'<Relationship Target="/{MODEL_PATH}" Id="rel0" Type="{_START_PART}"/></Relationships>\n'
)
# the 12 triangles of a box whose 8 corners are numbered x + 2 y + 4 z, facing outwards
_BOX_TRIANGLES = (
    (0, 2, 3), (0, 3, 1), (4, 5, 7), (4, 7, 6), (0, 1, 5), (0, 5, 4),
    (2, 6, 7), (2, 7, 3), (0, 4, 6), (0, 6, 2), (1, 3, 7), (1, 7, 5),
)  # fmt: skip


def threemf_bytes(result: SliceResult) -> bytes:
    """The result as a 3MF package whose object is defined by its slices.

    The model is in millimetres. Its one ``<s:slicestack>`` starts at the bottom of the
    first slab (``zbottom``) and holds one ``<s:slice>`` per layer, ``ztop`` the top of
    its slab, an empty one for a layer with no section. Each closed section is one
    ``<s:polygon>`` that ends on its first vertex: outer rings counter-clockwise, holes
    clockwise, so that the extension's positive fill rule leaves holes empty. Open curves
    are not written. The object's mesh is its bounding box, marked
    ``meshresolution="lowres"`` (not for fabrication), and the model lists the Slice
    Extension as required.

    Parameters
    ----------
    result : SliceResult

    Returns
    -------
    bytes
        A zip (OPC package) of ``[Content_Types].xml``, ``_rels/.rels`` and the model.
    """
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as package:
        for name, text in (
            ("[Content_Types].xml", _CONTENT_TYPES.encode()),
            ("_rels/.rels", _RELS.encode()),
            (MODEL_PATH, model_xml(result)),
        ):
            info = zipfile.ZipInfo(name, _ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            package.writestr(info, text, compresslevel=1)
    return buffer.getvalue()


def model_xml(result: SliceResult) -> bytes:
    """The 3MF model part (``3D/3dmodel.model``) of `threemf_bytes`."""
    layers = printable_layers(result)
    scale = millimetres_per_unit(result)
    places = decimals(layers, significant=9)  # lib3mf keeps float32: 9 digits are plenty
    half = float(result.parameters.layer_thickness) / 2.0
    bottom = (layers[0].z - half) * scale if layers else 0.0
    head = (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        f'<model xmlns="{CORE}" xmlns:s="{SLICE}" unit="millimeter" xml:lang="en-US" '
        'requiredextensions="s">\n'
        '<metadata name="Application">slicer</metadata>\n<resources>\n'
        f'<s:slicestack id="1" zbottom="{number(bottom, places)}">\n'
    )
    tail = (
        "</s:slicestack>\n"
        '<object id="2" type="model" name="slicer result" s:slicestackid="1" '
        f's:meshresolution="lowres">\n{_box_mesh(layers, bottom, scale, places)}</object>\n'
        '</resources>\n<build><item objectid="2"/></build>\n</model>\n'
    )
    slices = [_slice(layer, scale, places) for layer in layers]
    return b"".join([head.encode(), *slices, tail.encode()])


def _slice(layer: PrintLayer, scale: float, places: int) -> bytes:
    """One ``<s:slice>``: every ring's vertices once, each polygon closing on its start.

    The numbers are written by orjson (shortest round trip of each value rounded to
    ``places`` decimals) and spliced into the markup by byte replacement: neither a
    number nor orjson's array text holds ``"``, ``<`` or ``>``, and a comma only
    between values.
    """
    top = f'<s:slice ztop="{number(layer.top * scale, places)}"'.encode()
    if not layer.rings:
        return top + b"/>\n"
    points = np.round(np.concatenate(layer.rings) * scale, places) + 0.0  # no -0
    pairs = orjson.dumps(points, option=orjson.OPT_SERIALIZE_NUMPY)[2:-2]  # x,y],[x,y
    vertices = pairs.replace(b"],[", b'"/><s:vertex x="').replace(b",", b'" y="')
    parts = [top, b'>\n<s:vertices><s:vertex x="', vertices, b'"/></s:vertices>\n']
    start = 0
    for ring in layer.rings:
        following = np.arange(start + 1, start + len(ring) + 1)
        following[-1] = start
        indices = orjson.dumps(following, option=orjson.OPT_SERIALIZE_NUMPY)[1:-1]
        parts.append(b'<s:polygon startv="%d"><s:segment v2="' % start)
        parts.append(indices.replace(b",", b'"/><s:segment v2="'))
        parts.append(b'"/></s:polygon>\n')
        start += len(ring)
    parts.append(b"</s:slice>\n")
    return b"".join(parts)


def _box_mesh(layers: tuple[PrintLayer, ...], bottom: float, scale: float, places: int) -> str:
    """The low-resolution mesh: the sections' bounding box (empty without any section)."""
    box = bounds(layers)
    if box is None:
        return "<mesh><vertices/><triangles/></mesh>\n"
    low, high = box * scale
    z_values = (bottom, layers[-1].top * scale)
    vertices = "".join(
        f'<vertex x="{number(float((low, high)[i & 1][0]), places)}" '
        f'y="{number(float((low, high)[i >> 1 & 1][1]), places)}" '
        f'z="{number(float(z_values[i >> 2 & 1]), places)}"/>'
        for i in range(8)
    )
    triangles = "".join(f'<triangle v1="{a}" v2="{b}" v3="{c}"/>' for a, b, c in _BOX_TRIANGLES)
    return f"<mesh><vertices>{vertices}</vertices><triangles>{triangles}</triangles></mesh>\n"
