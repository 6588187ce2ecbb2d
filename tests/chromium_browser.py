"""Debian's Chromium, driven by Playwright, for the browser tests (tests/test_book.py, tests/test_lab.py).

`make browser` installs it at ``/usr/bin/chromium``; Playwright's own browser download is never used.
"""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

CHROMIUM = Path("/usr/bin/chromium")
# headless as root, and no background traffic (this machine's network is closed)
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
# no network below the request routing either: a proxy nobody listens on, and no name resolves
OFFLINE_ARGS = CHROMIUM_ARGS + ["--proxy-server=127.0.0.1:9", "--host-resolver-rules=MAP * ~NOTFOUND"]


@contextmanager
def launched(args: list[str]):
    """A Playwright browser on Debian's Chromium with ``args``, closed afterwards."""
    from playwright import sync_api  # a dependency in requirements.txt: missing means failing, not skipping

    assert CHROMIUM.exists(), f"{CHROMIUM} is missing: `make browser` installs Debian's chromium"
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=str(CHROMIUM), args=args)
        try:
            yield browser
        finally:
            browser.close()
