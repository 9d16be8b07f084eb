"""The checkpoint file: genomes stored packed, other arrays as they are, old files still read."""
import io
import json
import zipfile

import numpy as np
import pytest

from gait_trainer import checkpoint


def test_bit_arrays_are_packed_and_everything_round_trips(tmp_path):
    rng = np.random.default_rng(3)
    arrays = {"population": rng.integers(0, 2, (50, 4, 216), dtype=np.uint8),
              "counts": rng.integers(0, 9, (7,), dtype=np.uint8),  # not 0/1: stored as it is
              "fitness": rng.random((3, 4))}
    path = checkpoint.save(tmp_path / "c.npz", arrays, {"generation": 5})
    back, meta = checkpoint.load(path)
    assert meta["generation"] == 5 and meta["format"] == checkpoint.FORMAT
    for k, a in arrays.items():
        assert back[k].dtype == a.dtype and back[k].shape == a.shape
        np.testing.assert_array_equal(back[k], a)
    with zipfile.ZipFile(path) as z:  # the genomes take a byte per 8 bits
        assert z.getinfo("population.npy").file_size < 50 * 4 * 216 // 8 + 200


def test_a_format_1_checkpoint_is_still_read(tmp_path):
    pop = np.random.default_rng(4).integers(0, 2, (5, 4, 216), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez_compressed(buf, population=pop)
    with zipfile.ZipFile(buf, "a") as z:
        z.writestr("meta.json", json.dumps({"format": "climber-ga-checkpoint/1", "generation": 2}))
    (tmp_path / "old.npz").write_bytes(buf.getvalue())
    back, meta = checkpoint.load(tmp_path / "old.npz")
    np.testing.assert_array_equal(back["population"], pop)
    assert meta["generation"] == 2


def test_a_packed_array_too_short_for_its_shape_is_refused(tmp_path):
    buf = io.BytesIO()
    np.savez(buf, population=np.zeros(3, np.uint8))
    with zipfile.ZipFile(buf, "a") as z:
        z.writestr("meta.json", json.dumps({"format": checkpoint.FORMAT,
                                            "bit_arrays": {"population": [5, 4, 216]}}))
    (tmp_path / "bad.npz").write_bytes(buf.getvalue())
    with pytest.raises(ValueError, match="packed array population is too short"):
        checkpoint.load(tmp_path / "bad.npz")
