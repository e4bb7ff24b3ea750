"""The paper's controllers: the dynamics library, the blocks a study wires, and the tools.

- ``controllers.dynamics``: spatial algebra, robot models, the Table-1 recursion, base parameters;
- ``controllers.blocks``: the control blocks studies wire (registered for ``cosim``);
- ``controllers.analysis``: linear analysis of the loops (python-control);
- ``controllers.audits``: the adaptive law's storage function as a ``cosim`` audit;
- ``controllers.tools``: command-line tools (``python -m controllers.tools.NAME``).

``controllers`` may import ``cosim``; never the reverse.
"""

from cosim.cache import use_numba_cache

use_numba_cache()  # before any njit(cache=True) below is defined: compiled code lives outside the tree
