"""The learning engine: every agent's whole learning life in one compiled loop.

The package's parts (docs/design.md §4):

* :mod:`~jaxim.engine.spec` -- what a run is: :class:`Method`, :data:`METHODS`, :class:`Config`,
  :class:`Params`, and their validation;
* :mod:`~jaxim.engine.rules` -- the per-step learning rules as dispatch tables built from
  :mod:`jaxim.agents` (TD targets, epsilon schedules, intrinsic rewards), and
  :func:`register_intrinsic`;
* :mod:`~jaxim.engine.loop` -- the loop body, the thesis's Algorithm 2 plus the rules' hooks;
* :mod:`~jaxim.engine.lanes` -- the lane pool's machinery and the XLA:CPU workarounds;
* :mod:`~jaxim.engine.schedule` -- chunks and devices; :mod:`~jaxim.engine.order` -- the
  queue order the run learns from a pilot;
* :mod:`~jaxim.engine.results` -- :class:`Results` and merging;
* :mod:`~jaxim.engine.api` -- :func:`learn`, all of it in one call.
"""

from .api import learn
from .order import cost_order, pilot_order, settings_of
from .results import Results
from .rules import (INTRINSICS, SCHEDULES, TD_RULES, Intrinsic, Step, register_intrinsic)
from .schedule import compiled, default_devices, run_chunk, run_chunks
from .spec import (CPM_FIRST, METHODS, THESIS_METHODS, Config, Method, Params, episode_capacity,
                   make_params, positive_int, register_method, resolve_method, validate_config)

__all__ = ["CPM_FIRST", "INTRINSICS", "METHODS", "SCHEDULES", "TD_RULES", "THESIS_METHODS",
           "Config", "Intrinsic", "Method", "Params", "Results", "Step", "compiled",
           "cost_order", "default_devices", "episode_capacity", "learn", "make_params",
           "pilot_order", "positive_int",
           "register_intrinsic", "register_method", "resolve_method", "run_chunk", "run_chunks",
           "settings_of", "validate_config"]
