"""A simulator's state as plain data, and back: what a training checkpoint stores so that a
resumed run continues mid-episode exactly where it stopped.

:func:`snapshot` stores the :class:`~marl_atc.sim.state.SimState` of a simulator by its field
list (``dataclasses.fields(SimState)``), with the format version
:data:`~marl_atc.sim.state.FORMAT_VERSION`, as nested plain containers, numbers, strings and
numpy arrays — no pickled objects — so that a file holding it can be loaded without running code
(``torch.load(weights_only=True)`` once the arrays are stored as tensors).  :func:`restore`
writes such a snapshot into a simulator built from the same config, and the two then step
identically, bit for bit.  Nothing but the state is stored: the config, the traffic mode, the
step's constants and every cache come from the simulator restored into.

Encoding: ``None``, ``bool``, ``int``, ``float`` and ``str`` stay as they are; everything else
is a dict with the key ``"kind"``:

* ``array``: a numpy array (``data``, a copy); ``scalar``: a numpy scalar (``data``, 0-d);
* ``list`` / ``tuple`` / ``dict``: ``items`` (a dict's as ``[key, value]`` pairs);
* ``rng``: a numpy ``Generator`` (``state``: its bit generator's state dict);
* ``object``: one of the state's own types (:data:`_TYPES`, by name), with its ``fields``
  (a dataclass: its fields less its ``CACHES``);
* ``ref``: the ``id``-th object already encoded (shared references stay shared, as in pickle:
  the record log's blocks are shared by the airspaces of one note).

A snapshot of another format version is refused with a :class:`ValueError` that says so: format
1 was the simulator's raw attribute dict, before ``SimState``; format 2 the ``SimState`` of the
ideal world (without the world options' pending actions, non-compliance row and gusts).
A format-3 snapshot saved before the response option (without ``speed_cmd_mps``) restores with
no speed commands (:data:`_ADDED`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from .core import BatchedAirspace
from .pair_state import Neighbours, PairState
from .records import RecordLog
from .state import FORMAT_VERSION, SimState
from .traffic import SpawnQueue

__all__ = ["restore", "snapshot"]

_PRIMITIVES = (type(None), bool, int, float, str)
#: The only classes a snapshot holds besides numpy's, by name.
_TYPES = {cls.__name__: cls for cls in (SpawnQueue, RecordLog, PairState, Neighbours)}
_FIELDS = tuple(f.name for f in dataclasses.fields(SimState))
#: Fields added within the current format, with how a snapshot saved before them fills them
#: from its decoded fields: ``speed_cmd_mps`` (the response option's speed commands) is empty
#: in a snapshot of the world without it, and the step gives it the rows its world needs.
_ADDED = {"speed_cmd_mps": lambda f: np.zeros((0, *f["fbuf"].shape[1:]))}


def snapshot(sim: BatchedAirspace) -> dict[str, Any]:
    """The state of ``sim`` as plain data (see the module docstring); ``sim`` is not changed
    and the snapshot shares no array with it."""
    enc = _Encoder()
    return {"format": FORMAT_VERSION, "n_airspaces": sim.n_airspaces,
            "fields": {name: enc.encode(getattr(sim.state, name)) for name in _FIELDS}}


def restore(sim: BatchedAirspace, snap: dict[str, Any]) -> None:
    """Put ``sim`` in the state of :func:`snapshot` ``snap`` (taken from a simulator of the same
    config; ``sim`` keeps its own config, traffic mode and caches).

    Raises:
        ValueError: ``snap`` is of another format version or number of airspaces, its field
            list is not :class:`~marl_atc.sim.state.SimState`'s, or it is not a snapshot.
    """
    if not isinstance(snap, dict):
        raise ValueError(f"not a simulator snapshot: a {type(snap).__name__}")
    version = snap.get("format", 1 if "state" in snap else None)
    if version != FORMAT_VERSION:
        raise ValueError(f"the simulator snapshot is of format {version!r}; this version reads "
                         f"format {FORMAT_VERSION} (format 1 was saved before the simulator kept "
                         "its state as SimState, format 2 before the world options): a "
                         "checkpoint that holds it cannot resume "
                         "mid-episode here; start the run again, or initialise from its weights")
    if snap.get("n_airspaces") != sim.n_airspaces:
        raise ValueError(f"the snapshot holds {snap.get('n_airspaces')!r} airspaces, the "
                         f"simulator {sim.n_airspaces}")
    stored = snap.get("fields", {})
    added = {name for name in _ADDED if name not in stored}
    if set(stored) != set(_FIELDS) - added:
        missing, extra = sorted(set(_FIELDS) - set(stored)), sorted(set(stored) - set(_FIELDS))
        raise ValueError(f"the snapshot's fields are not SimState's: missing {missing}, "
                         f"unknown {extra}")
    dec = _Decoder()
    values = {name: dec.decode(stored[name]) for name in _FIELDS if name not in added}
    values.update({name: _ADDED[name](values) for name in added})
    sim.state = SimState(**values)
    sim._c = sim._consts()


def _fields_of(obj: Any) -> dict[str, Any]:
    """What a snapshot keeps of one of :data:`_TYPES`."""
    if isinstance(obj, RecordLog):
        return {"parts": obj.parts}
    caches = getattr(obj, "CACHES", ())
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj) if f.name not in caches}


def _rebuild(cls: type, values: dict[str, Any]) -> Any:
    """An instance of one of :data:`_TYPES` from :func:`_fields_of`'s values."""
    if cls is RecordLog:
        log = RecordLog(0)
        log.parts = values["parts"]
        return log
    return cls(**values)


