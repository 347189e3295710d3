"""The live view as a person sees it: Lichtblick's web app in headless Chromium beside a graph campaign.

A short one-rig ``sma-rig campaign --graph --view PORT`` runs; the app
(``<checkout>/../shared/viewers/lichtblick-web-*.tgz``, or the tarball or
directory ``SMA_VIEWER_WEBAPP`` names) is unpacked into a temporary
directory, the layout the campaign writes for its rigs is put into its
``index.html`` (the viewer's README says how), and Playwright drives
Debian's ``chromium`` through it. The test reads each panel as a person
would: the plots by the pixels of their series' colours on the canvas, the
tables by their text. It saves screenshots under pytest's tmp path and prints
where.

Without the web app, ``chromium`` or the ``playwright`` package the test
skips with the reason; ``SMA_REQUIRE_VIEWER=1`` (``.ci/run`` sets it) makes
that a failure.
"""

import functools
import http.server
import io
import json
import os
import re
import shutil
import socket
import subprocess
import tarfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from sma_msgs_py import topics
from sma_nodes.campaign.rigs import rig_directory
from sma_nodes.core.statistics.detection import VERDICTS
from sma_nodes.nodes.live_view_layout import SERIES_COLOURS, layout_text

from .harness import fresh_domain, graph_campaign_command, wait_until

pytestmark = pytest.mark.slow  # a graph campaign and a browser

# `--rigs 1` runs the default rig, whose layout is the shipped one. One rig: rigs share a
# campaign's trials as they come free, so only one surely holds the two trials of each
# population that its damage report needs (tests/test_layout.py covers more rigs)
RIGS = (topics.DEFAULT_RIG,)
DOFS = 3
# open_loop's damage report is out while full_state's trials still run (non-zero commands)
CONFIG = "trial: {samples: 1000, trials: 3, seed: 9}\ncontrol: {cases: [open_loop, full_state]}\n"
LAYOUT_PLACEHOLDER = "/*LICHTBLICK_SUITE_DEFAULT_LAYOUT_PLACEHOLDER*/"
CHROMIUM = "/usr/bin/chromium"
# a line is drawn: this many canvas pixels of a series' colour (the empty plot has none)
DRAWN_PIXELS = 100
COLOUR_TOLERANCE = 40  # per channel, for antialiased line edges


def _missing_viewer(reason: str):
    if os.environ.get("SMA_REQUIRE_VIEWER") == "1":
        pytest.fail(f"{reason} (SMA_REQUIRE_VIEWER=1)")
    pytest.skip(f"{reason}; SMA_REQUIRE_VIEWER=1 turns this skip into a failure")


def _webapp_source(repo_root: Path) -> Path:
    named = os.environ.get("SMA_VIEWER_WEBAPP")
    if named:
        if not Path(named).exists():
            _missing_viewer(f"SMA_VIEWER_WEBAPP={named} does not exist")
        return Path(named)
    found = sorted((repo_root.parent / "shared" / "viewers").glob("lichtblick-web-*.tgz"))
    if not found:
        _missing_viewer(f"no Lichtblick web app in {repo_root.parent / 'shared' / 'viewers'}")
    return found[-1]


def _unpack_webapp(source: Path, into: Path) -> Path:
    """The web app's files in ``into`` (a tarball unpacked, a directory copied), writable."""
    if source.is_dir():
        shutil.copytree(source, into)
    else:
        with tarfile.open(source) as tar:
            tar.extractall(into, filter="data")
    index = next(into.rglob("index.html"), None)
    assert index is not None and LAYOUT_PLACEHOLDER in index.read_text(), (
        f"{source} holds no index.html with the default-layout placeholder"
    )
    for path in [index.parent, *index.parent.rglob("*")]:
        path.chmod(path.stat().st_mode | 0o200)  # the shared copy has no write bits
    return index.parent


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


