"""The FMPy bridge: FMI 2.0 and 3.0 co-simulation and model-exchange FMUs as blocks.

- ``files``: :func:`open_fmu` checks an FMU file before anything runs (a zip,
  safe entry paths, a valid model description, co-simulation or model
  exchange, a binary for this platform) and extracts it;
- ``ports``: the FMU's inputs and outputs as typed ports (``q[1]``...``q[4]``
  become one port ``q`` of size 4), power pairs, and a study's port maps;
- ``exchange``: a model-exchange FMU's CVode solver and FMI event loop, one
  period per firing;
- ``settings``: parameters and start values from the study, checked against
  the variables' types;
- ``messages``: the FMU's log, routed to its block;
- ``prototypes``: FMPy's FMU classes with the C functions' prototypes worked
  out once per class, not per instance;
- ``block``: :class:`FmuBlock` steps the FMU. Value references are resolved
  once; the per-tick path calls the FMU's C functions through FMPy's loaded
  library with preallocated buffers that alias the master's signal memory,
  so no value is copied in Python when ports are contiguous. Every status is
  checked: Warning is logged, Discard/Error/Fatal raise with the FMU's own
  log messages.

The FMI version is handled in this package and nowhere else.
"""

from .block import FmuBlock
from .files import FmuFile, binary_platform, open_fmu, sha256_file
from .ports import PortMap, group_ports, parse_port_maps, power_ports

__all__ = [
    "FmuBlock",
    "FmuFile",
    "PortMap",
    "binary_platform",
    "group_ports",
    "open_fmu",
    "parse_port_maps",
    "power_ports",
    "sha256_file",
]
