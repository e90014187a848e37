"""The explorer page in a real headless browser (Debian's chromium and chromedriver, driven by
selenium): it loads without console errors, the surface renders, moving a slider plots the
file's values at that level, and hovering shows values with units.

Skipped, saying why, where selenium, chromium or chromedriver is missing (`.ci/run` installs the
browser where apt can)."""

from __future__ import annotations

import io
import shutil
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from qcar_fast import explore
from qcar_fast.engine import SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.sweep import write_grid

webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (pip install '.[test]')")
from selenium.webdriver.common.action_chains import ActionChains  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.common.keys import Keys  # noqa: E402
from selenium.webdriver.support.ui import Select  # noqa: E402

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
if not (Path(CHROMIUM).is_file() and Path(CHROMEDRIVER).is_file()):
    pytest.skip(
        "no browser: chromium and chromedriver not found (apt-get install chromium chromium-driver)",
        allow_module_level=True,
    )

pytestmark = pytest.mark.slow  # a real browser: out of the edit-test loop, in CI

AXES = {"mu": "35:45:3", "k1": "16000:24000:7", "b1": "1000:1800:6", "step_height": "0.02:0.06:5"}
SWEPT = ["step_height", "mu", "k1", "b1"]
WAIT_S = 20.0  # [s] longest wait for a render
# headless; root in a container needs --no-sandbox, a small /dev/shm --disable-dev-shm-usage
BROWSER_ARGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1200,1100")


@pytest.fixture(scope="module")
def grid_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("b") / "g.parquet"
    write_grid(GridSpec.from_strings(AXES, 3), path, SolverConfig(t_end=1.0))
    return path


@pytest.fixture(scope="module")
def page(grid_file: Path) -> Path:
    out = grid_file.with_suffix(".html")
    explore.write_explorer(grid_file, out, max_points=5)  # k1 5 of 7 levels, b1 5 of 6
    return out


@pytest.fixture(scope="module")
def lookup(grid_file: Path) -> dict[str, dict[tuple[float, ...], float]]:
    """metric -> {(step_height, mu, k1, b1): value}, read with pyarrow."""
    t = pq.read_table(grid_file).to_pydict()
    keys = list(zip(*(t[p] for p in SWEPT), strict=True))
    return {m: dict(zip(keys, t[m], strict=True)) for m in ("body_acc_rms", "tire_load_ratio_peak", "susp_travel_peak")}


@pytest.fixture(scope="module")
def driver(page: Path):
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in BROWSER_ARGS:
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    try:
        d = webdriver.Chrome(service=webdriver.ChromeService(CHROMEDRIVER), options=options)
    except Exception as err:  # a driver that does not match the browser, no display libraries, ...
        pytest.skip(f"no browser: chromium did not start ({str(err).splitlines()[0]})")
    d.get(page.as_uri())
    wait_renders(d, 1)
    yield d
    d.quit()


def renders(d) -> int:
    return int(d.execute_script("return Number(document.getElementById('plot').getAttribute('data-renders') || 0)"))


def wait_renders(d, n: int) -> None:
    end = time.monotonic() + WAIT_S
    while renders(d) < n:
        assert time.monotonic() < end, f"the page did not render {n} times within {WAIT_S} s"
        time.sleep(0.05)


def plotted(d) -> dict:
    """The graph div's traces as plotly holds them: x, y, z and name of each."""
    return d.execute_script(
        "return document.getElementById('plot').data.map(t => ({x: t.x, y: t.y, z: t.z, name: t.name || ''}))"
    )


def legend(d) -> list[str]:
    """The names the legend shows (traces drawn with a legend entry)."""
    return d.execute_script(
        "return document.getElementById('plot')._fullData.filter(t => t.visible === true && t.showlegend)"
        ".map(t => t.name)"
    )


def axis_layout(d, axis: str) -> dict:
    return d.execute_script(
        f"const a = document.getElementById('plot')._fullLayout.{axis};"
        "return {type: a.type, range: a.range, autorange: a.autorange}"
    )


def state(d) -> dict:
    return d.execute_script("return window.qcarExplorer.state")


def levels(d) -> dict[str, list[float]]:
    return d.execute_script(
        "const D = JSON.parse(document.getElementById('qcar-data').textContent);"
        "return Object.fromEntries(D.swept.map(a => [a.name, a.levels]))"
    )


def expected(d, lookup, metric: str) -> np.ndarray:
    """The file's values for the page's current slice: rows over y, columns over x, float32."""
    s, lv = state(d), levels(d)
    at = {p: lv[p][s["at"][p]] for p in SWEPT}
    out = np.empty((len(lv[s["y"]]), len(lv[s["x"]])))
    for r, yv in enumerate(lv[s["y"]]):
        for c, xv in enumerate(lv[s["x"]]):
            point = {**at, s["x"]: xv, s["y"]: yv}
            out[r, c] = lookup[metric][tuple(point[p] for p in SWEPT)]
    return out.astype(np.float32).astype(np.float64)


