"""report.html: the page of `gnssins process` and of `gnssins demo`, opened in headless
Chromium (tests/browser.py): loads without errors, requests nothing but itself, and every
plot is an image of non-zero size; the screenshots go to the test's output folder. And
the pieces: outage detection, thinning, the plan-view coordinates, the HTML."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gnssins.io.gnss import gnss_outages
from gnssins.run.report import (
    MAX_POINTS,
    Figure,
    Report,
    Table,
    envelope,
    local_north_east,
    pyplot,
    render,
    thin,
    to_html,
    write_report,
)
from gnssins.sim import SimConfig, simulate, write_simulation
from gnssins.units import DEG

from .browser import load_page
from .once import DEMO, run_once

#: The plots of a process run with a reference, by their alt text.
PROCESS_PLOTS = {
    "Track",
    "Height profile",
    "Standard deviations",
    "IMU errors",
    "GNSS innovations",
    "Forward minus reverse",
    "Comparison with the reference",
}


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gnssins", *args], capture_output=True, text=True, check=False
    )


def check_page(page: Path, shot: Path, plots: set[str]) -> None:
    html = page.read_text(encoding="utf-8")
    # Self-contained: no scripts, no external references.
    assert "<script" not in html and "http://" not in html and "https://" not in html
    load = load_page(page, shot)
    print(f"screenshot: {shot} ({shot.stat().st_size} bytes)")
    assert load.errors == [], load.errors
    assert load.requests == [page.resolve().as_uri()], load.requests
    assert {i["alt"] for i in load.images} == plots
    for img in load.images:
        assert img["complete"], img
        assert img["natural_w"] > 300 and img["natural_h"] > 200, img
        assert img["w"] > 300 and img["h"] > 200, img
    assert load.title.startswith("gnssins")
    assert shot.stat().st_size > 50_000


@pytest.fixture(scope="module")
def processed(tmp_path_factory):
    """A 900 s flight at 100 Hz with outliers and a 30 s outage, processed with its truth
    as the reference."""
    d = tmp_path_factory.mktemp("report")
    sim = simulate(
        SimConfig(
            duration_s=900.0,
            rest_s=100.0,
            imu_rate_hz=100.0,
            seed=3,
            outlier_fraction=0.01,
            outages_s=[(400.0, 430.0)],
        )
    )
    write_simulation(sim, d / "data", imu_format="npz", truth_rate_hz=10.0)
    out = d / "out"
    r = run(
        "process",
        str(d / "data" / "process.toml"),
        "--out",
        str(out),
        "--reference",
        str(d / "data" / "truth.csv"),
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    return out, sim


def test_process_report_opens_in_a_browser(processed, tmp_path):
    out, _ = processed
    assert {p.stem for p in (out / "plots").glob("*.png")} == {
        "track",
        "height",
        "sigma",
        "imu_errors",
        "innovations",
        "separation",
        "comparison",
    }
    check_page(out / "report.html", tmp_path / "process_report.png", PROCESS_PLOTS)


def test_process_report_content(processed):
    out, sim = processed
    html = (out / "report.html").read_text(encoding="utf-8")
    for heading in ("Summary", "Deviation from truth.csv", "Timings", "Resolved configuration"):
        assert f"<h2>{heading}" in html, heading
    # The timings table lists the stages and their total; the config is the resolved one.
    for stage in ("reading the inputs", "filter (forward, reverse, smoothing)", "report plots"):
        assert stage in html
    assert "innovation_gate" in html and "[output]" in html
    # The outage and the rejected outliers are in the innovation caption.
    caption = html.split('id="innovations"')[1].split("</figcaption>")[0]
    n_rejected = int(caption.split(" rejected")[0].rsplit(" ", 1)[1])
    assert n_rejected >= 0.5 * sim.config.outlier_fraction * len(sim.gnss)
    assert (out / "comparison.json").is_file()


def test_report_can_be_switched_off(processed, tmp_path):
    out, _ = processed
    cfg = (out / "config.resolved.toml").read_text(encoding="utf-8")
    data = out.parent / "data"
    (data / "noreport.toml").write_text(
        cfg.replace("report = true", "report = false"), encoding="utf-8"
    )
    r = run("process", str(data / "noreport.toml"), "--out", str(tmp_path / "o"), "--quiet")
    assert r.returncode == 0, r.stderr
    assert not (tmp_path / "o" / "report.html").exists()
    assert not (tmp_path / "o" / "plots").exists()


def test_a_missing_reference_is_one_line_and_writes_nothing(processed, tmp_path):
    out, _ = processed
    data = out.parent / "data"
    r = run(
        "process",
        str(data / "process.toml"),
        "--out",
        str(tmp_path / "o"),
        "--reference",
        str(tmp_path / "nope.sbet"),
    )
    assert r.returncode == 1
    assert r.stderr.count("\n") == 1 and "nope.sbet" in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.long(20)
def test_demo_prints_and_reports_nine_against_fifteen_states(tmp_path, tmp_path_factory):
    """One demo run (the README's, shared with its test): the comparison table it
    prints, its summary and its report page."""
    r = run_once(tmp_path_factory, DEMO)
    d = r.cwd / "demo-out"
    assert r.returncode == 0, r.stderr
    assert "9 fwd" in r.stdout and "15 smooth" in r.stdout and "alignment" in r.stdout
    assert "forward minus reverse" in r.stdout
    s = json.loads((d / "demo_summary.json").read_text())
    nine, fifteen, _, smooth = s["deviations"]
    assert nine["name"] == "9 fwd" and fifteen["horizontal_rms_m"] < nine["horizontal_rms_m"]
    assert smooth["horizontal_rms_m"] < fifteen["horizontal_rms_m"]
    assert (d / "smoothed_15state.csv").is_file()
    html = (d / "report.html").read_text(encoding="utf-8")
    assert "9-state vs 15-state" in html and "Deviation from truth after the alignment" in html
    plots = (PROCESS_PLOTS - {"Comparison with the reference"}) | {
        "9-state vs 15-state: deviation from truth"
    }
    check_page(d / "report.html", tmp_path / "demo_report.png", plots)


def test_gnss_outages_are_the_long_gaps():
    t = np.concatenate([np.arange(0.0, 10.0, 0.2), np.arange(15.0, 20.0, 0.2)])
    assert gnss_outages(t) == [(pytest.approx(9.8), pytest.approx(15.0))]
    assert gnss_outages(np.arange(0.0, 10.0, 0.2)) == []


def test_thin_keeps_at_most_the_limit():
    for n in (1, 10, MAX_POINTS - 1, MAX_POINTS, MAX_POINTS + 1, 720_001):
        k = len(range(n)[thin(n)])
        assert 1 <= k <= MAX_POINTS and (n <= MAX_POINTS) == (k == n)


def test_the_envelope_keeps_the_spikes_and_the_band():
    """A sawtooth with one spike up and one down, 720 001 points and NaNs: at most the
    limit, in time order, every extreme kept; short series whole."""
    n = 720_001
    y = np.arange(n) % 200 / 200.0
    y[123_457], y[654_321] = 50.0, -50.0
    y[1000:3000] = np.nan
    k = envelope(y)
    assert k.size <= MAX_POINTS and np.all(np.diff(k) > 0) and k[0] == 0
    assert {123_457, 654_321} <= set(k.tolist())
    drawn = y[k]
    assert np.nanmax(drawn) == 50.0 and np.nanmin(drawn) == -50.0
    # The sawtooth's band: every run's lowest and highest.
    assert np.sum(drawn == 0.0) > 100 and np.sum(drawn == 199 / 200) > 100
    for m in (1, 10, MAX_POINTS):
        assert np.array_equal(envelope(np.zeros(m)), np.arange(m))


def test_plan_view_scale():
    # One arc minute of latitude is about 1852 m; of longitude at 48.2 deg, 1852 cos(lat).
    lat = np.array([48.2, 48.2 + 1 / 60, 48.2]) * DEG
    lon = np.array([16.37, 16.37, 16.37 + 1 / 60]) * DEG
    north, east = local_north_east(lat, lon)
    assert north[1] == pytest.approx(1853.0, abs=3.0) and east[1] == 0.0
    assert east[2] == pytest.approx(1236.0, abs=3.0) and north[2] == 0.0


def test_html_escapes_and_embeds(tmp_path):
    fig = pyplot().figure(figsize=(2, 1))
    fig.gca().plot([0, 1], [1, 0])
    png = render(fig)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    r = Report(
        title="a <b> & c",
        tables=[Table("t", ("x", "y"), [["<i>", "1.0"]])],
        figures=[Figure("one", "One", "caption & more", png)],
        texts={"cfg": 'key = "<v>"'},
    )
    page = write_report(tmp_path, r)
    text = page.read_text(encoding="utf-8")
    assert text == to_html(r)
    assert "a &lt;b&gt; &amp; c" in text and "&lt;i&gt;" in text and "&lt;v&gt;" in text
    assert "data:image/png;base64," in text
    assert (tmp_path / "plots" / "one.png").read_bytes() == png


def test_processing_again_into_the_same_folder_replaces_the_plots(processed, tmp_path):
    out, _ = processed
    data = out.parent / "data"
    target = tmp_path / "again"
    for _ in range(2):
        r = run("process", str(data / "process.toml"), "--out", str(target), "--quiet")
        assert r.returncode == 0, r.stderr
    assert {p.stem for p in (target / "plots").glob("*.png")} >= {"track", "sigma"}
    assert not list(tmp_path.glob(".again.*"))
