"""Browser check of the built book: every page of the table of contents, opened in headless Chromium.

The browser tests run only when ``MCS_BOOK_HTML`` names the built HTML (``make book-check`` sets it,
after ``make book`` has built ``_build/html``); a plain ``pytest tests`` skips them, since they need a
fresh build, and checks that every file of ``_toc.yml`` exists and that the maths check below finds
what it should on small synthetic pages (those need Chromium at ``/usr/bin/chromium``).

Chromium runs with no network at all: every request that is not a local file is aborted, and the
browser is given a proxy that does not exist and a host resolver that resolves nothing, so a page
that needs the network shows it. The book carries its own MathJax (``sphinx-mathjax-offline``
copies MathJax 3 into ``_static/mathjax``), so the maths must render offline.

For every page listed in ``_toc.yml`` it fails if

- the page shows a Python traceback or any other error or stderr output (myst-nb marks these outputs
  with the CSS classes ``output traceback`` and ``output stderr``; the traceback header text is
  searched for as well, in case one is printed to stdout);
- an image does not load (``img.complete`` false or ``naturalWidth`` 0);
- the page is a chapter (a notebook in ``notebooks/``) and none of its cell outputs is an image;
- its maths does not render (see ``math_problems``): once MathJax has finished typesetting, a TeX
  delimiter (``\\(``, ``\\)``, ``\\[``, ``\\]``, ``$$``) is still visible in the text outside code and
  rendered maths, MathJax rendered an error (``mjx-merror``, ``data-mjx-error``) or logged one, a
  MathJax file failed to load, or a maths element (Sphinx's ``span.math`` / ``div.math``, emitted for
  every role, directive and dollar maths) holds no rendered ``mjx-container``.

A full-page screenshot of each page is saved to ``_build/screenshots/<page>.png``, after MathJax has
typeset it. A chapter that wants to demonstrate an exception should catch it and print the message.
Widget pages still ask for the ipywidgets and require.js scripts from a CDN; those requests fail
offline, which the book accepts (each explorer has a static figure beside it).
"""

from __future__ import annotations

import importlib.util
import os
import re
from contextlib import contextmanager
from pathlib import Path

import pytest
import yaml
from chromium_browser import CHROMIUM, OFFLINE_ARGS, launched

REPO_ROOT = Path(__file__).resolve().parent.parent
BOOK_HTML = os.environ.get("MCS_BOOK_HTML")
TRACEBACK_TEXT = "Traceback (most recent call last)"
# outputs myst-nb renders for errors and stderr; docutils system messages (build problems shown inline)
ERROR_SELECTORS = ("div.output.traceback", "div.output.stderr", "div.system-message", ".problematic")

needs_build = pytest.mark.skipif(
    not BOOK_HTML, reason="browser check of the built book: run `make book-check` (sets MCS_BOOK_HTML)"
)
needs_chromium = pytest.mark.skipif(
    not CHROMIUM.exists(),
    reason=f"the maths check runs in Chromium, and {CHROMIUM} is missing"
    " (apt-get install -y chromium; `make test` installs it)",
)

# how long a page's MathJax may take to load and typeset everything
MATHJAX_TIMEOUT_MS = 30_000
TEX_DELIMITERS = ("\\(", "\\)", "\\[", "\\]", "$$")
# where TeX delimiters are legitimate text: code (code cells, printed outputs, inline code, shell
# sessions), rendered maths (MathJax's own output), and what is not page text at all
NOT_PROSE = (
    "pre, code, kbd, samp, .highlight, .cell_input, mjx-container, "
    "script, style, noscript, template, textarea"
)
# Sphinx writes every maths role, directive and dollar maths as one of these; MathJax renders into it
MATH_SELECTOR = "span.math, div.math"

WAIT_FOR_MATHJAX_JS = """async (timeoutMs) => {
  const deadline = Date.now() + timeoutMs;
  const startBy = Date.now() + Math.min(timeoutMs, 3000);
  const sleep = ms => new Promise(resolve => setTimeout(resolve, ms));
  const loaded = document.querySelector('script[src*="mathjax" i]') !== null;
  const started = () => window.MathJax && window.MathJax.startup && window.MathJax.startup.promise;
  while (!started()) {
    if (!loaded) return null;  // a page without maths may not load MathJax at all
    // the page has loaded, so a deferred script has run by now: a short grace, not the whole timeout
    if (Date.now() > startBy) return `MathJax did not start (its script did not load or run)`;
    await sleep(50);
  }
  const late = sleep(Math.max(0, deadline - Date.now()))
    .then(() => `MathJax did not finish typesetting within ${timeoutMs} ms`);
  try {
    return await Promise.race([window.MathJax.startup.promise.then(() => null), late]);
  } catch (error) {
    return `MathJax failed: ${(error && error.message) || error}`;
  }
}"""

