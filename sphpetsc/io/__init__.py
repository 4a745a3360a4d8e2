"""What is written: run output (HDF5 + XDMF), probes, ``summary.json``, and the reader.

The layout is documented in ``docs/output.md``; :func:`load` is a public contract used by
scripts outside the project.
"""

from .common import FORMAT_NAME, FORMAT_VERSION, HDF5_NAME, SUMMARY_NAME, XDMF_NAME
from .probes import ProbeLocation, ProbeWriter, locate_probes, nearest_values, read_probes
from .reader import RunOutput, load, write_vtu
from .writer import RunWriter

__all__ = [
    "HDF5_NAME", "SUMMARY_NAME", "XDMF_NAME", "FORMAT_NAME", "FORMAT_VERSION",
    "ProbeLocation", "ProbeWriter", "RunOutput", "RunWriter", "load", "locate_probes",
    "nearest_values", "read_probes", "write_vtu",
]
