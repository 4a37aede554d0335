"""report.html of ``compare`` in a real browser: headless Chromium (Debian's ``chromium``) lays the
page out 1400 px wide, and a script added to a copy of it writes what the layout gives into the
DOM, which ``--dump-dom`` prints. Skipped where no browser is installed; ``.ci/run`` installs it."""

from __future__ import annotations

import json
import re
import subprocess
import tempfile
from pathlib import Path

import pytest

from stiffcli.config import config_from_tables
from stiffcli.report.compare_files import write_comparison
from tests.report.test_long_logs import comparison, long_log

CHROMIUM = Path("/usr/bin/chromium")
WIDTH = 1400

pytestmark = pytest.mark.skipif(
    not CHROMIUM.is_file(), reason=f"no browser: {CHROMIUM} is not installed (apt-get install chromium)"
)

_MEASURE = """<script>
window.addEventListener("load", () => {
  const root = document.documentElement;
  const links = [...document.querySelectorAll("nav a[href^='#']")].map(a => a.getAttribute("href").slice(1));
  const out = document.createElement("output");
  out.id = "layout-measure";
  out.textContent = JSON.stringify({
    scrollWidth: root.scrollWidth, clientWidth: root.clientWidth, height: root.scrollHeight,
    toc: links.length, dead: links.filter(id => !document.getElementById(id)),
    wide: [...document.body.querySelectorAll("*")].filter(e => e.getBoundingClientRect().right > root.clientWidth)
      .map(e => e.tagName + (e.id ? "#" + e.id : "")).slice(0, 10),
  });
  document.body.appendChild(out);
});
</script>"""


def layout(report: Path) -> dict:
    """The numbers the browser gives for ``report`` at WIDTH px (its copy with the script)."""
    with tempfile.TemporaryDirectory() as tmp:
        page = Path(tmp) / "report.html"
        page.write_text(report.read_text().replace("</body>", _MEASURE + "</body>"))
        command = [
            str(CHROMIUM),
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={Path(tmp) / 'profile'}",
            f"--window-size={WIDTH},900",
            "--virtual-time-budget=5000",
            "--dump-dom",
            page.as_uri(),
        ]
        done = subprocess.run(command, capture_output=True, text=True, timeout=180, check=False)
    found = re.search(r'<output id="layout-measure">(.*?)</output>', done.stdout)
    assert found, (done.returncode, done.stderr[-2000:])
    return json.loads(found.group(1).replace("&quot;", '"'))


@pytest.fixture(scope="module")
def wide_report(tmp_path_factory) -> Path:
    """Three logs with long names, four estimators, and each log's full configuration (ASBA's
    candidate list is one long line), K_sn differing per log; a long note and a long path left out."""
    estimators = ("rls", "rls-joint", "coba", "asba")
    logs = []
    for i, ksn in enumerate((800.0, 1000.0, 1500.0)):
        lc = long_log(
            f"palpation_session_{i}_phantom_compression_ef10_0t_a1",
            samples=20_000,
            episodes=12,
            seed=i,
            estimators=estimators,
        )
        lc.config = config_from_tables({"model": {"nominal_stiffness": ksn}}).tables()
        logs.append(lc)
    logs[0].notes = ["clock_" * 60]
    comp = comparison(*logs)
    comp.baseline = "rls"
    comp.skipped = {"/data/" + "recordings_of_the_palpation_phantom/" * 8 + "broken.mcap": "not an MCAP file"}
    out = tmp_path_factory.mktemp("browser") / "out"
    write_comparison(comp, out)
    return out / "report.html"


def test_report_has_no_horizontal_scroll_bar_at_1400_px_and_a_table_of_contents(wide_report):
    measured = layout(wide_report)
    assert measured["scrollWidth"] <= measured["clientWidth"], measured
    assert measured["toc"] >= 5 and measured["dead"] == [], measured


def test_the_browser_check_sees_an_overflow():
    """The measurement itself: a page with one unwrapped line wider than the window overflows."""
    with tempfile.TemporaryDirectory() as tmp:
        page = Path(tmp) / "wide.html"
        page.write_text("<!DOCTYPE html><html><body><pre>" + "x" * 400 + "</pre></body></html>")
        measured = layout(page)
    assert measured["scrollWidth"] > measured["clientWidth"] == WIDTH, measured
    assert measured["toc"] == 0