MATH_STATE_JS = """([notProse, delimiters, mathSelector]) => {
  const rawTex = [];
  const walker = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
  for (let node = walker.nextNode(); node; node = walker.nextNode()) {
    const parent = node.parentElement;
    if (!parent || parent.closest(notProse)) continue;
    if (delimiters.some(d => node.textContent.includes(d))) {
      rawTex.push(node.textContent.replace(/\\s+/g, ' ').trim().slice(0, 200));
    }
  }
  const errors = Array.from(document.querySelectorAll('mjx-merror, [data-mjx-error]'),
    el => (el.getAttribute('data-mjx-error') || el.textContent).trim().slice(0, 200));
  const maths = Array.from(document.querySelectorAll(mathSelector));
  const untypeset = maths.filter(el => el.querySelector('mjx-container') === null)
    .map(el => el.textContent.replace(/\\s+/g, ' ').trim().slice(0, 200));
  return {rawTex, errors: [...new Set(errors)], maths: maths.length,
          rendered: document.querySelectorAll('mjx-container').length, untypeset};
}"""


class MathJaxLog:
    """What MathJax says on a page, collected from before it opens: console errors and uncaught page
    errors that come from MathJax, and requests for MathJax files that failed (a file missing from
    ``_static/mathjax``, or a CDN that the offline browser cannot reach)."""

    def __init__(self, page):
        self.errors: list[str] = []
        page.on("console", self._console)
        page.on("pageerror", self._page_error)
        page.on("requestfailed", self._request_failed)

    def _console(self, message):
        source = (message.location or {}).get("url", "")
        if message.type == "error" and ("mathjax" in message.text.lower() or "/mathjax/" in source.lower()):
            self.errors.append(f"console error from MathJax: {message.text[:300]}")

    def _page_error(self, error):
        text = f"{error.message}\n{error.stack or ''}"
        if "mathjax" in text.lower():
            self.errors.append(f"uncaught error in MathJax: {error.message[:300]}")

    def _request_failed(self, request):
        if "mathjax" in request.url.lower():
            self.errors.append(f"MathJax file failed to load ({request.failure}): {request.url}")


def math_problems(page, log: MathJaxLog, timeout_ms: int = MATHJAX_TIMEOUT_MS) -> list[str]:
    """Wait until MathJax has typeset ``page`` (a loaded Playwright page), then return what is wrong
    with its maths, one line per problem: an empty list means the maths rendered (or there is none).
    ``log`` must have been attached to the page before it was opened."""
    problems = []
    waited = page.evaluate(WAIT_FOR_MATHJAX_JS, timeout_ms)
    if waited:
        problems.append(waited)
    state = page.evaluate(MATH_STATE_JS, [NOT_PROSE, list(TEX_DELIMITERS), MATH_SELECTOR])
    problems += [f"raw TeX visible outside code: {text!r}" for text in state["rawTex"][:10]]
    if len(state["rawTex"]) > 10:
        problems.append(f"... and {len(state['rawTex']) - 10} more text nodes with raw TeX")
    problems += [f"MathJax error: {text!r}" for text in state["errors"][:10]]
    problems += log.errors[:10]
    if state["maths"] and not state["rendered"]:
        problems.append(
            f"the page has {state['maths']} maths elements but MathJax rendered none (no mjx-container)"
        )
    elif state["untypeset"]:
        problems.append(
            f"{len(state['untypeset'])} of {state['maths']} maths elements not typeset, "
            f"e.g. {state['untypeset'][0]!r}"
        )
    return problems


def toc_files(toc_path: Path) -> list[str]:
    """Every file of ``_toc.yml`` (root, parts, chapters, sections), without suffix, in reading order."""
    toc = yaml.safe_load(toc_path.read_text())
    files = [toc["root"]]

    def walk(entries):
        for entry in entries or []:
            if "file" in entry:
                files.append(entry["file"])
            walk(entry.get("sections"))
            walk(entry.get("chapters"))

    walk(toc.get("parts"))
    walk(toc.get("chapters"))
    walk(toc.get("sections"))
    return [re.sub(r"\.(md|ipynb)$", "", f) for f in files]


