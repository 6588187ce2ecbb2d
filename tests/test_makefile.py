"""The Makefile's set-up of the browser checks: ``make browser`` and the order of ``make test``.

``make test`` must work on a fresh Debian machine with nothing but Python and make: its first step,
``make browser``, installs Debian's chromium with apt-get when ``$(CHROMIUM)`` is missing, and where it
cannot (no apt-get, not root and no password-less sudo) it stops with one line that says what to run.
The tests point ``CHROMIUM`` and ``APT_GET`` at temporary files, so they never install anything.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from test_kernels import kernel_sensitive_tests

from mcs.core.machine import FORCED_ENVIRONMENTS

REPO_ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="GNU make is not installed")


def make_browser(**variables: str) -> subprocess.CompletedProcess:
    args = ["make", "--no-print-directory", "-s", "browser"] + [f"{k}={v}" for k, v in variables.items()]
    # run as a top-level make, also when the suite itself runs under `make test`
    env = {k: v for k, v in os.environ.items() if k not in ("MAKELEVEL", "MAKEFLAGS", "MFLAGS")}
    return subprocess.run(args, cwd=REPO_ROOT, capture_output=True, text=True, timeout=60, env=env)


def test_present_browser_installs_nothing(tmp_path):
    chromium = tmp_path / "chromium"
    chromium.write_text("#!/bin/sh\n")
    chromium.chmod(0o755)
    apt_log = tmp_path / "apt.log"
    fake_apt = tmp_path / "apt-get"
    fake_apt.write_text(f'#!/bin/sh\necho "$@" >> {apt_log}\n')
    fake_apt.chmod(0o755)
    result = make_browser(CHROMIUM=str(chromium), APT_GET=str(fake_apt))
    assert result.returncode == 0, result.stderr
    assert result.stdout == "" and result.stderr == ""
    assert not apt_log.exists(), "apt-get ran although the browser was there"


def test_missing_browser_without_apt_stops_with_one_line(tmp_path):
    result = make_browser(CHROMIUM=str(tmp_path / "chromium"), APT_GET=str(tmp_path / "no-apt-get"))
    assert result.returncode != 0
    ours = [line for line in result.stderr.splitlines() if not re.match(r"make(\[\d+\])?: \*\*\*", line)]
    assert len(ours) == 1, result.stderr
    assert "there is no apt-get" in ours[0]
    assert "sudo apt-get install -y chromium" in ours[0]
    assert str(tmp_path / "chromium") in ours[0]


def test_missing_browser_is_installed_with_apt_get(tmp_path):
    """A fake apt-get records its arguments and 'installs' the browser by creating the file."""
    chromium = tmp_path / "chromium"
    apt_log = tmp_path / "apt.log"
    fake_apt = tmp_path / "apt-get"
    fake_apt.write_text(
        "#!/bin/sh\n"
        f'echo "$DEBIAN_FRONTEND $@" >> {apt_log}\n'
        f'if [ "$1" = install ]; then printf "#!/bin/sh\\n" > {chromium}; chmod 755 {chromium}; fi\n'
    )
    fake_apt.chmod(0o755)
    result = make_browser(CHROMIUM=str(chromium), APT_GET=str(fake_apt))
    if os.geteuid() != 0 and subprocess.run(["sudo", "-n", "true"], capture_output=True).returncode != 0:
        assert result.returncode != 0 and "not root" in result.stderr
        return
    assert result.returncode == 0, result.stderr
    calls = apt_log.read_text().splitlines()
    assert calls[0].split() == ["noninteractive", "update", "-qq"]
    assert calls[1].split() == ["noninteractive", "install", "-y", "-qq", "chromium"]
    assert os.access(chromium, os.X_OK)


def test_make_test_sets_up_the_browser_before_the_browser_checks():
    text = (REPO_ROOT / "Makefile").read_text()
    match = re.search(r"^\tfor step in ([a-z -]+); do", text, flags=re.MULTILINE)
    assert match, "the test target's list of steps was not found"
    steps = match.group(1).split()
    assert steps[0] == "browser", f"make test should install the browser first, not {steps[0]}"
    browser_checks = [s for s in steps if s.endswith("-check")]
    assert "book-check" in browser_checks
    for step in browser_checks:
        recipe = re.search(rf"^{step}:(.*)$", text, flags=re.MULTILINE)
        assert recipe and "browser" in recipe.group(1).split(), f"{step} does not depend on browser"


def test_ci_only_calls_make_test():
    commands = [
        line.strip()
        for line in (REPO_ROOT / ".ci" / "run").read_text().splitlines()
        if line.strip() and not line.lstrip().startswith("#")
    ]
    assert commands[-1] == "make test"
    assert not any("apt-get" in c for c in commands), "the set-up belongs in make test, not in .ci/run"


def test_make_test_runs_the_kernel_sensitive_tests_and_notebooks_under_every_forced_level():
    text = (REPO_ROOT / "Makefile").read_text()
    steps = re.search(r"^\tfor step in ([a-z -]+); do", text, flags=re.MULTILINE).group(1).split()
    assert steps.index("nbval") < steps.index("kernels")
    levels = re.search(r"^KERNEL_LEVELS \?= (.+)$", text, flags=re.MULTILINE).group(1).split()
    assert levels == list(FORCED_ENVIRONMENTS)
    files = set(re.search(r"^KERNEL_TESTS := (.+)$", text, flags=re.MULTILINE).group(1).split())
    assert {f"tests/{name.split('::')[0]}" for name in kernel_sensitive_tests()} | {
        "tests/test_kernels.py"
    } <= files
    recipe = text.split("\nkernels:", 1)[1].split("\n\n", 1)[0]
    assert "$(NBVAL_FLAGS) notebooks" in recipe and "mcs kernels --force $$level" in recipe
