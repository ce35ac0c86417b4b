"""A real browser opens the HTML of ``rapm animate``: its screenshot shows the mechanism."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image

ARTIFACTS = Path(__file__).parent / "artifacts"
RAPM = str(Path(sys.executable).parent / "rapm")
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    assert exe, (
        "Debian's chromium is needed for this test (apt-get install chromium; .ci/run installs it)"
    )
    return exe


def test_animation_html_renders_in_chromium(tmp_path):
    html = tmp_path / "chew.html"
    r = subprocess.run(
        [RAPM, "animate", "--html", html, "--fps", "10"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert "frames at 10 fps" in r.stdout
    ARTIFACTS.mkdir(exist_ok=True)
    shot = ARTIFACTS / "animate_screenshot.png"
    shot.unlink(missing_ok=True)
    subprocess.run(
        [
            _chromium(),
            *CHROMIUM_FLAGS,
            f"--user-data-dir={tmp_path / 'profile'}",
            "--window-size=1000,700",
            "--virtual-time-budget=8000",
            f"--screenshot={shot}",
            html.as_uri(),
        ],
        capture_output=True,
        timeout=180,
        check=True,
    )
    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    assert img.shape == (700, 1000, 3)
    R, G, B = img[..., 0], img[..., 1], img[..., 2]
    white = (R > 245) & (G > 245) & (B > 245)
    coupler = (R > 150) & (G < 120) & (B < 100)  # the red rods S_i M_i
    crank = (B > 150) & (R < 110) & (G < 150)  # the blue cranks
    bone = (R > 200) & (G > 180) & (B > 130) & (B < 225) & (R - B > 20)  # the mandible
    counts = {k: int(v.sum()) for k, v in dict(coupler=coupler, crank=crank, bone=bone).items()}
    assert white.mean() < 0.99, "the page is blank"
    assert img.reshape(-1, 3).std(axis=0).max() > 10
    assert counts["coupler"] > 300 and counts["crank"] > 1000 and counts["bone"] > 2000, counts
