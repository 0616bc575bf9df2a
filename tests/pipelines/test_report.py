import os
import shutil
import subprocess

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from pipelines.browser_check import check_html_in_browser, find_chromium
from pipelines.report import Report

# CI sets OMA_REQUIRE_BROWSER=1 so that a missing browser fails instead of skipping.
_REQUIRE = os.environ.get("OMA_REQUIRE_BROWSER") == "1"


def _report(n_rows=5):
    rep = Report("Test report", subtitle="synthetic")
    rep.add_heading("Section")
    rep.add_text("Some text <with> markup & ampersands.")
    rep.add_table(pd.DataFrame({"mode": np.arange(1, n_rows + 1), "f": np.linspace(1, 2, n_rows)}), caption="tab")
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    ax.set_xlabel("x [Hz]")
    rep.add_figure(fig, caption="a line")
    return rep


def test_html_is_self_contained(tmp_path):
    path = _report().save_html(tmp_path / "r.html")
    text = path.read_text()
    assert "data:image/png;base64," in text
    assert "&lt;with&gt;" in text  # escaped
    assert "<script" not in text and "http://" not in text and "https://" not in text


def test_pdf_pages(tmp_path):
    path = _report(n_rows=120).save_pdf(tmp_path / "r.pdf")
    head = path.read_bytes()[:5]
    assert head == b"%PDF-"
    if shutil.which("pdfinfo") is None:
        if _REQUIRE:
            pytest.fail("pdfinfo (poppler-utils) is required in CI")
        pytest.skip("pdfinfo not installed")
    info = subprocess.run(["pdfinfo", str(path)], capture_output=True, text=True, check=True).stdout
    pages = int(next(l for l in info.splitlines() if l.startswith("Pages:")).split()[1])
    assert pages >= 3  # title/table pages flow over, the figure gets its own page
    out = tmp_path / "page"
    subprocess.run(["pdftoppm", "-png", "-r", "30", "-f", "1", "-l", "1", str(path), str(out)], check=True)
    assert any(p.name.startswith("page") and p.suffix == ".png" for p in tmp_path.iterdir())


@pytest.mark.browser
def test_html_renders_in_chromium(tmp_path):
    if find_chromium() is None:
        if _REQUIRE:
            pytest.fail("chromium is required in CI")
        pytest.skip("chromium not installed")
    path = _report().save_html(tmp_path / "r.html")
    check = check_html_in_browser(path)
    assert check.n_images == 1
    assert check.ok, check


@pytest.mark.browser
def test_browser_check_detects_broken_image_and_console_error(tmp_path):
    if find_chromium() is None:
        pytest.skip("chromium not installed")
    page = tmp_path / "bad.html"
    page.write_text(
        '<!DOCTYPE html><html><head></head><body><img src="data:image/png;base64,AAAA">'
        "<script>console.error('boom')</script></body></html>"
    )
    check = check_html_in_browser(page)
    assert check.n_images == 1 and check.n_broken == 1
    assert check.console_errors
    assert not check.ok
