"""Shared test helpers, the test tiers (markers by cost) and the browser fixtures."""

from __future__ import annotations

import inspect
import math
import os
import subprocess
import sys
import time
import types
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent


# ---- tiers ------------------------------------------------------------------------------------
# Each test gets the markers of what it costs (registered in pyproject.toml); the rest get
# `fast`, the unit tier the README's fast command runs (`pytest -m fast`). `slow` (minutes)
# and `sim` (a training, a search or an expert's evaluation: seconds to a minute) are set by
# hand; the others here, at collection:
#   browser     uses a browser fixture (`page`, `open_browser`) or carries @pytest.mark.browser
#   cli         starts a process: uses the `cli` fixture, or its code (or a helper of the tests
#               it calls, or a fixture it uses) names `subprocess` or `run_cli`
#   wheel       builds the wheel and installs it in a fresh venv (by hand: tests/test_packaging.py)
#   hypothesis  a Hypothesis property test (hundreds of generated cases)
COST_MARKERS = ("slow", "sim", "browser", "cli", "wheel", "hypothesis")
BROWSER_FIXTURES = frozenset({"page", "open_browser"})
_SPAWNS = frozenset({"subprocess", "run_cli"})
TIERS = pytest.StashKey[dict[str, set[str]]]()
"""Node id -> cost markers of every collected test (before `-m` deselects any)."""


def _starts_processes(func: object, seen: set[types.CodeType]) -> bool:
    """Whether `func`, or a function of the tests it names, names `subprocess` or `run_cli`."""
    code = getattr(func, "__code__", None)
    if code is None or code in seen:
        return False
    seen.add(code)
    namespace = getattr(func, "__globals__", {})
    stack = [code]
    while stack:
        c = stack.pop()
        stack.extend(k for k in c.co_consts if isinstance(k, types.CodeType))
        for name in c.co_names:
            if name in _SPAWNS:
                return True
            target = namespace.get(name)
            if inspect.isfunction(target) and Path(target.__code__.co_filename).parent == TESTS \
                    and _starts_processes(target, seen):
                return True
    return False


def _cost(item: pytest.Item) -> set[str]:
    """The cost markers of `item`, those set by hand and those its code and fixtures imply."""
    found = {m for m in COST_MARKERS if item.get_closest_marker(m) is not None}
    fixtures = set(getattr(item, "fixturenames", ()))
    if fixtures & BROWSER_FIXTURES:
        found.add("browser")
    if "cli" in fixtures:
        found.add("cli")
    func = getattr(item, "obj", None)
    if getattr(func, "is_hypothesis_test", False):
        found.add("hypothesis")
    info = getattr(item, "_fixtureinfo", None)
    defs = [d.func for ds in (info.name2fixturedefs.values() if info else ()) for d in ds]
    seen: set[types.CodeType] = set()
    if any(_starts_processes(f, seen) for f in (func, *defs)):
        found.add("cli")
    return found


@pytest.hookimpl(tryfirst=True)  # before `-m` deselects by these markers
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    tiers = config.stash.setdefault(TIERS, {})
    for item in items:
        cost = _cost(item)
        for name in sorted(cost - {m.name for m in item.iter_markers()}):
            item.add_marker(name)
        if not cost:
            item.add_marker("fast")
        if "browser" in cost and not HAVE_CHROMIUM:
            item.add_marker(pytest.mark.skip(reason="Debian chromium is not installed"))
        tiers[item.nodeid] = cost


def run_cli(*args: str, cwd: Path | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run `studio ARGS` in a subprocess, as a user would."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "studio.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout, check=False)


def design_doc(**params: object) -> str:
    """Design file text of v5 with `params` changed (or added)."""
    import json

    from studio.design import PRESETS

    base: dict[str, object] = dict(PRESETS["v5"].parameters())
    base.update(params)
    return json.dumps({"schema_version": 1, "name": "t", "parameters": base})


