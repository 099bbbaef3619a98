"""The persistent XLA compilation cache of jaxim's command-line tools (docs/design.md §4.8).

A study or the report compiles each of its loops once per process; across processes JAX can keep
the compiled programs on disk and load them instead (a few milliseconds against seconds of
compiling). ``python -m jaxim.study`` and ``python -m jaxim.reproduce`` turn that on by default,
in one folder per user; ``import jaxim`` does not, because a library should not write to a
user's home folder unasked (a user who wants it calls :func:`enable`, or sets JAX's own
``JAX_COMPILATION_CACHE_DIR``).

Where the cache goes, first match wins:

1. the tools' ``--compile-cache PATH`` (or ``--compile-cache off``);
2. the environment variable ``JAXIM_COMPILE_CACHE`` (a folder, or ``off``);
3. JAX's own setting (``JAX_COMPILATION_CACHE_DIR`` or ``jax.config``), left as it is;
4. ``$XDG_CACHE_HOME/jaxim/xla``, or ``~/.cache/jaxim/xla`` without ``XDG_CACHE_HOME``.

The folder jaxim creates is private to its user (mode 0700): the files in it are programs this
process will run. Results never depend on the cache: a loaded program is the one a compile would
have produced. Every program is written (:data:`MIN_COMPILE_SECONDS`), unless the user set JAX's
own threshold (``JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS``).
"""

from __future__ import annotations

import os

ENV = "JAXIM_COMPILE_CACHE"
FLAG = "--compile-cache"
OFF = ("off", "none", "no", "0", "false")
#: Compile time below which a program is not written to the cache: none. Which programs
#: compile fast depends on the machine's load: with JAX's default of 1 s, or 0.1 s, a quick
#: study's second run still compiled 5-15 of its 21 programs (1.3 s of compiling on a loaded
#: machine), and writing a small entry costs about what loading it does.
MIN_COMPILE_SECONDS = 0.0


def default_folder(environ=None) -> str:
    """``$XDG_CACHE_HOME/jaxim/xla``, or ``~/.cache/jaxim/xla``."""
    environ = os.environ if environ is None else environ
    base = environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "jaxim", "xla")


def _jax_config():
    """JAX's configuration, where the cache is set."""
    # lazy: the report's parser reads FLAG and add_flag, and python -m jaxim.reproduce --help
    # starts without JAX (importing jax costs ~0.8 s, -X importtime)
    import jax

    return jax.config


def resolve(choice: str | None = None, environ=None) -> tuple[str | None, str]:
    """``(folder or None for off, where the choice came from)`` for the flag's value
    ``choice`` (None: not given), by the order of the module docstring."""
    environ = os.environ if environ is None else environ
    for value, source in ((choice, FLAG), (environ.get(ENV) or None, ENV)):
        if value is not None:
            if value.strip().lower() in OFF:
                return None, source
            return os.path.abspath(os.path.expanduser(value)), source
    config = _jax_config()
    if config.jax_compilation_cache_dir:
        return config.jax_compilation_cache_dir, "jax"
    return default_folder(environ), "default"


def enable(choice: str | None = None, environ=None) -> str | None:
    """Turn the persistent cache on (or off) as :func:`resolve` says, before anything compiles;
    returns the folder in use, or None. A folder that cannot be created leaves the cache off
    (a run never fails for want of a cache)."""
    config = _jax_config()
    folder, source = resolve(choice, environ)
    if source == "jax":
        return folder
    if folder is None:
        config.update("jax_enable_compilation_cache", False)
        return None
    try:
        os.makedirs(folder, mode=0o700, exist_ok=True)
    except OSError:
        config.update("jax_enable_compilation_cache", False)
        return None
    environ = os.environ if environ is None else environ
    config.update("jax_enable_compilation_cache", True)
    config.update("jax_compilation_cache_dir", folder)
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in environ:
        config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    return folder


def add_flag(parser) -> None:
    """The tools' ``--compile-cache PATH|off`` (read by :func:`enable`)."""
    parser.add_argument(
        FLAG, metavar="PATH|off", default=None,
        help="keep compiled programs in PATH so a second run skips compiling (default: "
             f"${ENV}, else JAX's own JAX_COMPILATION_CACHE_DIR, else "
             "$XDG_CACHE_HOME/jaxim/xla or ~/.cache/jaxim/xla); 'off' disables it")
