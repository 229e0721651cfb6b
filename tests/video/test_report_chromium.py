"""The HTML report plays its episode videos in a browser: headless Chromium loads the page with
no error, and every ``<video>`` reaches ``readyState`` ≥ 2 with the episode's duration."""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess

import pytest
import yaml
from typer.testing import CliRunner

from semx.cli import app

runner = CliRunner()

#: appended to a copy of the report: collects errors, waits for every video, then writes the result
PROBE = """<script>
window.__errors = [];
window.addEventListener('error', e => window.__errors.push(String(e.message || e.type)), true);
const origError = console.error;
console.error = (...a) => { window.__errors.push(a.join(' ')); origError(...a); };
function probe() {
  const vs = Array.from(document.querySelectorAll('video'));
  if (!vs.every(v => v.readyState >= 2 || v.error)) { setTimeout(probe, 100); return; }
  document.body.setAttribute('data-probe', JSON.stringify({errors: window.__errors,
    videos: vs.map(v => ({src: v.currentSrc, ready: v.readyState, duration: v.duration, error: v.error && v.error.code}))}));
}
window.addEventListener('load', () => setTimeout(probe, 50));
</script>"""


def _chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        path = shutil.which(name)
        if path:
            return path
    pytest.skip("no Chromium here (Debian: apt-get install chromium)")


@pytest.mark.slow
def test_the_html_report_plays_every_video_in_headless_chromium(tiny_spec_dict, tmp_path):
    chromium = _chromium()
    spec = tmp_path / "spec.yaml"
    tiny_spec_dict["output_dir"] = str(tmp_path / "runs")
    spec.write_text(yaml.safe_dump(tiny_spec_dict))
    res = runner.invoke(app, ["eval", "--spec", str(spec), "--policy", "random,frontier", "--scenes",
                              "boxes-01,boxes-02", "--episodes", "1", "--steps", "12", "--video", "2", "--quiet"])
    assert res.exit_code == 0, res.output
    run = tmp_path / "runs" / "baselines"
    res = runner.invoke(app, ["report", str(run), "--format", "html"])
    assert res.exit_code == 0, res.output
    page = (run / "report.html").read_text()
    assert page.count("<video") == 4  # 2 per policy
    probe = run / "probe.html"
    probe.write_text(page.replace("</body>", PROBE + "</body>"))
    out = subprocess.run([chromium, "--headless=new", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=20000",
                          "--dump-dom", probe.as_uri()], capture_output=True, text=True, timeout=120)
    found = re.search(r'data-probe="([^"]*)"', out.stdout)
    assert found, f"the page reported nothing: {out.stderr[-2000:]}"
    result = json.loads(html.unescape(found.group(1)))
    assert result["errors"] == []
    assert len(result["videos"]) == 4
    for v in result["videos"]:
        assert v["error"] is None and v["ready"] >= 2, v
        assert v["duration"] == pytest.approx(13 / 5, abs=0.05), v  # the reset and 12 steps at 5 fps
