"""jaxim: thousands of tabular RL agents with competence-based intrinsic motivation, in JAX.

Importing jaxim gives XLA one CPU device per usable core (:func:`jaxim.devices.configure_cpu_devices`),
the layout that runs the engine fastest, unless the user chose another or JAX already runs.
"""

from .devices import configure_cpu_devices

configure_cpu_devices()

from .envs import GridWorld, make, make_from_layout  # noqa: E402  (after the device layout)

__version__ = "0.1.0"
__all__ = ["GridWorld", "make", "make_from_layout", "__version__"]
