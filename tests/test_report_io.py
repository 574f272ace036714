"""Atomic writers: whole files or none, JSON from numpy, no temporary files left."""
import json
import os

import numpy as np
import pytest

from thermaltrack.report.io import save_figure, to_jsonable, write_atomic, write_json


def test_write_atomic_creates_parents_and_replaces(tmp_path):
    dest = tmp_path / "a" / "b" / "x.txt"
    write_atomic(dest, "one")
    write_atomic(dest, b"two")
    assert dest.read_bytes() == b"two"
    assert os.stat(dest).st_mode & 0o777 == 0o644
    assert sorted(p.name for p in dest.parent.iterdir()) == ["x.txt"]


def test_failed_write_keeps_the_old_file(tmp_path):
    dest = tmp_path / "x.json"
    write_json(dest, {"ok": 1})
    with pytest.raises(TypeError):
        write_json(dest, {"bad": object()})
    assert json.loads(dest.read_text()) == {"ok": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.json"]


def test_to_jsonable_handles_numpy_and_non_finite():
    obj = {"a": np.arange(3), "b": np.float64(1.5), "c": (np.int32(2), float("nan")), 4: np.bool_(True)}
    assert to_jsonable(obj) == {"a": [0, 1, 2], "b": 1.5, "c": [2, None], "4": True}


def test_save_figure_writes_a_png(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    dest = save_figure(fig, tmp_path / "f.png", dpi=20)
    assert dest.read_bytes()[:4] == b"\x89PNG"
    assert not plt.fignum_exists(fig.number)


def test_escape_markup_is_html_escape():
    # report/io.escape_markup stands in for html.escape (without importing html's entity table)
    import html
    import random

    from thermaltrack.report.io import escape_markup

    rng = random.Random(7)
    alphabet = "ab&<>\"' \u00e9&amp;;#x27"
    for _ in range(2000):
        text = "".join(rng.choice(alphabet) for _ in range(rng.randrange(0, 12)))
        assert escape_markup(text) == html.escape(text)
        assert escape_markup(text, quote=False) == html.escape(text, quote=False)