@pytest.fixture
def cli():
    return run_cli


def _expert_copies(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                   stale: tuple[str, ...]) -> Path:
    """A folder in place of `POLICY_DIR` holding the shipped experts' weights re-labelled as
    trained under the current metric of their level (as a retraining would leave them), but
    those named in `stale`, whose copy carries no metric version (read as grasp-v1)."""
    import torch

    from studio.policies import experts
    from studio.task.definition import TaskConfig

    folder = tmp_path / "experts"
    for level, sub in (("grasp", ""), ("poses", "poses"), ("reorient", "reorient")):
        src, dst = experts.POLICY_DIR / sub, folder / sub
        dst.mkdir(parents=True, exist_ok=True)
        for entry in src.glob("*.pt"):
            doc = torch.load(entry, map_location="cpu", weights_only=True)
            training = dict(doc.get("training") or {})
            training.pop("metric_version", None)
            if not (level == "grasp" and entry.stem in stale):
                training["metric_version"] = TaskConfig(level=level).metric_version
            doc["training"] = training
            torch.save(doc, dst / entry.name)
    monkeypatch.setattr(experts, "POLICY_DIR", folder)
    return folder


@pytest.fixture
def current_experts(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The shipped experts as if trained under the current metric (`_expert_copies`), in
    place of `POLICY_DIR`; returns the folder: the tests that pick an expert by its metric
    do not depend on which shipped expert is current (the reorient one is benchmark v2's)."""
    return _expert_copies(tmp_path, monkeypatch, ())


@pytest.fixture
def stale_v3(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The experts of `current_experts` with v3's made stale: its copy has no metric version
    of its training (a policy trained before versions were recorded reads as grasp-v1).
    Returns the stale file."""
    return _expert_copies(tmp_path, monkeypatch, ("v3",)) / "v3.pt"


# ---- waiting ----------------------------------------------------------------------------------
def wait_for(predicate: Callable[[], object], timeout: float = 30.0, what: str = "") -> None:
    """Poll `predicate` until it is true; fail after `timeout` [s] naming `what`."""
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, f"timed out after {timeout:g} s waiting for {what}"
        time.sleep(0.02)


# ---- browser tests: Playwright driving Debian's Chromium headless -----------------------------
try:
    from studio.ui.browser import chromium_path

    chromium_path()
    HAVE_CHROMIUM = True
except Exception:  # noqa: BLE001 - whatever is missing, the browser tests cannot run
    HAVE_CHROMIUM = False


def browser(func: Any) -> Any:
    """Marks a test that opens Chromium itself (not through `page` or `open_browser`):
    `browser`, and skipped where Debian's chromium is missing."""
    skip = pytest.mark.skipif(not HAVE_CHROMIUM, reason="Debian chromium is not installed")
    return pytest.mark.browser(skip(func))


def skip_without_chromium() -> None:
    """Skip the whole calling test module where Debian's chromium is missing."""
    if not HAVE_CHROMIUM:
        pytest.skip("Debian chromium is not installed", allow_module_level=True)


_BROWSERS: list[Any] = []
"""The Chromium of the outermost open tab, while it is open (Playwright's sync API runs one
at a time in a thread: a tab opened inside another one opens in the same browser)."""


@contextmanager
def _open_page(url: str, width: int = 1400, height: int = 900) -> Iterator[Any]:
    from studio.ui.browser import headless_page

    if _BROWSERS:
        context = _BROWSERS[-1].new_context(viewport={"width": width, "height": height},
                                            accept_downloads=True)
        try:
            page = context.new_page()
            page.goto(url)
            yield page
        finally:
            context.close()
        return
    with headless_page(url, width, height) as page:
        _BROWSERS.append(page.context.browser)
        try:
            yield page
        finally:
            _BROWSERS.pop()


@pytest.fixture(scope="session")
def open_browser() -> Callable[..., Any]:
    """`with open_browser(url, width, height) as page:` a tab of headless Chromium on `url`
    (studio.ui.browser.headless_page; inside another open tab, a new context of its
    browser). A test using it is marked `browser`, and skipped where Debian's chromium is
    missing."""
    return _open_page


@pytest.fixture(scope="module")
def studio(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory):
    """The module's studio server on a free port, with an empty runs folder; a module's
    `STUDIO_OPTIONS` (keyword arguments of `Studio`) change it."""
    from studio.ui.app import Studio

    options = {"runs_dir": tmp_path_factory.mktemp("runs"),
               **getattr(request.module, "STUDIO_OPTIONS", {})}
    st = Studio(port=0, **options)
    yield st
    st.stop()


@pytest.fixture(scope="module")
def page(request: pytest.FixtureRequest, studio, open_browser):
    """A browser tab on the module's studio, ready: its sliders shown, its session
    registered and viser's software-WebGL toast hidden. A module's `VIEWPORT` (width,
    height) [px] sizes it (default 1400 x 900)."""
    from studio.ui.browser import close_notifications

    width, height = getattr(request.module, "VIEWPORT", VIEWPORT)
    with open_browser(f"http://127.0.0.1:{studio.port}", width, height) as page:
        page.wait_for_function("document.querySelectorAll('[role=slider]').length > 5")
        # the sliders show before the tab's session is registered (at the end of connect)
        wait_for(lambda: studio.sessions, 60, "the tab's session")
        close_notifications(page)
        yield page


VIEWPORT = (1400, 900)
"""The browser tab's default size [px]."""


def slider_thumb(page: Any, folder: str, label: str) -> Any:
    """The draggable thumb of the slider `label` in folder `folder`."""
    from studio.ui.browser import panel_folder

    box = panel_folder(page, folder)
    target = box.locator(f"xpath=.//label[normalize-space(text())='{label}']").first
    ident = target.get_attribute("for")
    return page.locator(f'[id="{ident}"] [role="slider"]')


def project(camera: Any, point: Any, width: int = VIEWPORT[0],
            height: int = VIEWPORT[1]) -> tuple[float, float]:
    """Pixel of a scene point in the tab's view (pinhole camera of viser's vertical fov;
    the canvas fills the `width` x `height` page)."""
    import numpy as np

    pos, look = np.asarray(camera.position), np.asarray(camera.look_at)
    fwd = (look - pos) / np.linalg.norm(look - pos)
    right = np.cross(fwd, np.asarray(camera.up_direction))
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    d = np.asarray(point) - pos
    f = 0.5 * height / math.tan(0.5 * camera.fov)
    return 0.5 * width + f * (d @ right) / (d @ fwd), 0.5 * height - f * (d @ up) / (d @ fwd)


def screenshot(page: Any) -> Any:
    """The page as an (H, W, 3) int array of RGB."""
    import io

    import numpy as np
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"), dtype=int)


def _differ(a: Any, b: Any) -> int:
    """Pixels in which two screenshots differ by more than 20 of 255 in a channel."""
    return int((abs(a - b).max(axis=2) > 20).sum())


def settled_screenshot(page: Any, unlike: Any = None, still: float = 0.5,
                       timeout: float = 30.0, pixels: int = 20) -> Any:
    """A screenshot once the view has stood still for `still` [s] (every screenshot taken
    meanwhile differs from it in fewer than `pixels` pixels); with `unlike`, a screenshot,
    only once the view has first changed from it."""
    end = time.monotonic() + timeout
    ref = screenshot(page)
    while unlike is not None and _differ(ref, unlike) < pixels:
        assert time.monotonic() < end, f"the view did not change in {timeout:g} s"
        ref = screenshot(page)
    since = time.monotonic()
    while time.monotonic() - since < still:
        assert time.monotonic() < end, f"the view did not settle in {timeout:g} s"
        now = screenshot(page)
        if _differ(now, ref) >= pixels:
            ref, since = now, time.monotonic()
    return ref
