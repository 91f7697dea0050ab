"""The editor fits every screen: real screenshots at three screen sizes and three scale
factors, each checked by widget geometry for panels over each other (tests/screens.py
makes them, one editor process per scale factor)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
from PIL import Image
from PySide6.QtWidgets import QDockWidget, QFormLayout, QLabel, QMainWindow, QWidget

from .conftest import ROOT
from .screens import SIZES, overlaps

SCALES = ("1", "1.5", "2")


def test_no_panel_overlaps_another_at_any_screen_size_and_scale(tmp_path):
    runs = {}
    for scale in SCALES:  # side by side: each process waits mostly on its solver
        out = tmp_path / scale
        out.mkdir()
        env = {**os.environ, "QT_SCALE_FACTOR": scale,
               "XDG_CONFIG_HOME": str(tmp_path / f"config-{scale}")}  # no kept geometry
        runs[scale] = (out, subprocess.Popen([sys.executable, "-m", "tests.screens", str(out)],
                                             cwd=ROOT, env=env, stderr=subprocess.PIPE,
                                             text=True))
    for scale, (out, proc) in runs.items():
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
        report = json.loads((out / "report.json").read_text())
        x, y, w, h = report["available"]
        fx, fy, fw, fh = report["first"]  # the first size came from the screen
        assert x <= fx and y <= fy and fx + fw <= x + w and fy + fh <= y + h, report
        assert len(report["shots"]) == 2 * len(SIZES)
        for shot in report["shots"]:
            assert shot["reached"] and shot["size"] == shot["wanted"], shot
            assert shot["overlaps"] == [], shot
            assert shot["refit"] and shot["converged"], shot
            picture = np.asarray(Image.open(out / shot["png"]).convert("RGB"))
            expected = np.round(np.array(shot["wanted"][::-1]) * shot["dpr"])
            assert np.abs(np.array(picture.shape[:2]) - expected).max() <= 1, shot
            assert picture.std() > 20  # a picture, not an empty window


def test_the_overlap_check_finds_a_squeezed_form(qtbot):
    """A form held shorter than its rows need (as a too short dock squeezed the panels
    before they scrolled): the check names rows drawn over each other."""
    window = QMainWindow()
    qtbot.addWidget(window)
    window.setCentralWidget(QLabel("canvas"))
    panel = QWidget()
    form = QFormLayout(panel)
    for i in range(12):
        form.addRow(f"row {i}", QLabel("value"))
    dock = QDockWidget("Parameters", window)
    dock.setObjectName("parameters")
    dock.setWidget(panel)
    panel.setFixedHeight(60)
    window.addDockWidget(dock.allowedAreas().RightDockWidgetArea, dock)
    window.show()
    qtbot.waitExposed(window)
    found = overlaps(window)
    assert any("in parameters" in f for f in found), found
