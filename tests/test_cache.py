"""The decoded-array cache: atomic entries, and concurrent writers of one key (parallel trials) left alone."""
import os
import time

import numpy as np

from mjfrontal.data.cache import STALE_AFTER_S, load_entry, write_entry


def test_entry_round_trip_memory_mapped(tmp_path):
    write_entry(tmp_path / "key", {"a": np.arange(6, dtype=np.uint8).reshape(2, 3)}, {"n": 2})
    arrays, meta = load_entry(tmp_path / "key", ("a",))
    assert meta == {"n": 2} and isinstance(arrays["a"], np.memmap) and arrays["a"].tolist() == [[0, 1, 2], [3, 4, 5]]


def test_a_live_writers_temp_folder_survives_an_old_one_goes(tmp_path):
    live, dead = tmp_path / "key.tmp-live", tmp_path / "key.tmp-dead"
    for d in (live, dead):
        d.mkdir()
        (d / "meta.json").write_text("{}")
    old = time.time() - STALE_AFTER_S - 60
    os.utime(dead, (old, old))
    write_entry(tmp_path / "key", {"a": np.zeros(3)}, {})
    assert live.is_dir() and not dead.exists()
    # a second writer of the same key finds the entry done and leaves it as it was
    write_entry(tmp_path / "key", {"a": np.ones(3)}, {})
    assert load_entry(tmp_path / "key", ("a",))[0]["a"].tolist() == [0.0, 0.0, 0.0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["key", "key.tmp-live"]
