"""Live check of the ipywidgets explorers: JupyterLab from .venv, driven by headless Chromium.

The book's pages have no kernel, so their explorers are static; in class they run in JupyterLab
(``make lab``). This check proves that they work there. It runs only with ``MCS_LAB_TEST=1``
(``make lab-check`` sets it; a plain ``pytest tests`` skips it), because it starts a server, two
kernels and a browser and takes a minute or two.

- JupyterLab is started from this Python (``.venv``) on 127.0.0.1, a free port and a token of its own,
  with temporary Jupyter config, data and runtime directories and a temporary IPython directory, so
  nothing of the user's ``~/.jupyter`` or ``~/.ipython`` is read or written. Its root directory is a
  temporary copy of ``notebooks/``: running and autosaving never touch the committed notebooks.
  The news prompt and the update check are switched off in those temporary settings. The server is
  shut down after the tests in every case (REST shutdown, then SIGTERM, then SIGKILL to its process
  group, and its kernels by process id), and the test asserts that it exited.
- Chromium (Debian's, through Playwright) may only talk to that server: any other request is aborted
  and fails the test, so the widgets' JavaScript must come from the lab extension, not a CDN.
- For each chosen chapter it opens the notebook, runs Run > Run All Cells, waits until every code
  cell has run and the kernel is idle, checks that no cell printed to stderr, and then moves sliders
  of the explorer with the keyboard, as a reader would. After each move it waits for the explorer to
  redraw and compares what the explorer shows with the number that the test computes itself by
  calling ``mcs`` with the new slider values, rounded as the explorer prints it.
- Figures are drawn as SVG in this test's kernels (an ``ipython_kernel_config.py`` in the temporary
  IPython directory): matplotlib writes each text of an SVG figure into it as a comment as well, so
  a number printed in a plot title can be read back exactly. The notebooks themselves are unchanged.
- The notebooks' kernel must be this environment's ``python3`` (``/api/kernelspecs``, ``/api/sessions``
  and the status bar are checked), and no dialog may be left open (any is accepted and reported).
- Screenshots of the page, the explorer in view, before and after each move go to
  ``_build/screenshots/lab/``.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
from chromium_browser import CHROMIUM_ARGS, launched

from mcs.model.channel import large_scale_gain, uplink_rate
from mcs.model.computing import offloaded_bits, sensed_bits
from mcs.model.config import ScenarioConfig
from mcs.model.energy import sensing_energy, transmit_energy
from mcs.model.theorem1 import local_cpu_bounds

REPO_ROOT = Path(__file__).resolve().parent.parent
SHOTS = REPO_ROOT / "_build" / "screenshots" / "lab"
SERVER_START_S = 120  # a cold start on a busy 2-core machine
RUN_ALL_S = 300  # Run All of one chapter, both chapters running at once
REDRAW_S = 60  # one explorer redraw after a slider move
KERNEL = "python3"  # the kernel the Makefile installs into .venv (ipykernel install --sys-prefix)

pytestmark = pytest.mark.skipif(
    os.environ.get("MCS_LAB_TEST") != "1",
    reason="live JupyterLab check of the explorers: run `make lab-check` (sets MCS_LAB_TEST=1)",
)

CFG = ScenarioConfig()


# ------------------------------------------------------------------------------------------------
# What each explorer shows, computed with mcs (the same calls and the same rounding as the chapter)


def channel_title(values: dict[str, float]) -> str:
    """The title of 02_channel's explorer: plot_rate(...) -> f"z = .., share ..: R = .. Mbit/s"."""
    horizontal, altitude = values["distance (m)"], values["altitude (m)"]
    share, n0 = values["share"], values["N0 (dBm/Hz)"]
    variant = CFG.replace(noise_dbm_per_hz=float(n0))
    distance = np.sqrt(np.square(horizontal) + np.square(altitude))
    rate = uplink_rate(share * variant.bandwidth_hz, large_scale_gain(distance, variant), variant) / 1e6
    return f"z = {altitude:.0f} m, share {share:.2f}: R = {rate:.2f} Mbit/s"