def is_chapter(page: str) -> bool:
    """A chapter is a notebook in notebooks/."""
    return page.startswith("notebooks/") and (REPO_ROOT / f"{page}.ipynb").is_file()


def html_dir() -> Path:
    path = Path(BOOK_HTML)
    return path if path.is_absolute() else REPO_ROOT / path


PAGES = toc_files(REPO_ROOT / "_toc.yml")


def test_toc_lists_pages_and_chapters():
    assert PAGES[0] == "book/intro"
    assert any(is_chapter(page) for page in PAGES), "the table of contents lists no notebook chapter"
    for page in PAGES:
        sources = [REPO_ROOT / f"{page}{suffix}" for suffix in (".md", ".ipynb")]
        assert any(p.is_file() for p in sources), f"{page} is in _toc.yml but has no .md or .ipynb source"


def test_every_notebook_is_in_the_toc():
    notebooks = sorted(f"notebooks/{p.stem}" for p in (REPO_ROOT / "notebooks").glob("*.ipynb"))
    orphans = [nb for nb in notebooks if nb not in PAGES]
    assert not orphans, f"notebooks missing from _toc.yml (the book would not show them): {orphans}"


@needs_build
def test_every_page_was_built():
    root = html_dir()
    assert root.is_dir(), f"no built book at {root}: run `make book` first"
    missing = [page for page in PAGES if not (root / f"{page}.html").is_file()]
    assert not missing, f"pages of _toc.yml without HTML: {missing}"


@pytest.fixture(scope="module")
def browser():
    with launched(OFFLINE_ARGS) as browser:
        yield browser


@contextmanager
def offline_page(browser):
    """A new page in a context of its own, where every request that is not a local file is aborted,
    with a ``MathJaxLog`` attached before anything loads: yields ``(page, log)``."""
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    context.route(re.compile(r"^(https?|wss?)://"), lambda route: route.abort())
    try:
        page = context.new_page()
        yield page, MathJaxLog(page)
    finally:
        context.close()


@needs_build
@pytest.mark.parametrize("page_name", PAGES)
def test_page_renders_without_errors(browser, page_name):
    html = html_dir() / f"{page_name}.html"
    assert html.is_file(), f"{html} was not built"
    with offline_page(browser) as (page, mathjax_log):
        page.goto(html.as_uri(), wait_until="load")
        # every image decoded (or failed) before we look at it
        page.evaluate(
            "() => Promise.all(Array.from(document.images, img => {"
            " img.loading = 'eager'; return img.decode().catch(() => null); }))"
        )
        problems = math_problems(page, mathjax_log)
        for selector in ERROR_SELECTORS:
            for element in page.query_selector_all(selector):
                problems.append(f"{selector}: {element.inner_text()[:300]!r}")
        if TRACEBACK_TEXT in page.inner_text("body"):
            problems.append(f"the page text contains {TRACEBACK_TEXT!r}")
        broken = page.evaluate(
            "() => Array.from(document.images)"
            ".filter(img => !img.complete || img.naturalWidth === 0)"
            ".map(img => img.getAttribute('src'))"
        )
        problems += [f"image failed to load: {src}" for src in broken]
        if is_chapter(page_name):
            figures = page.query_selector_all(".cell_output img")
            if not figures:
                problems.append("a chapter with no figure: no <img> in its cell outputs")
        heading = page.query_selector("main h1, article h1")
        if heading is None:
            problems.append("the page has no <h1> title")

        shots = REPO_ROOT / "_build" / "screenshots"
        shots.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(shots / f"{page_name.replace('/', '__')}.png"), full_page=True)
        assert not problems, f"{page_name}:\n  " + "\n  ".join(problems)


# The maths check on small pages laid out as Sphinx and myst-nb lay out the book's pages, with the
# MathJax that the book ships (sphinx-mathjax-offline's copy in the virtual environment).

CDN_MATHJAX = "https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-chtml.js"
# TeX delimiters where they are legitimate: a code cell, a printed output, inline code
CODE_WITH_DELIMITERS = (
    r"""
<div class="cell_input"><div class="highlight"><pre>print(r"\[ x \] and \( y \)", "$$")</pre></div></div>
<div class="cell_output"><div class="output stream">"""
    r"""<div class="highlight"><pre>\(a\) $$b$$</pre></div></div></div>
<p>Write inline maths as <code>$x$</code>, which Sphinx turns into <code>\(x\)</code>.</p>
"""
)
GOOD_MATHS = r"""
<p>Energy <span class="math notranslate nohighlight">\(E = \frac{1}{2} m v^2\)</span> of a UAV.</p>
<div class="math notranslate nohighlight">\[ D_{\mathrm{loc}}(f) = \frac{C_n D_n}{f} \]</div>
"""


