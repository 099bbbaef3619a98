"""The chunk store behind ``--resume`` (docs/design.md §4.8): a finished chunk's arrays in one
verified array file named by a fingerprint of what produced it, an optional HMAC under
``JAXIM_CHUNK_KEY``, and the checks a chunk must pass before it is used (the numbers possible
for its world and config).

Everything here is plain data: a chunk is a dict of NumPy arrays and a record; the world and
the config are read through their attributes (``content_key``, ``terminal_names``,
``terminal_rewards``, ``wall_reward``, ``trap_reward``, ``num_states``, ``num_actions``,
``mechanic``; ``episodes``, ``horizon``, ``return_q``), so this module imports nothing of
jaxim above :mod:`jaxim.io`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import hmac
import json
import os
from typing import Callable

import numpy as np

from . import FileCheckError, read_text
from .arrays import checksum, read_arrays, write_arrays

#: Bump when what a chunk holds changes: old chunk files then get other names and are not used.
CHUNK_FORMAT = "chunk/4"
#: The environment variables that hold the key of keyed chunks (the key, or a file holding it).
CHUNK_KEY_ENV, CHUNK_KEY_FILE_ENV = "JAXIM_CHUNK_KEY", "JAXIM_CHUNK_KEY_FILE"
#: The arrays every run's results have, and those that count (integers).
EPISODE_ARRAYS = ("returns", "intrinsic", "steps", "terminal", "epsilon")
STATE_ARRAYS = ("visits", "last_visit")
COUNTS = ("steps", "terminal", "visits", "last_visit")
#: The prefix of the agents' parameters a chunk file carries beside its results.
PARAM_PREFIX = "param_"


class ChunkRejected(UserWarning):
    """A chunk file that does not verify (``path``, ``reason``): set aside and recomputed."""

    def __init__(self, path: str, reason: str):
        super().__init__(f"chunk {path} is not used: {reason}; it is set aside as "
                         f"{os.path.basename(path)}.rejected and recomputed")
        self.path, self.reason = path, reason


def fingerprint(content_key, config: dict, params, idx) -> str:
    """The name of a chunk: the world (its ``content_key``), the config (a dict of its fields,
    ``return_q`` as the caller asked), and the chunk's agents' parameters and seeds, in queue
    order. The precision is hashed where it is float64 (the float32 default is left out, so
    float32 chunk names are those of the config's other fields alone)."""
    h = hashlib.sha256(CHUNK_FORMAT.encode())
    h.update(repr(content_key).encode())
    config = dict(config)
    if config.get("precision") == "float32":
        del config["precision"]
    h.update(repr(config).encode())
    for p in params:
        h.update(np.ascontiguousarray(np.asarray(p)[idx]).tobytes())
    return h.hexdigest()[:20]


def config_fields(cfg) -> dict:
    """A config dataclass as the dict :func:`fingerprint` hashes."""
    return dataclasses.asdict(cfg)


def chunk_params(params, idx) -> dict:
    """The chunk's agents' parameters as arrays ``param_<name>`` (a NamedTuple of arrays)."""
    return {f"{PARAM_PREFIX}{k}": np.asarray(v)[idx] for k, v in params._asdict().items()}


def chunk_key() -> bytes | None:
    """The chunk key from ``JAXIM_CHUNK_KEY`` or the file ``JAXIM_CHUNK_KEY_FILE`` names; None
    when neither is set (chunks then carry only their checksum)."""
    if os.environ.get(CHUNK_KEY_ENV):
        return os.environ[CHUNK_KEY_ENV].encode()
    path = os.environ.get(CHUNK_KEY_FILE_ENV)
    if not path:
        return None
    key = read_text(path, 4096, CHUNK_KEY_FILE_ENV).strip().encode()
    if not key:
        raise FileCheckError(path, f"{CHUNK_KEY_FILE_ENV} names an empty key file")
    return key


def mac(key: bytes, arrays: dict, meta: dict) -> str:
    """HMAC-SHA256 under ``key`` of a chunk's array checksum and its record (but the HMAC)."""
    record = json.dumps({k: v for k, v in meta.items() if k != "hmac"}, sort_keys=True)
    return hmac.new(key, f"{checksum(arrays)}|{record}".encode(), "sha256").hexdigest()


def check_chunk_mac(arrays: dict, meta: dict, key: bytes | None, bad: Callable) -> None:
    """With a chunk ``key``, ``bad(reason)`` unless the chunk's HMAC is the key's over its
    arrays and record: an unkeyed chunk, or one keyed otherwise, is refused."""
    if key is None:
        return
    if "hmac" not in meta:
        bad(f"carries no HMAC, and a chunk key is set ({CHUNK_KEY_ENV}): written without it")
    if not hmac.compare_digest(str(meta["hmac"]), mac(key, arrays, meta)):
        bad("its HMAC does not match the chunk key (forged, or written under another key)")


def write_results(path: str, arrays: dict, scalars: dict, meta: dict, extra: dict,
                  key: bytes | None = None) -> None:
    """A run's ``arrays`` (``q`` absent when not kept), its counters ``scalars`` and
    ``extra`` arrays (a chunk's parameters) in one verified file, atomically; keyed with
    ``key``."""
    arrays = {**arrays, **extra}
    meta = {**meta, **scalars, "has_q": "q" in arrays}
    if key is not None:
        meta["hmac"] = mac(key, arrays, meta)
    write_arrays(path, arrays, meta)


def read_results(path: str) -> tuple[dict, dict, dict, dict]:
    """What :func:`write_results` wrote, verified (:func:`jaxim.io.read_arrays`): ``(fields,
    extras, meta, arrays)``, the run's own arrays and counters, the per-episode statistics
    beyond :data:`EPISODE_ARRAYS` (a world's mechanic's), the record and every array. Raises
    :class:`FileCheckError` naming the file for anything else."""
    arrays, meta = read_arrays(path)
    need = list(EPISODE_ARRAYS + STATE_ARRAYS) + (["q"] if meta.get("has_q", True) else [])
    missing = [n for n in need if n not in arrays]
    if missing:
        raise FileCheckError(path, f"is not a saved Results: arrays {missing} are missing")
    try:
        scalars = {k: int(meta[k]) for k in ("useful_steps", "lane_steps")}
    except (KeyError, TypeError, ValueError):
        raise FileCheckError(path, "is not a saved Results: useful_steps/lane_steps missing")
    own = EPISODE_ARRAYS + STATE_ARRAYS + ("q",)
    fields = {n: arrays.get(n) for n in own}
    extras = {k: v for k, v in arrays.items()
              if k not in own and not k.startswith(PARAM_PREFIX)}
    return {**fields, **scalars}, extras, meta, arrays


def check_chunk(res, arrays: dict, meta: dict, env, cfg, params: dict, want: str,
                key: bytes | None, bad: Callable) -> None:
    """``bad(reason)`` unless the chunk read back is the one asked for: its record names the
    fingerprint ``want`` (and the key's HMAC), these agents' ``params``, Q tables exactly when
    ``cfg.return_q``, the shapes and kinds this world and config give (the world's mechanic's
    statistics, no more, no fewer) and possible numbers (:func:`check_plausible`)."""
    if meta.get("kind") != "chunk" or meta.get("fingerprint") != want:
        bad(f"records fingerprint {meta.get('fingerprint')!r}, not {want!r} (a file "
            "of another chunk, renamed or copied here)")
    check_chunk_mac(arrays, meta, key, bad)
    for k, v in params.items():
        if k not in arrays or not np.array_equal(arrays[k], v) or arrays[k].dtype != v.dtype:
            bad(f"records other agents' {k[len(PARAM_PREFIX):]} than this chunk's")
    if cfg.return_q != (res.q is not None):
        bad("Q tables " + ("missing" if cfg.return_q else "present") + " against the config")
    mech = env.mechanic
    stats = () if mech is None else mech.statistics
    if sorted(res.extras) != sorted(stats):
        bad(f"holds the statistics {sorted(res.extras)}, this world's are {sorted(stats)}")
    n, e = len(params[f"{PARAM_PREFIX}seed"]), cfg.episodes
    shapes = {**{k: (n, e) for k in EPISODE_ARRAYS}, **{k: (n, env.num_states)
                                                        for k in STATE_ARRAYS},
              "q": (n, env.num_states, env.num_actions)}
    for k, shape in shapes.items():
        a = getattr(res, k)
        if a is None:
            continue
        if a.shape != shape:
            bad(f"{k} has shape {a.shape}, expected {shape}")
        if np.issubdtype(a.dtype, np.integer) != (k in COUNTS):
            bad(f"{k} has dtype {a.dtype}")
    for k, a in res.extras.items():
        if a.shape != (n, e) or not np.issubdtype(a.dtype, np.integer):
            bad(f"{k} is {a.dtype}{list(a.shape)}, expected integers of shape {(n, e)}")
    check_plausible(res, env, cfg, bad)


def check_plausible(res, env, cfg, bad: Callable) -> None:
    """Numbers no run of this world and config can give (a forged or corrupted chunk)."""
    e = cfg.episodes
    if ((res.steps < 1) | (res.steps > cfg.horizon)).any():
        bad(f"steps outside [1, horizon={cfg.horizon}]")
    if ((res.terminal < -1) | (res.terminal >= len(env.terminal_names))).any():
        bad(f"terminal indices outside [-1, {len(env.terminal_names)})")
    mech = env.mechanic
    for k in (() if mech is None else mech.tallies):  # a count of events, at most one a step
        if ((res.extras[k] < 0) | (res.extras[k] > res.steps)).any():
            bad(f"{k} outside [0, steps]")
    for k, (lo, hi) in ({} if mech is None else mech.limits).items():
        if k in res.extras and ((res.extras[k] < lo) | (res.extras[k] >= hi)).any():
            bad(f"{k} outside [{lo}, {hi})")
    if not ((res.epsilon >= 0) & (res.epsilon <= 1)).all():
        bad("epsilon outside [0, 1]")
    if ((res.last_visit < -1) | (res.last_visit >= e)).any() or (res.visits < 0).any():
        bad("visit records out of range")
    # every step enters one state, and every episode's start is counted
    steps = res.steps.astype(np.int64)
    if not np.array_equal(res.visits.astype(np.int64).sum(axis=1), steps.sum(axis=1) + e):
        bad("visit counts do not add up to the steps taken")
    per_step = max(abs(env.wall_reward), abs(env.trap_reward))
    bound = steps * per_step + float(np.abs(env.terminal_rewards).max(initial=0.0))
    if not (np.isfinite(res.returns).all() and (np.abs(res.returns) <= bound + 1e-3 * bound
                                                + 1e-3).all()):
        bad("returns beyond what this world's rewards allow")
    for k in [k for k in ("intrinsic", "q") if getattr(res, k) is not None]:
        if not np.isfinite(getattr(res, k)).all():
            bad(f"{k} not finite")
    if res.useful_steps != int(steps.sum()) or res.lane_steps < res.useful_steps:
        bad("step counters do not match the steps")