@pytest.mark.slow
def test_loads_without_console_errors_and_renders(driver) -> None:
    severe = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
    assert severe == []
    shot = driver.find_element(By.CSS_SELECTOR, "#plot .main-svg").screenshot_as_png
    from PIL import Image

    pixels = np.asarray(Image.open(io.BytesIO(shot)).convert("RGB")).reshape(-1, 3)
    colours = np.unique(pixels, axis=0)
    white = np.all(pixels > 245, axis=1).mean()
    assert len(colours) > 200, len(colours)  # a heat map, contour lines, labels: a blank plot has a handful
    assert white < 0.7, white
    traces = plotted(driver)
    assert [t["name"] for t in traces][1:4] == [
        "body_acc_rms contours",
        "lift-off boundary (tire_load_ratio_peak = 1)",
        "lift-off side",
    ]


def test_slider_plots_the_files_values_at_that_level(driver, lookup) -> None:
    assert state(driver)["x"] == "k1" and state(driver)["y"] == "b1"
    before = np.array(plotted(driver)[0]["z"], dtype=float)
    np.testing.assert_array_equal(before, expected(driver, lookup, "body_acc_rms"))
    assert before.shape == (5, 5)
    assert plotted(driver)[0]["x"] == levels(driver)["k1"]
    np.testing.assert_allclose(levels(driver)["k1"], np.linspace(16000, 24000, 7)[[0, 2, 3, 5, 6]], rtol=1e-12)
    n = renders(driver)
    # mu: set its value and dispatch the input event, as a drag does
    driver.execute_script(
        "const s = document.getElementById('slider-mu'); s.value = 0; s.dispatchEvent(new Event('input'));"
    )
    wait_renders(driver, n + 1)
    assert state(driver)["at"]["mu"] == 0
    after = np.array(plotted(driver)[0]["z"], dtype=float)
    np.testing.assert_array_equal(after, expected(driver, lookup, "body_acc_rms"))
    assert not np.allclose(after, before)  # mu 35 kg against 40 kg: other values
    assert "= 35 kg" in driver.find_element(By.ID, "value-mu").text
    # step_height with the keyboard: End goes to the highest level
    driver.find_element(By.ID, "slider-step_height").send_keys(Keys.END)
    wait_renders(driver, n + 2)
    assert state(driver)["at"]["step_height"] == 4
    z = np.array(plotted(driver)[0]["z"], dtype=float)
    np.testing.assert_array_equal(z, expected(driver, lookup, "body_acc_rms"))


def test_dropdowns_choose_metric_and_axes(driver, lookup) -> None:
    n = renders(driver)
    Select(driver.find_element(By.ID, "metric")).select_by_value("susp_travel_peak")
    wait_renders(driver, n + 1)
    Select(driver.find_element(By.ID, "yaxis")).select_by_value("step_height")
    wait_renders(driver, n + 2)
    s = state(driver)
    assert (s["metric"], s["x"], s["y"]) == ("susp_travel_peak", "k1", "step_height")
    traces = plotted(driver)
    np.testing.assert_array_equal(np.array(traces[0]["z"], dtype=float), expected(driver, lookup, "susp_travel_peak"))
    # the boundary trace holds the tire load ratio of the same slice; it crosses 1 in it
    ratio = np.array(traces[2]["z"], dtype=float)
    np.testing.assert_array_equal(ratio, expected(driver, lookup, "tire_load_ratio_peak"))
    assert ratio.min() < 1 < ratio.max()
    assert "red line: boundary" in driver.find_element(By.ID, "status").text
    assert driver.find_element(By.ID, "slider-step_height").get_attribute("disabled") is not None
    # picking the y parameter for x swaps the two
    Select(driver.find_element(By.ID, "xaxis")).select_by_value("step_height")
    wait_renders(driver, n + 3)
    assert (state(driver)["x"], state(driver)["y"]) == ("step_height", "k1")