def shipped_mathjax() -> str:
    """The file URI of the MathJax that sphinx-mathjax-offline copies into the book."""
    spec = importlib.util.find_spec("sphinx-mathjax-offline")
    assert spec is not None and spec.origin, "sphinx-mathjax-offline (requirements.txt) is not installed"
    script = Path(spec.origin).parent / "static" / "mathjax" / "tex-chtml.js"
    assert script.is_file(), f"{script} is missing"
    return script.as_uri()


def synthetic_page(tmp_path: Path, body: str, mathjax: str | None) -> str:
    """Write a page like the book's (MathJax configured as the book configures it, the content in a
    section that MathJax skips unless an element is marked ``math``) and return its URI."""
    head = '<meta charset="utf-8"><title>synthetic</title>'
    if mathjax:
        head += (
            '<script>window.MathJax = {"options": {"processHtmlClass":'
            ' "tex2jax_process|mathjax_process|math|output_area"}}</script>'
            f'<script defer="defer" src="{mathjax}"></script>'
        )
    html = tmp_path / "page.html"
    html.write_text(
        f"<!DOCTYPE html><html><head>{head}</head><body><main>"
        f'<section class="tex2jax_ignore mathjax_ignore"><h1>Synthetic</h1>{body}</section>'
        "</main></body></html>",
        encoding="utf-8",
    )
    return html.as_uri()


def check_synthetic(browser, tmp_path: Path, body: str, mathjax: str | None) -> tuple[list[str], int]:
    """The maths problems of a synthetic page, and how many ``mjx-container`` it rendered."""
    with offline_page(browser) as (page, mathjax_log):
        page.goto(synthetic_page(tmp_path, body, mathjax), wait_until="load")
        problems = math_problems(page, mathjax_log, timeout_ms=15_000)
        return problems, len(page.query_selector_all("mjx-container"))


@needs_chromium
def test_math_check_passes_rendered_maths_and_tex_in_code(browser, tmp_path):
    problems, rendered = check_synthetic(
        browser, tmp_path, GOOD_MATHS + CODE_WITH_DELIMITERS, shipped_mathjax()
    )
    assert problems == []
    assert rendered == 2, "the shipped MathJax did not render both formulas offline"


@needs_chromium
def test_math_check_reports_raw_tex_in_prose(browser, tmp_path):
    body = GOOD_MATHS + CODE_WITH_DELIMITERS + r"<p>The delay is \[ D = \frac{C}{f} \] seconds.</p>"
    problems, rendered = check_synthetic(browser, tmp_path, body, shipped_mathjax())
    assert rendered == 2
    assert problems == [
        "raw TeX visible outside code: " + repr(r"The delay is \[ D = \frac{C}{f} \] seconds.")
    ]


@needs_chromium
def test_math_check_reports_maths_left_as_tex_offline(browser, tmp_path):
    """The book as it was with MathJax on a CDN: offline, every formula stays raw TeX."""
    problems, rendered = check_synthetic(browser, tmp_path, GOOD_MATHS + CODE_WITH_DELIMITERS, CDN_MATHJAX)
    assert rendered == 0
    text = "\n".join(problems)
    assert "MathJax did not start" in text
    assert f"MathJax file failed to load (net::ERR_FAILED): {CDN_MATHJAX}" in text
    assert "raw TeX visible outside code: " + repr(r"\(E = \frac{1}{2} m v^2\)") in text
    assert "the page has 2 maths elements but MathJax rendered none" in text
    assert "print(" not in text and "$x$" not in text, "TeX in code was reported"


@needs_chromium
def test_math_check_reports_mathjax_errors(browser, tmp_path):
    body = GOOD_MATHS + r'<p>Broken <span class="math notranslate nohighlight">\(\frac{1}\)</span>.</p>'
    problems, rendered = check_synthetic(browser, tmp_path, body, shipped_mathjax())
    assert rendered == 3
    assert any(p.startswith("MathJax error") and "frac" in p for p in problems), problems


@needs_chromium
def test_math_check_reports_an_error_element(browser, tmp_path):
    body = (
        '<p><mjx-container><mjx-merror data-mjx-error="Missing close brace">x</mjx-merror>'
        "</mjx-container></p>"
    )
    problems, _ = check_synthetic(browser, tmp_path, body, None)
    assert problems == ["MathJax error: 'Missing close brace'"]
