"""`make site` at smoke scale, opened in a real headless browser (Debian's chromium)."""

import json
import os
import shutil
from pathlib import Path

import nbformat
import pytest

from replication.experiment.paths import REPO
from replication.tools import executed, site
from replication.tools.notebook import quick_parameters
from replication.tools.reproduce import execute_notebook

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
CHROMIUM, DRIVER = shutil.which("chromium"), shutil.which("chromedriver")
REQUIRED = os.environ.get("COVERAGE_DRL_REQUIRE_BROWSER", "") not in ("", "0")


def _browser():
    if not (CHROMIUM and DRIVER):
        if REQUIRED:
            pytest.fail("COVERAGE_DRL_REQUIRE_BROWSER is set but chromium / chromedriver are "
                        "missing (apt-get install chromium chromium-driver)")
        pytest.skip("no chromium: `apt-get install chromium chromium-driver` (.ci/run does)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                 "--window-size=1280,1600",
                 "--host-resolver-rules=MAP * ~NOTFOUND"):  # offline: any fetch fails loudly
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(DRIVER), options=options)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("site")
    params = {**quick_parameters()["00_apc"], "data_dir": str(tmp / "data"),
              "figures_dir": str(tmp / "figures")}
    execute_notebook(NOTEBOOKS / "00_apc.ipynb", params, tmp / "executed" / "00_apc.ipynb")
    page = executed.publish(tmp / "executed" / "00_apc.ipynb", tmp / "published" / "00_apc.ipynb")
    return tmp, site.build([page], figures=tmp / "figures", out=tmp / "site")


def test_published_copies_hold_outputs_but_nothing_that_changes_between_runs(built):
    tmp, _ = built
    nb = nbformat.read(tmp / "published" / "00_apc.ipynb", as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert any(o.get("output_type") == "display_data" and "image/png" in o.get("data", {})
               for c in code for o in c.outputs)
    assert not any("papermill" in c.metadata or "execution" in c.metadata for c in nb.cells)
    assert set(nb.metadata.get("papermill", {})) <= set(executed.KEPT_PAPERMILL)
    assert not any(o.get("name") == "stderr" or executed.WIDGET in o.get("data", {})
                   for c in code for o in c.outputs)
    again = executed.publish(tmp / "executed" / "00_apc.ipynb", tmp / "again.ipynb")
    assert again.read_bytes() == (tmp / "published" / "00_apc.ipynb").read_bytes()


def test_the_site_holds_no_remote_asset(built):
    _, index = built
    pages = sorted(index.parent.rglob("*.html"))
    assert index in pages and index.parent / "api" / "index.html" in pages
    for page in pages:
        text = page.read_text()
        assert "src=\"http" not in text and "href=\"https://cdn" not in text, page.name


def test_every_page_loads_offline_with_its_images_and_no_console_error(built):
    tmp, index = built
    driver = _browser()
    try:
        driver.get(index.as_uri())
        links = {a.get_attribute("href").rsplit("/", 1)[-1]
                 for a in driver.find_elements("css selector", "a")}
        assert {"00_apc.html", "README.html"} <= links
        driver.save_screenshot(str(tmp / "index.png"))
        for page in ["index.html", "00_apc.html", "README.html"]:
            driver.get((index.parent / page).as_uri())
            assert driver.title, page
            widths = driver.execute_script(
                "return Array.from(document.images).map(i => i.complete ? i.naturalWidth : 0)")
            assert widths and min(widths) > 0, (page, widths)
            errors = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
            assert not errors, (page, errors)
    finally:
        driver.quit()
    assert (tmp / "index.png").stat().st_size > 0


def test_every_committed_figure_has_a_caption_from_the_notebook_that_draws_it():
    from replication.tools.site import caption_of, figure_captions

    captions = figure_captions()
    figures = sorted((REPO / "figures").glob("*.png")) + sorted(
        (REPO / "figures").glob("studies/*/*.png"))
    assert figures
    for png in figures:
        caption = caption_of(png.relative_to(REPO / "figures").with_suffix("").as_posix(),
                             captions)
        assert caption and caption != png.stem and caption.endswith(")") and len(caption) > 40, png.name


def test_the_gallery_shows_each_figure_with_its_caption_in_the_browser(built):
    _, index = built
    driver = _browser()
    try:
        driver.get(index.as_uri())
        shown = driver.execute_script(
            "return Array.from(document.querySelectorAll('figure')).map(f => "
            "[f.querySelector('img').getAttribute('src'), f.querySelector('figcaption').innerText])")
    finally:
        driver.quit()
    assert shown
    tmp, _ = built
    for src, caption in shown:
        stem = src.rsplit("/", 1)[-1].removesuffix(".png")
        assert caption.strip() and caption.strip() != stem, (src, caption)
        sidecar = json.loads((tmp / "figures" / f"{stem}.json").read_text())
        # a plot whose colours encode values has a colorbar that says which
        assert not sidecar["color_scales"] or sidecar["colorbars"] >= 1, (stem, sidecar)


def test_the_sidecar_names_the_colour_scales_and_counts_the_colorbars():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from replication.experiment.provenance import colour_scales

    fig, (a, b) = plt.subplots(1, 2)
    a.plot([0, 1])
    a.imshow(np.eye(3) > 0)  # occupied or not: two categories, no scale
    b.set_title("values")
    image = b.imshow(np.arange(4.0).reshape(2, 2))
    assert colour_scales(fig) == {"color_scales": ["values"], "colorbars": 0}
    fig.colorbar(image, ax=b)
    assert colour_scales(fig) == {"color_scales": ["values"], "colorbars": 1}


def test_the_api_reference_shows_every_public_name_with_its_example_in_the_browser(built):
    _, index = built
    driver = _browser()
    try:
        driver.get((index.parent / "api" / "replication" / "envs" / "catalog.html").as_uri())
        text = driver.find_element("tag name", "body").text
        errors = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
        driver.get(index.as_uri())
        links = [a.get_attribute("href") for a in driver.find_elements("css selector", "a")]
    finally:
        driver.quit()
    assert not errors, errors
    assert all(name in text for name in ("make_env", "adapter_for", "register_adapter",
                                         "check_reset", "StartMismatch"))
    assert text.count("Example:") >= 6 and ">>> from replication.envs.catalog import" in text
    assert any(link.endswith("api/index.html") for link in links)
