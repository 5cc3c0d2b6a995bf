"""A simulator's whole state as plain data, and back: what a training checkpoint stores so that a
resumed run continues mid-episode exactly where it stopped.

:func:`snapshot` takes what pickling a :class:`~marl_atc.sim.BatchedAirspace` takes (its
``__getstate__``: every state array, the traffic queues, the finished-aircraft records, the
pair module's state and caches, each airspace's numpy generator) and writes it as nested
plain containers, numbers, strings and numpy arrays - no pickled objects - so that a file
holding it can be loaded without running code (``torch.load(weights_only=True)`` once the
arrays are stored as tensors).  :func:`restore` writes such a snapshot into a simulator built
from the same config, and the two then step identically, bit for bit.

Left out: the config and the traffic mode built from it (``config``, ``traffic_mode``): they
come from the simulator restored into, whose config must equal the snapshot's source.

Encoding: ``None``, ``bool``, ``int``, ``float`` and ``str`` stay as they are, ``list`` stays a
list; everything else is a dict with the key ``"kind"``:

* ``array``: a numpy array (``data``, a copy); ``scalar``: a numpy scalar (``data``, 0-d);
* ``tuple`` / ``dict``: ``items`` (a dict's as ``[key, value]`` pairs, keys encoded too);
* ``rng``: a numpy ``Generator`` (``state``: its bit generator's state dict);
* ``object``: an instance of a class of :mod:`marl_atc.sim` (``class``: module and name;
  ``state``: its attribute dict, or ``items`` for a named tuple) - only this package's classes
  are ever rebuilt, and without calling their constructors;
* ``ref``: the ``id``-th object already encoded (shared references stay shared, as in pickle).
"""

from __future__ import annotations

import importlib
from typing import Any

import numpy as np

from .core import BatchedAirspace

__all__ = ["restore", "snapshot"]

#: ``__getstate__`` entries that a snapshot does not hold (rebuilt from the config).
_FROM_CONFIG = ("config", "traffic_mode")
#: The only package whose classes :func:`_decode` rebuilds.
_PACKAGE = "marl_atc.sim."
_PRIMITIVES = (type(None), bool, int, float, str)


def snapshot(sim: BatchedAirspace) -> dict[str, Any]:
    """The state of ``sim`` as plain data (see the module docstring); ``sim`` is not changed
    and the snapshot shares no array with it."""
    state = {k: v for k, v in sim.__getstate__().items() if k not in _FROM_CONFIG}
    return {"n_airspaces": sim.n_airspaces, "state": _Encoder().encode(state)}


def restore(sim: BatchedAirspace, snap: dict[str, Any]) -> None:
    """Put ``sim`` in the state of :func:`snapshot` ``snap`` (taken from a simulator of the same
    config; ``sim`` keeps its own config and traffic mode).

    Raises:
        ValueError: ``snap`` is of another number of airspaces, or not a snapshot.
    """
    if snap.get("n_airspaces") != sim.n_airspaces:
        raise ValueError(f"the snapshot holds {snap.get('n_airspaces')!r} airspaces, the "
                         f"simulator {sim.n_airspaces}")
    state = _Decoder().decode(snap["state"])
    if not isinstance(state, dict):
        raise ValueError("not a simulator snapshot (its state is not a dict)")
    kept = {k: v for k, v in sim.__getstate__().items() if k in _FROM_CONFIG}
    sim.__setstate__({**state, **kept})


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
        if isinstance(obj, list):
            return {"kind": "list", "items": [self.encode(v) for v in obj]}
        if type(obj) is tuple:
            return {"kind": "tuple", "items": [self.encode(v) for v in obj]}
        if type(obj) is dict:
            return {"kind": "dict", "items": [[self.encode(k), self.encode(v)]
                                              for k, v in obj.items()]}
        cls = type(obj)
        name = f"{cls.__module__}:{cls.__qualname__}"
        if not cls.__module__.startswith(_PACKAGE):
            raise TypeError(f"cannot store a {name} as plain data")
        if isinstance(obj, tuple):          # a named tuple of this package
            return {"kind": "object", "class": name, "items": [self.encode(v) for v in obj]}
        own = getattr(cls, "__getstate__", None) is not getattr(object, "__getstate__", None)
        state = obj.__getstate__() if own else dict(vars(obj))
        return {"kind": "object", "class": name, "state": self.encode(state)}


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
            return self._object(data)
        raise ValueError(f"not a simulator snapshot entry: kind {kind!r}")

    def _object(self, data: dict[str, Any]) -> Any:
        module, _, qualname = data["class"].partition(":")
        if not module.startswith(_PACKAGE):
            raise ValueError(f"a snapshot may only hold classes of {_PACKAGE[:-1]}, not "
                             f"{data['class']}")
        cls: Any = importlib.import_module(module)
        for part in qualname.split("."):
            cls = getattr(cls, part)
        if "items" in data:                  # a named tuple
            return self._keep(data, cls._make(self.decode(v) for v in data["items"]))
        obj = self._keep(data, cls.__new__(cls))
        state = self.decode(data["state"])
        if getattr(cls, "__setstate__", None) is not None:
            obj.__setstate__(state)
        else:
            vars(obj).update(state)
        return obj

    def _keep(self, data: dict[str, Any], obj: Any) -> Any:
        self.objects[data["id"]] = obj
        return obj
