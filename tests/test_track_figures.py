"""track's figures (report/track_figures.py): drawn without pyplot, once each, at their
stated sizes, with their content (the coloured track, the altitude trace)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from _flightdata import flight_file

SRC = str(Path(__file__).resolve().parents[1] / "src")


@pytest.mark.flightdata
def test_the_figures_have_their_content_and_no_pyplot(tmp_path):
    code = ("import sys\nfrom thermaltrack.flightlog.load import load_flight\n"
            "from thermaltrack.flightlog.pipeline import analyse_flight\n"
            "from thermaltrack.report.track_figures import plot_track\n"
            f"a = analyse_flight(load_flight({str(flight_file('igc_lib_napret.igc'))!r}))\n"
            f"plot_track(a.result, {str(tmp_path)!r}, w_hat_mps=a.w_hat_mps, thermals=a.thermals)\n"
            "print('matplotlib.pyplot' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, PYTHONPATH=SRC, MPLBACKEND="Agg"),
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
    assert "Ignoring fixed" not in out.stderr  # matplotlib's complaint about the map's limits: none
    import matplotlib.image as mpimg

    sizes = {"track_energy.png": (700, 800), "altitude_time.png": (400, 900), "altitude_distance.png": (400, 900)}
    for name, (h, w) in sizes.items():
        img = mpimg.imread(tmp_path / name)
        assert img.shape[:2] == (h, w), name  # 100 dpi, fixed margins: no crop pass
        rgb = np.round(img[..., :3] * 255).astype(int)
        colours = np.unique(rgb.reshape(-1, 3), axis=0)
        assert len(colours) > 50, name  # lines, text, the colour bar: not an empty frame
    # the energy-coloured track inside the axes (lift in the colour map's reds: this
    # paraglider's netto is mostly above zero), the colour bar's blues beside it
    img = np.round(mpimg.imread(tmp_path / "track_energy.png")[..., :3] * 255).astype(int)
    track, bar = img[60:640, 80:600], img[60:640, 680:715]
    assert (track[..., 0] > track[..., 2] + 80).sum() > 200
    assert (bar[..., 2] > bar[..., 0] + 40).sum() > 200
