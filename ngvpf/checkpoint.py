"""Checkpoints as data: the state of a run in one versioned ``.npz`` file that loading cannot
execute.

Format (``FORMAT`` 2): a zip of numpy arrays (``numpy.savez_compressed``), read with
``allow_pickle=False``:

* ``__meta__``: UTF-8 JSON, ``{"format", "ngvpf", "ngsolve", "state"}``; ``state`` is the
  run's state (configuration, phase, stepper and ledger, problem and case scalars, history)
  with every array replaced by ``{"__array__": NAME}``;
* ``NAME``: those arrays (fields, the quadrature-point ``Cv``, ...), each by its name;
* ``__mesh__``: the mesh in netgen's own ``.vol`` format, as bytes;
* ``__sha256__``: the SHA-256 of the JSON and of every array, in name order.

A checkpoint is refused, with a message that says why, when it is not such a file, when its
digest does not match (the file was changed), or when it was written by another format,
ngvpf or NGSolve version (the dof numbering of a space is NGSolve's).  The file is written
atomically.
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from . import results

#: version of the file layout and of the state it holds (a run's state gains a key, e.g. a
#: ledger entry, in a new format: a checkpoint of the old one is refused, not half read)
FORMAT = 2


class CheckpointError(ValueError):
    """A checkpoint that cannot be used: unreadable, changed, or of another version."""


def split_arrays(obj: Any, arrays: dict, prefix: str = "a") -> Any:
    """``obj`` as JSON-able data with its numpy arrays moved into ``arrays`` (by name)."""
    if isinstance(obj, np.ndarray):
        name = f"{prefix}"
        arrays[name] = np.ascontiguousarray(obj)
        return {"__array__": name}
    if isinstance(obj, dict):
        return {str(k): split_arrays(v, arrays, f"{prefix}.{k}") for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [split_arrays(v, arrays, f"{prefix}.{i}") for i, v in enumerate(obj)]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def join_arrays(obj: Any, arrays) -> Any:
    """The inverse of :func:`split_arrays`."""
    if isinstance(obj, dict):
        if set(obj) == {"__array__"}:
            return np.array(arrays[obj["__array__"]])
        return {k: join_arrays(v, arrays) for k, v in obj.items()}
    if isinstance(obj, list):
        return [join_arrays(v, arrays) for v in obj]
    return obj


def _digest(meta: bytes, arrays: dict) -> str:
    h = hashlib.sha256(meta)
    for name in sorted(arrays):
        a = arrays[name]
        h.update(name.encode())
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def _versions() -> dict:
    import ngsolve as ngs

    from . import __version__
    return {"format": FORMAT, "ngvpf": __version__, "ngsolve": ngs.__version__}


def _mesh_bytes(mesh) -> bytes:
    with tempfile.TemporaryDirectory() as tmp:
        f = os.path.join(tmp, "mesh.vol")
        mesh.ngmesh.Save(f)
        return Path(f).read_bytes()


def _mesh_from_bytes(data: bytes):
    import ngsolve as ngs
    with tempfile.TemporaryDirectory() as tmp:
        f = os.path.join(tmp, "mesh.vol")
        Path(f).write_bytes(data)
        return ngs.Mesh(f)


def save(path: Path, state: dict, mesh) -> int:
    """Write ``state`` (JSON-able values and numpy arrays) and ``mesh`` to ``path``; returns the
    size in bytes."""
    arrays: dict = {}
    data = split_arrays(state, arrays)
    meta = json.dumps({**_versions(), "state": data}).encode()
    arrays["__mesh__"] = np.frombuffer(_mesh_bytes(mesh), dtype=np.uint8)
    digest = _digest(meta, arrays)
    buf = io.BytesIO()
    np.savez_compressed(buf, __meta__=np.frombuffer(meta, dtype=np.uint8),
                        __sha256__=np.array(digest), **arrays)
    raw = buf.getvalue()
    results.atomic_write_bytes(Path(path), raw)
    return len(raw)


def read_meta(path: Path) -> dict:
    """The versions and the JSON state of a checkpoint, without its arrays checked."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return json.loads(bytes(z["__meta__"]).decode())
    except Exception as err:                     # zip, key, JSON or decode errors
        raise CheckpointError(f"{path} is not a readable ngvpf checkpoint ({err})") from None


def load(path: Path) -> tuple[dict, Any]:
    """``(state, mesh)`` of the checkpoint at ``path``; refuses (:class:`CheckpointError`) a
    file that is not one, was changed, or is of another version."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            files = {k: z[k] for k in z.files}
    except Exception as err:
        raise CheckpointError(f"{path} is not a readable ngvpf checkpoint ({err})") from None
    try:
        meta_bytes = bytes(files.pop("__meta__"))
        digest = str(files.pop("__sha256__"))
        meta = json.loads(meta_bytes.decode())
    except Exception as err:
        raise CheckpointError(f"{path} is not an ngvpf checkpoint ({err})") from None
    if _digest(meta_bytes, files) != digest:
        raise CheckpointError(f"{path}: its content does not match its SHA-256 digest: the file "
                              f"was changed or damaged since it was written")
    want = _versions()
    for key in ("format", "ngvpf", "ngsolve"):
        if meta.get(key) != want[key]:
            raise CheckpointError(
                f"{path} was written by {key} {meta.get(key)!r}, this is {key} {want[key]!r}: "
                f"a checkpoint is resumed by the version that wrote it only (start the run over "
                f"with --overwrite, or resume it with that version)")
    mesh = _mesh_from_bytes(bytes(files.pop("__mesh__")))
    return join_arrays(meta["state"], files), mesh
