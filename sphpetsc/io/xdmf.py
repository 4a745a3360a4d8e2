"""XDMF 3 index of a run's HDF5 file (one Polyvertex grid per output time)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .common import _XDMF_NUMBER_TYPES, HDF5_NAME


@dataclass(frozen=True)
class _Dataset:
    """An HDF5 dataset as the XDMF sees it: path, dtype and global shape."""

    path: str
    dtype: np.dtype
    shape: tuple[int, ...]


def _data_item(parent: ET.Element, dataset: _Dataset) -> None:
    number_type, _ = _XDMF_NUMBER_TYPES[dataset.dtype.kind]
    if dataset.dtype.itemsize == 1 and number_type != "Float":
        number_type = "Char" if number_type == "Int" else "UChar"
    item = ET.SubElement(
        parent,
        "DataItem",
        Dimensions=" ".join(str(n) for n in dataset.shape),
        NumberType=number_type,
        Precision=str(dataset.dtype.itemsize),
        Format="HDF",
    )
    item.text = f"{HDF5_NAME}:{dataset.path}"


def _attribute(grid: ET.Element, name: str, dataset: _Dataset) -> None:
    components = dataset.shape[1] if len(dataset.shape) == 2 else 1
    kinds = {1: "Scalar", 2: "Vector", 3: "Vector", 6: "Tensor6", 9: "Tensor"}
    kind = kinds.get(components, "Matrix")
    attribute = ET.SubElement(grid, "Attribute", Name=name, AttributeType=kind, Center="Node")
    _data_item(attribute, dataset)


def _xdmf_text(
    *,
    n_particles: int,
    geometry: _Dataset,
    connectivity: _Dataset,
    static: Mapping[str, _Dataset],
    steps: Sequence[tuple[float, Mapping[str, _Dataset]]],
    time_unit: str,
) -> str:
    """XDMF 3 text: a temporal collection with one Polyvertex grid per output time."""
    root = ET.Element("Xdmf", Version="3.0")
    domain = ET.SubElement(root, "Domain")
    ET.SubElement(domain, "Information", Name="time_unit", Value=time_unit)
    collection = ET.SubElement(
        domain, "Grid", Name="particles", GridType="Collection", CollectionType="Temporal"
    )
    geometry_type = "XYZ" if geometry.shape[1] == 3 else "XY"
    for index, (time, fields) in enumerate(steps):
        grid = ET.SubElement(collection, "Grid", Name=f"step_{index:06d}", GridType="Uniform")
        ET.SubElement(grid, "Time", Value=repr(float(time)))
        topology = ET.SubElement(
            grid,
            "Topology",
            TopologyType="Polyvertex",
            NumberOfElements=str(n_particles),
            NodesPerElement="1",
        )
        _data_item(topology, connectivity)
        _data_item(ET.SubElement(grid, "Geometry", GeometryType=geometry_type), geometry)
        for name, dataset in {**static, **fields}.items():
            _attribute(grid, name, dataset)
    ET.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


