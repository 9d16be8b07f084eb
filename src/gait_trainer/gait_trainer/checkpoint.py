"""Checkpoints: population, generation, RNG states and history saved together, atomically."""
from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

FORMAT = "climber-ga-checkpoint/2"
#: formats :func:`load` reads (1: every array stored as it is, zip-compressed)
READABLE = ("climber-ga-checkpoint/1", FORMAT)


def save(path: str | Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> Path:
    """Write arrays and JSON metadata to one ``.npz`` file, replacing any old one atomically.

    0/1 ``uint8`` arrays (genomes) are stored packed 8 bits to a byte and nothing is compressed:
    compressing the genomes of a P=2000 population took about 40 % of the trainer's time when it
    checkpointed every generation (py-spy), and packing alone makes them 8 times smaller."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    stored, bit_arrays = {}, {}
    for name, a in arrays.items():
        a = np.asarray(a)
        if a.dtype == np.uint8 and a.size and a.max() <= 1:
            stored[name] = np.packbits(a.reshape(-1))
            bit_arrays[name] = list(a.shape)
        else:
            stored[name] = a
    buf = io.BytesIO()
    np.savez(buf, **stored)
    with zipfile.ZipFile(buf, "a") as z:
        z.writestr("meta.json", json.dumps({"format": FORMAT, "bit_arrays": bit_arrays, **meta}))
    with open(tmp, "wb") as fh:
        fh.write(buf.getvalue())
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path


def load(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read a checkpoint written by :func:`save`; raise ValueError naming the problem."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as z:
            meta = json.loads(z.read("meta.json"))
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files if k != "meta.json"}
    except FileNotFoundError:
        raise ValueError(f"checkpoint {path} does not exist") from None
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError, OSError) as exc:
        raise ValueError(f"checkpoint {path} is not a climber checkpoint: {exc}") from None
    if meta.get("format") not in READABLE:
        raise ValueError(f"checkpoint {path} has format {meta.get('format')!r}, expected one of "
                         f"{list(READABLE)}")
    for name, shape in meta.pop("bit_arrays", {}).items():
        if name not in arrays:
            raise ValueError(f"checkpoint {path} is not a climber checkpoint: no array {name}")
        count = int(np.prod(shape, dtype=np.int64))
        if arrays[name].dtype != np.uint8 or arrays[name].size * 8 < count:
            raise ValueError(f"checkpoint {path}: packed array {name} is too short for {shape}")
        arrays[name] = np.unpackbits(arrays[name], count=count).reshape(shape)
    return arrays, meta