def theorem1_line(values: dict[str, float]) -> str:
    """The line 05_theorem1's explorer prints: the bounds of Theorem 1 for the typical user."""
    xi1, xi2 = round(values["xi1"], 2), round(values["xi2"], 2)
    budget_j, rate_mbps = round(values["E_max (J)"], 3), round(values["R (Mbit/s)"], 1)
    d_s = sensed_bits(xi1, 7.5e6, CFG)
    bounds = local_cpu_bounds(
        sensed_bits=d_s,
        offloaded_bits=offloaded_bits(xi1, xi2, rate_mbps * 1e6, CFG),
        sensing_energy_j=sensing_energy(d_s, CFG),
        tx_energy_j=transmit_energy(xi1, xi2, CFG) * (rate_mbps > 0),
        xi1=xi1,
        cycles_per_bit=300.0,
        energy_budget_j=budget_j,
        f_max_hz=CFG.user_cpu_hz,
        cfg=CFG,
    )
    ghz = {k: float(v) / 1e9 for k, v in bounds.items() if k != "active"}
    return (
        f"f_max = {ghz['f_max']:.3f} GHz, f1 = {ghz['f_data']:.3f} GHz, "
        f"f2 = {ghz['f_energy']:.3f} GHz -> f* = {ghz['f_opt']:.3f} GHz"
    )


@dataclass(frozen=True)
class Explorer:
    notebook: str
    defaults: dict[str, float]  # slider label -> initial value, as in the notebook
    moves: list[tuple[str, str, float]]  # (slider label, key pressed on its handle, value it moves to)
    expected: Callable[[dict[str, float]], str]  # what the explorer shows for these slider values
    shows: str  # "svg-title": a text of the SVG figure; "stdout": the explorer's printed lines


EXPLORERS = {
    "02_channel": Explorer(
        notebook="02_channel.ipynb",
        defaults={"distance (m)": 300.0, "altitude (m)": 100.0, "share": 0.25, "N0 (dBm/Hz)": -127.0},
        # PageUp moves a noUiSlider handle by five steps, an arrow key by one
        moves=[("distance (m)", "PageUp", 350.0), ("altitude (m)", "ArrowRight", 110.0)],
        expected=channel_title,
        shows="svg-title",
    ),
    "05_theorem1": Explorer(
        notebook="05_theorem1.ipynb",
        defaults={"xi1": 0.5, "xi2": 0.4, "E_max (J)": 0.15, "R (Mbit/s)": 8.0},
        # 0.15 J -> 0.125 J makes the energy bound active (f* < f_max); then a faster uplink
        moves=[("E_max (J)", "PageDown", 0.125), ("R (Mbit/s)", "PageUp", 10.5)],
        expected=theorem1_line,
        shows="stdout",
    ),
}


# ------------------------------------------------------------------------------------------------
# The server


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def kernel_pids(runtime_dir: Path) -> list[int]:
    """Processes whose command line names a connection file in our runtime directory: our kernels."""
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmdline = (proc / "cmdline").read_bytes().decode(errors="replace")
        except OSError:
            continue
        if "ipykernel_launcher" in cmdline and str(runtime_dir) in cmdline:
            pids.append(int(proc.name))
    return pids


@dataclass
class LabServer:
    process: subprocess.Popen
    url: str
    token: str
    root: Path
    runtime_dir: Path
    log_path: Path

    def api(self, path: str, method: str = "GET", timeout: float = 10.0):
        request = urllib.request.Request(
            f"{self.url}{path}", method=method, headers={"Authorization": f"token {self.token}"}
        )
        with urllib.request.urlopen(request, timeout=timeout) as response:
            body = response.read()
        return json.loads(body) if body else None

    def log_tail(self, chars: int = 4000) -> str:
        return self.log_path.read_text(errors="replace")[-chars:]

    def wait_ready(self) -> None:
        deadline = time.monotonic() + SERVER_START_S
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise AssertionError(f"JupyterLab exited with {self.process.returncode}:\n{self.log_tail()}")
            try:
                self.api("/api/status", timeout=2.0)
                return
            except (urllib.error.URLError, ConnectionError, TimeoutError):
                time.sleep(0.5)
        raise AssertionError(
            f"JupyterLab did not answer /api/status in {SERVER_START_S} s:\n{self.log_tail()}"
        )

    def stop(self) -> None:
        """REST shutdown (stops the kernels too), else SIGTERM, else SIGKILL to the process group."""
        if self.process.poll() is None:
            try:
                self.api("/api/shutdown", method="POST", timeout=5.0)
            except (urllib.error.URLError, ConnectionError, TimeoutError, OSError):
                pass
        for sig, wait_s in ((None, 20), (signal.SIGTERM, 10), (signal.SIGKILL, 10)):
            if sig is not None and self.process.poll() is None:
                try:
                    os.killpg(self.process.pid, sig)
                except ProcessLookupError:
                    pass
            try:
                self.process.wait(timeout=wait_s)
                break
            except subprocess.TimeoutExpired:
                continue
        # kernels run in sessions of their own; they exit with the server, or are killed here
        for sig in (None, signal.SIGKILL):
            deadline = time.monotonic() + 10
            while kernel_pids(self.runtime_dir) and time.monotonic() < deadline:
                time.sleep(0.2)
            for pid in kernel_pids(self.runtime_dir) if sig else []:
                os.kill(pid, sig)