@pytest.fixture
def browser():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _missing_viewer("the playwright package is not installed (pip install -r requirements.txt)")
    if not Path(CHROMIUM).exists():
        _missing_viewer(f"no {CHROMIUM} (apt-get install chromium)")
    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(
            executable_path=CHROMIUM, args=["--headless=new", "--no-sandbox"]
        )
        try:
            yield chromium
        finally:
            chromium.close()


def _free_port() -> int:
    with socket.socket() as probe:  # a port free a moment ago
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _panel(page, panel_id: str):
    return page.locator(f'[data-testid="panel-mouseenter-container {panel_id}"]')


def _colour_pixels(png: bytes, colour: str) -> int:
    from PIL import Image

    image = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int)
    target = np.array([int(colour[i : i + 2], 16) for i in (1, 3, 5)])
    return int((np.abs(image - target) <= COLOUR_TOLERANCE).all(axis=2).sum())


def _drawn(page, panel_id: str) -> dict:
    """Pixels of each series' colour on the plot's canvas (the legend, in HTML, not counted)."""
    canvas = _panel(page, panel_id).locator("canvas").first
    if not canvas.count():
        return {}
    png = canvas.screenshot()
    return {colour: _colour_pixels(png, colour) for colour in SERIES_COLOURS[:DOFS]}


def _table(page, panel_id: str) -> list:
    """The table's header and rows, each a list of cell texts."""
    return (
        _panel(page, panel_id)
        .locator("tr")
        .evaluate_all(
            "rows => rows.map(r => Array.from(r.querySelectorAll('th, td')).map(c => c.innerText.trim()))"
        )
    )


def _records(table: list) -> list:
    """Rows as {column: text} (the first column is the table's expander)."""
    if not table:
        return []
    header = table[0]
    return [dict(zip(header, row)) for row in table[1:] if len(row) == len(header)]


class Seen:
    """What the page shows now, panel by panel."""

    def __init__(self, page):
        self.plots = {
            f"Plot!{rig}_{kind}": _drawn(page, f"Plot!{rig}_{kind}")
            for rig in RIGS
            for kind in ("displacement", "command")
        }
        self.trials = _records(_table(page, "Table!trials"))
        self.damage = _records(_table(page, "Table!damage"))
        self.identified = _records(_table(page, "Table!identified"))

    def plots_drawn(self) -> bool:
        return all(
            len(pixels) == DOFS and min(pixels.values()) >= DRAWN_PIXELS
            for pixels in self.plots.values()
        )

    def trials_named(self) -> bool:
        rigs = {row.get("rig") for row in self.trials}
        return rigs == set(RIGS) and all(
            re.fullmatch(r"\w+/(healthy|damaged|design)", row["label"])
            and row["population"] in ("healthy", "damaged")
            and row["trial"].isdigit()
            and row["state"] in ("running", "complete", "aborted")
            for row in self.trials
        )

    def damage_reported(self) -> bool:
        """Some rig's report names K11 ... K33, each with its verdict."""
        for rig in RIGS:
            elements = {
                row["element"]: row["verdict"] for row in self.damage if row.get("rig") == rig
            }
            if sorted(elements) == [f"K{i}{i}" for i in range(1, DOFS + 1)] and set(
                elements.values()
            ) <= set(VERDICTS):
                return True
        return False

    def matrices(self) -> dict:
        """{'M (kg)': 3x3 array, ...} read back from the table's text; {} while incomplete."""
        if len(self.identified) != DOFS:
            return {}
        out = {}
        for column in ("M (kg)", "D (N s/m)", "K (N/m)"):
            rows = [row.get(column, "").replace("\u2007", " ").split() for row in self.identified]
            if any(len(r) != DOFS for r in rows):
                return {}
            out[column] = np.array(rows, dtype=float)
        return out

    def complete(self) -> bool:
        return (
            self.plots_drawn()
            and self.trials_named()
            and self.damage_reported()
            and bool(self.matrices())
        )