class _Encoder:
    """One snapshot's encoding, with its table of objects already written."""

    def __init__(self) -> None:
        self.seen: dict[int, int] = {}
        self.keep_alive: list[Any] = []   # ids stay unique while the encoding runs

    def encode(self, obj: Any) -> Any:
        if type(obj) in _PRIMITIVES:        # exactly: numpy's float64 is a float subclass
            return obj
        if id(obj) in self.seen:
            return {"kind": "ref", "id": self.seen[id(obj)]}
        self.seen[id(obj)] = len(self.seen)
        self.keep_alive.append(obj)
        return {**self._encode_new(obj), "id": self.seen[id(obj)]}

    def _encode_new(self, obj: Any) -> dict[str, Any]:
        if isinstance(obj, np.ndarray):
            if obj.dtype.hasobject:
                raise TypeError("object arrays cannot be stored as plain data")
            return {"kind": "array", "data": obj.copy()}
        if isinstance(obj, np.generic):
            return {"kind": "scalar", "data": np.asarray(obj).copy()}
        if isinstance(obj, np.random.Generator):
            return {"kind": "rng", "state": obj.bit_generator.state}
        if type(obj) in (list, tuple):
            return {"kind": type(obj).__name__, "items": [self.encode(v) for v in obj]}
        if type(obj) is dict:
            return {"kind": "dict", "items": [[self.encode(k), self.encode(v)]
                                              for k, v in obj.items()]}
        name = type(obj).__name__
        if _TYPES.get(name) is not type(obj):
            raise TypeError(f"a simulator snapshot cannot hold a {type(obj).__qualname__}")
        return {"kind": "object", "class": name,
                "fields": {k: self.encode(v) for k, v in _fields_of(obj).items()}}


class _Decoder:
    """One snapshot's decoding, with its table of objects already rebuilt."""

    def __init__(self) -> None:
        self.objects: dict[int, Any] = {}

    def decode(self, data: Any) -> Any:
        if isinstance(data, _PRIMITIVES):
            return data
        kind = data["kind"]
        if kind == "ref":
            return self.objects[data["id"]]
        if kind == "array":
            return self._keep(data, np.array(data["data"], copy=True))
        if kind == "scalar":
            return self._keep(data, np.asarray(data["data"])[()])
        if kind == "rng":
            state = data["state"]
            bit_generator = getattr(np.random, state["bit_generator"])()
            bit_generator.state = state
            return self._keep(data, np.random.Generator(bit_generator))
        if kind in ("list", "tuple"):
            items = self._keep(data, [])
            items.extend(self.decode(v) for v in data["items"])
            return self._keep(data, tuple(items)) if kind == "tuple" else items
        if kind == "dict":
            out = self._keep(data, {})
            out.update((self.decode(k), self.decode(v)) for k, v in data["items"])
            return out
        if kind == "object":
            cls = _TYPES.get(data["class"])
            if cls is None:
                raise ValueError(f"a simulator snapshot may not hold a {data['class']!r}")
            values = {k: self.decode(v) for k, v in data["fields"].items()}
            return self._keep(data, _rebuild(cls, values))
        raise ValueError(f"not a simulator snapshot entry: kind {kind!r}")

    def _keep(self, data: dict[str, Any], obj: Any) -> Any:
        self.objects[data["id"]] = obj
        return obj