def test_hover_shows_values_with_units(driver) -> None:
    n = renders(driver)
    Select(driver.find_element(By.ID, "metric")).select_by_value("body_acc_rms")
    Select(driver.find_element(By.ID, "xaxis")).select_by_value("k1")
    Select(driver.find_element(By.ID, "yaxis")).select_by_value("b1")
    wait_renders(driver, n + 3)
    drag = driver.find_element(By.CSS_SELECTOR, "#plot .nsewdrag")
    ActionChains(driver).move_to_element(drag).move_by_offset(3, 3).perform()
    end = time.monotonic() + WAIT_S
    text = ""
    while time.monotonic() < end and "m/s^2" not in text:
        text = driver.execute_script(
            "return Array.from(document.querySelectorAll('#plot .hovertext')).map(e => e.textContent).join(' ')"
        )
        time.sleep(0.05)
    assert "k1 = " in text and "N/m" in text and "N*s/m" in text and "body_acc_rms = " in text and "m/s^2" in text
    assert "wheel" in text  # lifts off / stays on the ground
    assert [e for e in driver.get_log("browser") if e["level"] == "SEVERE"] == []


def test_axes_span_exactly_the_swept_range(driver) -> None:
    """The heat map ends at the first and last level of each axis: no half cell beyond them."""
    for axis, name in (("xaxis", "k1"), ("yaxis", "b1")):
        got = axis_layout(driver, axis)
        lv = levels(driver)[name]
        assert got["type"] == "linear" and got["autorange"] is False
        np.testing.assert_allclose(got["range"], [lv[0], lv[-1]], rtol=1e-12)
    assert lv[0] == 1000 and lv[-1] == 1800  # the swept range's ends are kept levels


def test_legend_names_what_is_drawn_and_which_side_lifts_off(driver, lookup) -> None:
    """A slice that crosses the boundary: the red line and the shaded side in the legend; a slice
    in which nothing lifts off: no lift-off entry at all, and the status line says so."""
    assert (state(driver)["x"], state(driver)["y"]) == ("k1", "b1")  # as the hover test left it
    n = renders(driver)
    Select(driver.find_element(By.ID, "yaxis")).select_by_value("step_height")
    wait_renders(driver, n + 1)
    names = legend(driver)
    assert "lift-off boundary (tire_load_ratio_peak = 1)" in names
    assert "wheel lifts off (shaded side, tire_load_ratio_peak >= 1)" in names
    side = [t for t in plotted(driver) if t["name"] == "lift-off side"][0]
    ratio = np.array(side["z"], dtype=float)
    assert ratio.min() < 1 < ratio.max()
    # nothing lifts off at the lowest step: k1 and b1 on the axes, step_height at 0.02 m
    n = renders(driver)
    Select(driver.find_element(By.ID, "yaxis")).select_by_value("b1")
    wait_renders(driver, n + 1)
    n = renders(driver)
    driver.execute_script(
        "const s = document.getElementById('slider-step_height'); s.value = 0; s.dispatchEvent(new Event('input'));"
    )
    wait_renders(driver, n + 1)
    assert expected(driver, lookup, "tire_load_ratio_peak").max() < 1
    assert [t for t in legend(driver) if "lift" in t] == []
    assert "nothing shaded" in driver.find_element(By.ID, "status").text


@pytest.fixture(scope="module")
def log_page(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("log") / "log.parquet"
    spec = GridSpec.from_strings({"k1": "10000:100000:5:log", "b1": "1000:1800:3"}, 3)
    write_grid(spec, path, SolverConfig(t_end=0.5))
    out = path.with_suffix(".html")
    explore.write_explorer(path, out)
    return out


@pytest.mark.slow
def test_log_spaced_levels_on_a_log_axis(driver, log_page: Path) -> None:
    driver.get(log_page.as_uri())
    wait_renders(driver, 1)
    x, y = axis_layout(driver, "xaxis"), axis_layout(driver, "yaxis")
    assert x["type"] == "log" and y["type"] == "linear"
    np.testing.assert_allclose(x["range"], [4.0, 5.0], rtol=1e-12)  # log10 of 10000 and 100000
    np.testing.assert_allclose(y["range"], [1000.0, 1800.0], rtol=1e-12)


@pytest.mark.parametrize("size", [(800, 900), (1280, 1000)])
def test_page_fits_the_window(driver, page: Path, size: tuple[int, int]) -> None:
    """No sideways scrolling at 800 px; the whole plot, x-axis title included, above the fold."""
    driver.set_window_size(*size)
    try:
        driver.get(page.as_uri())
        wait_renders(driver, 1)
        time.sleep(0.3)  # a resize after the first render
        box = driver.execute_script(
            "const t = document.querySelector('#plot .xtitle').getBoundingClientRect();"
            "const p = document.getElementById('plot').getBoundingClientRect();"
            "return {inner: [window.innerWidth, window.innerHeight], scroll: document.documentElement.scrollWidth,"
            " title: t.bottom, plot: [p.right, p.bottom]}"
        )
        width, height = box["inner"]
        assert box["scroll"] <= width, box
        assert box["plot"][0] <= width and box["title"] <= height and box["plot"][1] <= height, box
    finally:
        driver.set_window_size(1200, 1100)