def write_settings(config_dir: Path, ipython_dir: Path) -> None:
    settings = config_dir / "lab" / "user-settings" / "@jupyterlab"
    user_settings = {
        # no "Would you like to receive official Jupyter news?" prompt, no request for news or updates
        "apputils-extension/notification.jupyterlab-settings": {
            "fetchNews": "false",
            "checkForUpdates": False,
        },
        # every cell in the DOM, so the prompts of all cells can be read
        "notebook-extension/tracker.jupyterlab-settings": {"windowingMode": "none"},
    }
    for name, values in user_settings.items():
        (settings / name).parent.mkdir(parents=True, exist_ok=True)
        (settings / name).write_text(json.dumps(values))
    profile = ipython_dir / "profile_default"
    profile.mkdir(parents=True)
    (profile / "ipython_kernel_config.py").write_text('c.InlineBackend.figure_formats = {"svg"}\n')


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    base = tmp_path_factory.mktemp("lab")
    root = base / "notebooks"
    shutil.copytree(REPO_ROOT / "notebooks", root, ignore=shutil.ignore_patterns(".ipynb_checkpoints"))
    dirs = {name: base / name for name in ("config", "data", "runtime", "ipython")}
    for path in dirs.values():
        path.mkdir()
    write_settings(dirs["config"], dirs["ipython"])
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JUPYTER", "JUPYTERLAB", "IPYTHON"))}
    env.update(
        JUPYTER_CONFIG_DIR=str(dirs["config"]),
        JUPYTER_DATA_DIR=str(dirs["data"]),
        JUPYTER_RUNTIME_DIR=str(dirs["runtime"]),
        IPYTHONDIR=str(dirs["ipython"]),
        JUPYTER_PREFER_ENV_PATH="1",  # kernels of .venv before any of the user's
        PYTHONHASHSEED="0",
        PYDEVD_DISABLE_FILE_VALIDATION="1",
    )
    port, token = free_port(), secrets.token_hex(16)
    command = [
        sys.executable,
        "-m",
        "jupyterlab",
        "--no-browser",
        "--ip=127.0.0.1",
        f"--port={port}",
        "--ServerApp.port_retries=0",
        f"--IdentityProvider.token={token}",
        f"--ServerApp.root_dir={root}",
        "--LabApp.news_url=None",
        "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate",
        "--LabApp.extension_manager=readonly",
    ]
    if os.geteuid() == 0:  # CI runs as root
        command.append("--allow-root")
    log_path = base / "server.log"
    with log_path.open("wb") as log:
        process = subprocess.Popen(
            command,
            cwd=root,
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
        server = LabServer(process, f"http://127.0.0.1:{port}", token, root, dirs["runtime"], log_path)
        try:
            start = time.monotonic()
            server.wait_ready()
            print(f"JupyterLab answered in {time.monotonic() - start:.1f} s")
            yield server
        finally:
            server.stop()
    assert process.returncode is not None, "the JupyterLab server is still running"
    left = kernel_pids(dirs["runtime"])
    assert not left, f"kernels still running after the server stopped: {left}"


def test_server_uses_the_venv_kernel(lab):
    specs = lab.api("/api/kernelspecs")
    assert specs["default"] == KERNEL, specs["default"]
    argv = specs["kernelspecs"][KERNEL]["spec"]["argv"]
    assert argv[0] == sys.executable, (
        f"the {KERNEL} kernel runs {argv[0]}, not this environment's {sys.executable}"
    )


# ------------------------------------------------------------------------------------------------
# The browser


@pytest.fixture(scope="module")
def browser():
    with launched(CHROMIUM_ARGS) as browser:
        yield browser


ALL_CELLS_RAN = """() => {
    const prompts = Array.from(document.querySelectorAll('.jp-Notebook .jp-CodeCell .jp-InputArea-prompt'),
                               p => p.textContent.trim());
    const indicator = document.querySelector('.jp-Notebook-ExecutionIndicator');
    return prompts.length > 0 && prompts.every(p => /^\\[\\d+\\]:$/.test(p))
        && indicator !== null && indicator.dataset.status === 'idle';
}"""

# a fingerprint of the explorer's output area and the kernel's state, to see a redraw settle
OUTPUT_STATE = """cell => {
    const out = cell.querySelector('.widget-interact .widget-output');
    let text = out ? out.innerText : '';
    if (out) for (const img of out.querySelectorAll('img')) text += img.src;
    let hash = 0;
    for (let i = 0; i < text.length; i++) hash = (hash * 31 + text.charCodeAt(i)) | 0;
    const indicator = document.querySelector('.jp-Notebook-ExecutionIndicator');
    return {hash: hash, length: text.length, idle: indicator !== null && indicator.dataset.status === 'idle'};
}"""


@dataclass
class OpenNotebook:
    name: str
    context: object
    page: object
    blocked: list[str]
    dismissed: list[str]
    started: float = 0.0  # time.monotonic() of Run All


def dismiss_dialogs(page, dismissed: list[str]) -> None:
    """Accept any dialog JupyterLab shows (kernel selection, ...), noting its text."""
    for _ in range(5):
        dialog = page.locator(".jp-Dialog")
        if dialog.count() == 0:
            return
        dismissed.append(dialog.first.inner_text()[:300])
        accept = dialog.first.locator(".jp-Dialog-button.jp-mod-accept")
        if accept.count():
            accept.first.click()
        else:
            page.keyboard.press("Escape")
        page.wait_for_timeout(300)


def open_notebook(browser, lab: LabServer, name: str) -> OpenNotebook:
    """Open a chapter in a workspace of its own; only requests to the server are let through."""
    context = browser.new_context(viewport={"width": 1400, "height": 1050})
    blocked: list[str] = []

    def only_the_server(route):
        if route.request.url.startswith(lab.url + "/"):
            route.continue_()
        else:
            blocked.append(route.request.url)
            route.abort()

    context.route("**/*", only_the_server)
    page = context.new_page()
    workspace = name.removesuffix(".ipynb")
    page.goto(f"{lab.url}/lab/workspaces/{workspace}/tree/{urllib.parse.quote(name)}?reset&token={lab.token}")
    return OpenNotebook(name, context, page, blocked, [])


def run_all(lab: LabServer, nb: OpenNotebook) -> None:
    """Once the notebook and its kernel are ready: Run > Run All Cells."""
    page, start = nb.page, time.monotonic()
    cells = len(json.loads((lab.root / nb.name).read_text())["cells"])
    page.wait_for_function(
        f"() => document.querySelectorAll('.jp-Notebook .jp-Cell').length === {cells}",
        timeout=SERVER_START_S * 1000,
    )
    # the kernel of the notebook's metadata started, and idle
    status = page.locator(".jp-StatusBar-Widget").get_by_text(re.compile(r"\| Idle$"))
    status.wait_for(timeout=SERVER_START_S * 1000)
    dismiss_dialogs(page, nb.dismissed)
    assert status.inner_text().startswith("Python 3 (ipykernel) |"), status.inner_text()
    page.keyboard.press("Control+b")  # hide the file browser: more room for the explorer
    page.locator(".lm-MenuBar-item", has_text=re.compile(r"^Run$")).click()
    page.locator(".lm-Menu-item[data-command='runmenu:run-all']").click()
    nb.started = time.monotonic()
    print(f"{nb.name}: open with its kernel idle after {nb.started - start:.0f} s more; Run All")


@pytest.fixture(scope="module")
def notebooks(browser, lab):
    """Every chosen chapter open and run, all at once (each has its own kernel)."""
    opened = {}
    try:
        for key, explorer in EXPLORERS.items():
            opened[key] = open_notebook(browser, lab, explorer.notebook)
        for nb in opened.values():
            run_all(lab, nb)
        for nb in opened.values():
            nb.page.wait_for_function(ALL_CELLS_RAN, timeout=RUN_ALL_S * 1000)
            dismiss_dialogs(nb.page, nb.dismissed)
            print(f"{nb.name}: every cell ran, {time.monotonic() - nb.started:.0f} s after Run All")
        yield opened
    finally:
        for nb in opened.values():
            nb.context.close()


def number(readout: str) -> float:
    """A slider's readout as a number (d3-format writes a minus sign, U+2212)."""
    return float(readout.strip().replace("\u2212", "-"))


def slider_of(cell, label: str):
    slider = cell.locator(
        ".widget-slider", has=cell.page.locator(".widget-label", has_text=re.compile(f"^{re.escape(label)}$"))
    )
    assert slider.count() == 1, f"{slider.count()} sliders labelled {label!r} in the explorer"
    return slider


def shown(cell, kind: str) -> list[str]:
    """The texts the explorer shows: its printed lines, or the texts of its SVG figure."""
    output = cell.locator(".widget-interact .widget-output")
    if kind == "stdout":
        streams = output.locator(".jp-OutputArea-output[data-mime-type='application/vnd.jupyter.stdout']")
        return [line for text in streams.all_inner_texts() for line in text.splitlines() if line.strip()]
    texts = []
    for src in output.locator(".jp-OutputArea-output[data-mime-type='image/svg+xml'] img").evaluate_all(
        "imgs => imgs.map(img => img.src)"
    ):
        assert src.startswith("data:image/svg+xml,"), src[:80]
        svg = urllib.parse.unquote(src.removeprefix("data:image/svg+xml,"))
        texts += [t.strip() for t in re.findall(r"<!-- (.*?) -->", svg, flags=re.DOTALL)]
    return texts


def wait_for_redraw(page, cell, before: dict) -> None:
    """Until the output differs from `before` and then stays the same, with the kernel idle, for 1 s."""
    deadline = time.monotonic() + REDRAW_S
    last, since = None, None
    while time.monotonic() < deadline:
        state = cell.evaluate(OUTPUT_STATE)
        changed = (state["hash"], state["length"]) != (before["hash"], before["length"])
        if changed and state["idle"] and state == last:
            if time.monotonic() - since >= 1.0:
                return
        else:
            last, since = state, time.monotonic()
        page.wait_for_timeout(100)
    raise AssertionError(f"the explorer did not redraw within {REDRAW_S} s of the slider move")


def assert_shows(cell, explorer: Explorer, expected: str, when: str) -> None:
    now = shown(cell, explorer.shows)
    if expected not in now:
        alike = [t for t in now if t.split("=")[0] == expected.split("=")[0]] or now
        raise AssertionError(
            f"{explorer.notebook}, {when}: mcs gives {expected!r}, the explorer shows {alike}"
        )


@pytest.mark.parametrize("key", list(EXPLORERS))
def test_explorer_follows_its_sliders(lab, notebooks, key):
    explorer, nb = EXPLORERS[key], notebooks[key]
    page = nb.page
    kernels = {session["path"]: session["kernel"]["name"] for session in lab.api("/api/sessions")}
    assert kernels.get(nb.name) == KERNEL, (
        f"{nb.name} runs in {kernels.get(nb.name)!r}, not {KERNEL}: {kernels}"
    )
    for text in nb.dismissed:
        print(f"{nb.name}: dismissed a dialog: {text!r}")
    stderr = page.locator(".jp-OutputArea-output[data-mime-type='application/vnd.jupyter.stderr']")
    assert stderr.count() == 0, f"{nb.name}: a cell wrote to stderr: {stderr.first.inner_text()[:500]!r}"
    cells = page.locator(".jp-Notebook .jp-CodeCell", has=page.locator(".widget-interact"))
    assert cells.count() == 1, f"{nb.name}: {cells.count()} cells show an explorer (widgets not rendered?)"
    cell = cells.first
    SHOTS.mkdir(parents=True, exist_ok=True)
    cell.scroll_into_view_if_needed()
    page.screenshot(path=str(SHOTS / f"{key}__0_before.png"))

    values = dict(explorer.defaults)
    for label, value in values.items():  # the sliders start where the notebook puts them
        readout = slider_of(cell, label).locator(".widget-readout").inner_text()
        assert number(readout) == pytest.approx(value, abs=0.006), f"{label}: readout {readout}, not {value}"
    expected = explorer.expected(values)
    assert_shows(cell, explorer, expected, "before any move")

    for move, (label, key_name, new_value) in enumerate(explorer.moves, start=1):
        before = cell.evaluate(OUTPUT_STATE)
        slider = slider_of(cell, label)
        slider.locator(".noUi-handle").press(key_name)
        readout = slider.locator(".widget-readout").inner_text()
        decimals = len(readout.partition(".")[2])
        assert number(readout) == pytest.approx(new_value, abs=0.51 * 10.0**-decimals), (
            f"{label}: {key_name} moved the slider to {readout}, not {new_value}"
        )
        values[label] = new_value
        old_expected, expected = expected, explorer.expected(values)
        assert expected != old_expected, (
            f"moving {label} to {new_value} would not change what the explorer shows"
        )
        wait_for_redraw(page, cell, before)
        slug = re.sub(r"[^a-z0-9]+", "_", label.lower()).strip("_")
        page.screenshot(path=str(SHOTS / f"{key}__{move}_after_{slug}.png"))
        assert_shows(cell, explorer, expected, f"after {key_name} on {label!r} ({values})")

    assert not nb.blocked, f"{nb.name}: requests to anything but the local server: {nb.blocked}"