def _open_app(browser, app_port: int, view_port: int):
    """The app's page, loaded, connecting (and reconnecting every 3 s) to ``view_port``."""
    page = browser.new_page(viewport={"width": 1600, "height": 1000})
    page.goto(
        f"http://127.0.0.1:{app_port}/"
        f"?ds=foxglove-websocket&ds.url=ws%3A%2F%2F127.0.0.1%3A{view_port}"
    )
    _panel(page, "Table!identified").wait_for(timeout=120_000)
    page.keyboard.press("[")  # the settings sidebar closed: the panels get the page
    return page


def _watch(page, campaign, after_end_s=10.0, timeout=600.0) -> Seen:
    """What the page shows once every panel is filled, or ``after_end_s`` after the campaign
    ended (the app keeps what it was shown when its server goes)."""
    deadline, ended = time.monotonic() + timeout, None
    while True:
        seen = Seen(page)
        if seen.complete() or time.monotonic() > deadline:
            return seen
        if campaign.poll() is not None:
            ended = ended or time.monotonic()
            if time.monotonic() - ended > after_end_s:
                return seen
        time.sleep(0.5)


def test_a_person_sees_every_panel_of_the_layout_live(browser, repo_root, tmp_path):
    webapp = _unpack_webapp(_webapp_source(repo_root), tmp_path / "webapp")
    shots = tmp_path / "screenshots"
    shots.mkdir()
    print(f"\nviewer screenshots in {shots}")
    layout = layout_text(list(RIGS), DOFS)
    index = webapp / "index.html"
    index.write_text(index.read_text().replace(LAYOUT_PLACEHOLDER, layout))
    server = http.server.ThreadingHTTPServer(
        ("127.0.0.1", 0), functools.partial(_Quiet, directory=str(webapp))
    )
    threading.Thread(target=server.serve_forever, daemon=True).start()
    out, port, config = tmp_path / "out", _free_port(), tmp_path / "small.yaml"
    config.write_text(CONFIG)
    log = open(tmp_path / "campaign.log", "w")
    campaign = None
    try:
        # the app loaded and waiting before the first trial: a lockstep campaign is quick
        page = _open_app(browser, server.server_port, port)
        command = graph_campaign_command(
            config, out, "--domain-id", fresh_domain(), "--rigs", len(RIGS), "--view", port
        )
        env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        campaign = subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT)
        wait_until(
            lambda: campaign.poll() is not None or "live view:" in _text(log),
            120,
            "the campaign to serve its live view",
        )
        assert campaign.poll() is None, _text(log)[-3000:]
        # the layout the campaign wrote for its rigs is the one the app shows
        written = Path(re.search(r"import the layout (\S+?);", _text(log)).group(1))
        assert written.read_text() == layout
        seen = _watch(page, campaign)
        page.screenshot(path=shots / "live_view.png")
        for panel_id in seen.plots:
            _panel(page, panel_id).screenshot(path=shots / f"{panel_id.replace('!', '_')}.png")
        campaign.wait(timeout=600)
    finally:
        server.shutdown()
        if campaign is not None and campaign.poll() is None:  # the test failed before its end
            campaign.terminate()
            campaign.wait(timeout=60)
    assert campaign.returncode == 0, _text(log)[-3000:]
    for panel_id, pixels in seen.plots.items():
        assert len(pixels) == DOFS and min(pixels.values()) >= DRAWN_PIXELS, (panel_id, pixels)
    assert seen.trials_named(), seen.trials
    assert seen.damage_reported(), seen.damage
    matrices = seen.matrices()
    assert matrices, seen.identified
    # the numbers a person reads are those the rig identified: a stored trial of the rig and
    # population the table names, to the table's two decimals
    rig, label = next(row["from"] for row in seen.identified if row["from"]).split()
    stored = [
        json.loads(path.read_text())
        for path in (rig_directory(out, rig) / "identifier").glob("*/trial_*.json")
    ]
    assert any(
        all(
            np.allclose(matrices[column], trial["result"][name], atol=0.0051)
            for column, name in (("M (kg)", "M"), ("D (N s/m)", "D"), ("K (N/m)", "K"))
        )
        for trial in stored
        if trial["info"]["label"] == label
    ), (matrices, rig, label)


def _text(log) -> str:
    log.flush()
    return Path(log.name).read_text()
