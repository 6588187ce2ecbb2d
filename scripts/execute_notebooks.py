"""Re-execute the book's notebooks in place, top to bottom, each in a fresh kernel.

Usage::

    python scripts/execute_notebooks.py              # every notebooks/*.ipynb, in name order
    python scripts/execute_notebooks.py notebooks/00_getting_started.ipynb ...
    python scripts/execute_notebooks.py --into /tmp/nbrun     # time them; leave notebooks/ as it is
    python scripts/execute_notebooks.py --render-status       # rewrite the page from the JSON file

``make notebooks`` runs this with the project's ``.venv``. The kernel is always the Python that runs
this script (a private ``python3`` kernelspec pointing at ``sys.executable``), so a user-level
kernelspec of another Python can never be picked up by mistake. The saved files are deterministic:

- no timing metadata (``record_timing=False``, and any old ``metadata.execution`` is dropped);
- ipywidgets model ids, which ipywidgets draws at random, are renumbered in order of appearance;
- the notebook metadata names the plain ``python3`` kernelspec, as nbval expects;
- consecutive stream outputs of a cell are joined (how the kernel splits them depends on the load).

Cells tagged ``raises-exception`` may raise; any other error stops the run with the cell's traceback
and leaves the notebook file untouched.

Each run of a notebook of ``notebooks/`` also updates its entry of ``book/execution_status.json``
(wall and CPU time, whether it trained, the date, the machine and the package versions) and
re-renders the back-matter page ``book/execution_status.md`` from that file; the entries of the
notebooks not run are kept. A notebook *trains* when its kernel takes at least one step of a PyTorch
optimizer: a probe installed in the kernel before the first cell (not saved in the notebook)
registers PyTorch's global optimizer-step hook as soon as ``torch.optim`` is imported and counts the
steps. ``tests/test_execution_status.py`` checks the page against the JSON file and the environment.
"""

from __future__ import annotations

import argparse
import fcntl
import functools
import hashlib
import importlib.util
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from datetime import datetime, timezone
from importlib.metadata import version
from pathlib import Path

import nbformat
import yaml
from ipykernel.kernelspec import get_kernel_dict
from jupyter_client.kernelspec import KernelSpecManager
from jupyter_client.manager import KernelManager
from nbclient import NotebookClient

REPO_ROOT = Path(__file__).resolve().parent.parent


def _load_mcs_module(name: str):
    """``mcs/core/<name>.py`` by its path: importing the ``mcs`` package would import torch (seconds)."""
    spec = importlib.util.spec_from_file_location(f"_mcs_{name}", REPO_ROOT / "mcs" / "core" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_atomic = _load_mcs_module("atomic")
write_json_atomic, write_text_atomic = _atomic.write_json_atomic, _atomic.write_text_atomic
cpu_model = _load_mcs_module("machine").cpu_model

NOTEBOOK_DIR = REPO_ROOT / "notebooks"
TOC = REPO_ROOT / "_toc.yml"
STATUS_JSON = REPO_ROOT / "book" / "execution_status.json"
STATUS_PAGE = REPO_ROOT / "book" / "execution_status.md"
KERNEL_NAME = "python3"
KERNELSPEC_METADATA = {"display_name": "Python 3 (ipykernel)", "language": "python", "name": KERNEL_NAME}
# Environment of every kernel: the same hash seed and no debugger chatter, so reruns print the same.
KERNEL_ENV = {"PYTHONHASHSEED": "0", "PYDEVD_DISABLE_FILE_VALIDATION": "1"}
# ipywidgets model ids: 32 hex digits, or a dashed UUID
UUID_PATTERN = re.compile(r"\b[0-9a-f]{32}\b|\b[0-9a-f]{8}(?:-[0-9a-f]{4}){3}-[0-9a-f]{12}\b")
# The versions the status page records (and the test compares with the installed ones):
# label -> distribution name (None: the interpreter).
VERSIONED = {
    "python": None,
    "numpy": "numpy",
    "torch": "torch",
    "stable-baselines3": "stable-baselines3",
    "jupyter-book": "jupyter-book",
}
VERSION_LABELS = {
    "python": "Python",
    "numpy": "NumPy",
    "torch": "PyTorch",
    "stable-baselines3": "Stable-Baselines3",
    "jupyter-book": "Jupyter Book",
}

# Runs in the kernel before the first cell, as a module of its own (nothing enters the user
# namespace). It counts optimizer steps with torch's global step hook, registered when
# torch.optim.optimizer is first imported (by an import finder, so even a cell that imports torch and
# trains at once is counted), and after every cell writes the counts and the kernel's CPU seconds
# since the probe started to REPORT. Counting changes no computation and prints nothing.
PROBE_SOURCE = r"""
import json
import os
import resource
import sys

TARGET = "torch.optim.optimizer"
steps = {}


def cpu_seconds():
    total = 0.0
    for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN):
        usage = resource.getrusage(who)
        total += usage.ru_utime + usage.ru_stime
    return total


START = cpu_seconds()


def count(optimizer, args, kwargs):
    name = type(optimizer).__name__
    steps[name] = steps.get(name, 0) + 1


hooked = []


def hook(module):
    if not hooked:
        module.register_optimizer_step_post_hook(count)
        hooked.append(module.__name__)


class Finder:
    def find_spec(self, name, path=None, target=None):
        if name != TARGET:
            return None
        sys.meta_path.remove(self)
        for finder in sys.meta_path:
            spec = finder.find_spec(name, path, target) if hasattr(finder, "find_spec") else None
            if spec is not None:
                break
        else:
            return None
        original = spec.loader.exec_module

        def exec_module(module):
            original(module)
            hook(module)

        try:
            spec.loader.exec_module = exec_module
        except AttributeError:  # a loader that takes no attribute: report() hooks after the cell
            pass
        return spec


def report(result=None):
    if TARGET in sys.modules:
        hook(sys.modules[TARGET])
    data = {"optimizer_steps": dict(sorted(steps.items())), "cpu_s": cpu_seconds() - START}
    tmp = REPORT + ".tmp"
    with open(tmp, "w") as handle:
        json.dump(data, handle)
    os.replace(tmp, REPORT)


if TARGET in sys.modules:
    hook(sys.modules[TARGET])
else:
    sys.meta_path.insert(0, Finder())
from IPython import get_ipython

get_ipython().events.register("post_run_cell", report)
report()
"""
PROBE_INSTALL = """\
def __mcs_install_execution_probe():
    import sys, types
    module = types.ModuleType("_mcs_execution_probe")
    module.REPORT = {report!r}
    exec({source!r}, module.__dict__)
    sys.modules[module.__name__] = module
__mcs_install_execution_probe()
del __mcs_install_execution_probe
"""


def write_private_kernelspec(directory: Path) -> Path:
    """A ``python3`` kernelspec whose interpreter is this very Python (the project's venv)."""
    spec_dir = directory / "kernels" / KERNEL_NAME
    spec_dir.mkdir(parents=True)
    spec = get_kernel_dict()  # ipykernel's own spec: argv starts with sys.executable
    spec.update(display_name=KERNELSPEC_METADATA["display_name"], env=KERNEL_ENV)
    (spec_dir / "kernel.json").write_text(json.dumps(spec, indent=1))
    return directory / "kernels"


def widget_model_ids(nb: nbformat.NotebookNode) -> list[str]:
    """The ipywidgets model ids of a notebook, in order of first appearance."""
    state = nb.metadata.get("widgets", {}).get("application/vnd.jupyter.widget-state+json", {})
    text = json.dumps(state.get("state", {}), sort_keys=False)
    for cell in nb.cells:
        for output in cell.get("outputs", []):
            view = output.get("data", {}).get("application/vnd.jupyter.widget-view+json")
            if view:
                text += json.dumps(view)
    ids: list[str] = []
    for match in UUID_PATTERN.findall(text):
        if match not in ids:
            ids.append(match)
    return ids


def renumber_widget_ids(nb: nbformat.NotebookNode, stem: str) -> nbformat.NotebookNode:
    """Replace the random widget model ids with ids derived from the notebook name and their order."""
    ids = widget_model_ids(nb)
    if not ids:
        return nb
    text = nbformat.writes(nb)
    for index, model_id in enumerate(ids):
        stable = hashlib.sha256(f"{stem}:{index}".encode()).hexdigest()[:32]
        text = text.replace(model_id, stable)
    return nbformat.reads(text, as_version=4)


def merge_adjacent_streams(outputs: list) -> list:
    """Join consecutive stream outputs of the same name (stdout, stderr) into one.

    The kernel flushes a stream every 0.2 s, so on a busy machine one cell's prints can arrive as
    two outputs; joined, they are the same whatever the load. Streams on either side of another
    output (a figure) stay apart, so nothing moves on the page.
    """
    merged: list = []
    for output in outputs:
        previous = merged[-1] if merged else None
        if (
            previous is not None
            and output.get("output_type") == "stream"
            and previous.get("output_type") == "stream"
            and previous.get("name") == output.get("name")
        ):
            previous["text"] = "".join(previous["text"]) + "".join(output["text"])
        else:
            merged.append(output)
    return merged


def clean(nb: nbformat.NotebookNode, stem: str) -> nbformat.NotebookNode:
    """Strip run-dependent metadata so that two runs write identical files."""
    for index, cell in enumerate(nb.cells):
        cell.metadata.pop("execution", None)
        if cell.cell_type == "code":
            cell.outputs = merge_adjacent_streams(cell.outputs)
        if nb.nbformat_minor >= 5 and not cell.get("id"):
            cell["id"] = f"{stem[:50]}-{index:03d}"
    nb.metadata["kernelspec"] = dict(KERNELSPEC_METADATA)
    if not widget_model_ids(nb):
        nb.metadata.pop("widgets", None)
    return renumber_widget_ids(nb, stem)


def run_notebook(path: Path, kernel_dirs: Path, timeout_s: int) -> tuple[nbformat.NotebookNode, dict]:
    """Execute the notebook at ``path`` in a fresh kernel, in its own folder; nothing is written.

    Returns the executed (cleaned) notebook and the measurements: ``wall_s`` (from the kernel's
    start to the end of the last cell), ``cpu_s`` (the kernel's user + system seconds, all threads,
    from the first cell on) and ``optimizer_steps`` (PyTorch optimizer steps by optimizer class).
    """
    nb = nbformat.read(path, as_version=4)
    kernel_manager = KernelManager(
        kernel_name=KERNEL_NAME, kernel_spec_manager=KernelSpecManager(kernel_dirs=[str(kernel_dirs)])
    )
    client = NotebookClient(
        nb,
        km=kernel_manager,
        kernel_name=KERNEL_NAME,
        timeout=timeout_s,
        record_timing=False,
        allow_errors=False,
        resources={"metadata": {"path": str(path.parent)}},
    )
    with tempfile.TemporaryDirectory(prefix="mcs-probe-") as tmp:
        report = Path(tmp) / "probe.json"

        async def install_probe(notebook):
            msg_id = client.kc.execute(
                PROBE_INSTALL.format(report=str(report), source=PROBE_SOURCE),
                silent=True,
                store_history=False,
            )
            reply = await client.async_wait_for_reply(msg_id)
            if reply is None or reply["content"]["status"] != "ok":
                content = reply["content"] if reply else {}
                raise RuntimeError(
                    f"the execution probe failed in the kernel: {content.get('evalue', content)}"
                )

        client.on_notebook_start = install_probe
        start = time.perf_counter()
        client.execute()
        elapsed = time.perf_counter() - start
        measured = json.loads(report.read_text())
    nbformat.validate(nb)
    return clean(nb, path.stem), {"wall_s": elapsed, **measured}


def notebook_title(nb: nbformat.NotebookNode) -> str:
    """The text of the notebook's first level-1 markdown heading (its title in the book)."""
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            for line in cell.source.splitlines():
                if line.startswith("# "):
                    return line[2:].strip()
    return ""


# Run in the project's Python, which has torch: this script itself stays without it.
KERNELS_SCRIPT = (
    "import json; from mcs.core.kernels import kernel_info; info = kernel_info(); "
    "print(json.dumps({'torch': info['torch_cpu_capability'], 'numpy': info['numpy_dispatch']}))"
)


@functools.cache  # the same for every notebook of one run
def machine() -> dict:
    """The CPU model, the number of cores, the system and the kernels torch and NumPy run on it
    (:func:`mcs.core.kernels.kernel_info`: PyTorch's CPU capability and NumPy's dispatched feature groups)."""
    done = subprocess.run(
        [sys.executable, "-c", KERNELS_SCRIPT], capture_output=True, text=True, check=True, cwd=REPO_ROOT
    )
    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "system": f"{platform.system()} {platform.machine()}",
        "kernels": json.loads(done.stdout),
    }


def installed_versions() -> dict:
    """The versions of Python and of the packages named in ``VERSIONED``, in this environment."""
    return {
        label: platform.python_version() if dist is None else version(dist)
        for label, dist in VERSIONED.items()
    }


def status_key(path: Path) -> str | None:
    """``notebooks/NAME.ipynb`` for a notebook of the book's folder; None for any other file."""
    path = path.resolve()
    if path.parent != NOTEBOOK_DIR or path.suffix != ".ipynb":
        return None
    return path.relative_to(REPO_ROOT).as_posix()


def toc_files(toc: Path = TOC) -> list[str]:
    """The ``file:`` entries of the table of contents, in order (without suffix)."""
    files: list[str] = []

    def walk(node):
        if isinstance(node, dict):
            if isinstance(node.get("file"), str):
                files.append(re.sub(r"\.(ipynb|md)$", "", node["file"]))
            for key, value in node.items():
                if key != "file":
                    walk(value)
        elif isinstance(node, list):
            for item in node:
                walk(item)

    data = yaml.safe_load(toc.read_text())
    if isinstance(data.get("root"), str):
        files.append(data["root"])
    walk({k: v for k, v in data.items() if k != "root"})
    return files


def book_notebooks(notebook_dir: Path = NOTEBOOK_DIR, toc: Path = TOC) -> list[str]:
    """Every ``notebooks/*.ipynb``, in the order of the table of contents (any not listed last)."""
    present = {p.relative_to(REPO_ROOT).as_posix() for p in notebook_dir.glob("*.ipynb")}
    ordered = [f + ".ipynb" for f in toc_files(toc) if f + ".ipynb" in present]
    return ordered + sorted(present - set(ordered))


def merge(status: dict, entries: list[dict], notebooks: list[str]) -> dict:
    """``status`` with ``entries`` replacing (or adding) theirs, ordered as ``notebooks``; the entries
    of the notebooks not run are kept, those of notebooks that no longer exist are dropped."""
    by_name = {e["notebook"]: e for e in status.get("notebooks", [])}
    by_name.update({e["notebook"]: e for e in entries})
    return {
        "about": "Written by scripts/execute_notebooks.py (make notebooks); book/execution_status.md is "
        "rendered from it. One entry per notebook, in the order of _toc.yml.",
        "notebooks": [by_name[n] for n in notebooks if n in by_name],
    }


def load_status(path: Path = STATUS_JSON) -> dict:
    return json.loads(path.read_text()) if path.is_file() else {"notebooks": []}


@contextmanager
def locked(directory: Path):
    """Hold an exclusive lock on ``directory`` (two runs updating the status do not lose entries)."""
    fd = os.open(directory, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def record_status(
    entries: list[dict],
    json_path: Path = STATUS_JSON,
    page_path: Path = STATUS_PAGE,
    notebooks: list[str] | None = None,
) -> dict:
    """Merge ``entries`` into the JSON file and re-render the page, both written atomically."""
    with locked(json_path.parent):
        status = merge(
            load_status(json_path), entries, notebooks if notebooks is not None else book_notebooks()
        )
        write_json_atomic(json_path, status)
        write_text_atomic(page_path, render(status))
    return status


def trains_text(steps: dict) -> str:
    if not steps:
        return "no"
    return "yes, " + ", ".join(f"{n:,} {name}" for name, n in steps.items()) + " steps"


PAGE_INTRO = """\
(execution-status)=
# Execution status

This page records how the committed outputs of the chapters were produced: how long each notebook
took to execute, whether it trains a network, when it ran, and on which machine with which versions
of the main packages. `make notebooks` (`scripts/execute_notebooks.py`) writes it: it executes each
notebook top to bottom in a fresh kernel of the project's environment, one at a time, saves it, and
updates its row here and in `book/execution_status.json`, the machine-readable file this page is
rendered from; run on some notebooks, the script updates only their rows. `make test` fails when
the page is not current (another list of notebooks, a hand edit, other versions than the installed
ones): then run `make notebooks`.

*Wall* time runs from the kernel's start to the end of the last cell and depends on what else the
machine was doing; *CPU* time is the kernel's user plus system time from the first cell on, over all
its threads, close to what the notebook takes on one free core. A notebook *trains* when its kernel
takes at least one step of a PyTorch optimizer (`torch.optim`): the script counts the steps during
the run with PyTorch's global optimizer-step hook, so the HAPPO trainer, Stable-Baselines3 and a
network fitted by hand in a cell all count, and a chapter that only loads, evaluates or plots
committed results does not.
"""


def _environment_key(entry: dict) -> str:
    return json.dumps({"machine": entry["machine"], "versions": entry["versions"]}, sort_keys=True)


def render(status: dict) -> str:
    """The markdown page for ``status`` (a function of the JSON data only)."""
    entries = status.get("notebooks", [])
    environments: dict[str, tuple[str, dict]] = {}
    for entry in entries:
        environments.setdefault(_environment_key(entry), (chr(ord("A") + len(environments)), entry))
    several = len(environments) > 1
    header = "| Chapter | Wall (s) | CPU (s) | Trains | Executed |" + (" Environment |" if several else "")
    lines = [PAGE_INTRO, header, "|---|--:|--:|---|---|" + (":-:|" if several else "")]
    for entry in entries:
        row = (
            f"| {{doc}}`/{entry['notebook'].removesuffix('.ipynb')}` | {entry['wall_s']:.0f} "
            f"| {entry['cpu_s']:.0f} | {trains_text(entry['optimizer_steps'])} | {entry['executed'][:10]} |"
        )
        lines.append(row + (f" {environments[_environment_key(entry)][0]} |" if several else ""))
    training = [e for e in entries if e["optimizer_steps"]]
    lines += [
        "",
        f"All {len(entries)} notebooks: {sum(e['wall_s'] for e in entries):.0f} s of wall time and "
        f"{sum(e['cpu_s'] for e in entries):.0f} s of CPU time; {len(training)} of them train.",
        "",
        "## Environment" + ("s" if several else ""),
        "",
    ]
    for label, entry in environments.values():
        m = entry["machine"]
        cores = f"{m['cores']} core{'s' if m['cores'] != 1 else ''}"
        if several:
            lines += [f"Environment {label}:", ""]
        lines += [f"- machine: {m['cpu']}, {cores} ({m['system']})"]
        if "kernels" in m:  # entries made before the kernels were recorded have none
            numpy_loops = "+".join(m["kernels"]["numpy"]) or "baseline only"
            lines += [
                f"- kernels: PyTorch {m['kernels']['torch']}, NumPy {numpy_loops} "
                "({ref}`what they change <bitwise-where>`)"
            ]
        lines += [f"- {VERSION_LABELS[k]} {entry['versions'].get(k, '?')}" for k in VERSIONED]
        lines.append("")
    return "\n".join(lines).rstrip("\n") + "\n"


def same_version(label: str, recorded: str | None, installed: str) -> bool:
    """Whether a recorded version is the installed one: exactly for the packages, by feature release
    (3.11) for Python, whose patch releases differ between machines with the same pinned packages."""
    if label == "python" and recorded is not None:
        return recorded.split(".")[:2] == installed.split(".")[:2]
    return recorded == installed


def status_problems(
    status: dict, page: str, notebooks: list[str], versions: dict, toc_notebooks: list[str] | None = None
) -> list[str]:
    """What is not current about the status: one line per problem (empty when it is current).

    ``notebooks``: the book's notebooks in table-of-contents order; ``versions``: the installed ones;
    ``toc_notebooks``: the notebooks the table of contents lists (to report one it lacks).
    """
    problems = []
    recorded = [e.get("notebook") for e in status.get("notebooks", [])]
    for name in notebooks:
        if name not in recorded:
            problems.append(
                f"{name} has no entry in book/execution_status.json: run `make notebooks` "
                f"(or `python scripts/execute_notebooks.py {name}`)"
            )
    for name in recorded:
        if name not in notebooks:
            problems.append(
                f"book/execution_status.json has an entry for {name}, which is not a notebook "
                "of notebooks/: run `make notebooks`"
            )
    if toc_notebooks is not None:
        for name in notebooks:
            if name not in toc_notebooks:
                problems.append(f"{name} is not listed in _toc.yml")
    common = [n for n in recorded if n in notebooks]
    if common != [n for n in notebooks if n in recorded]:
        problems.append(
            "the entries of book/execution_status.json are not in the order of _toc.yml: run "
            "`python scripts/execute_notebooks.py --render-status`"
        )
    for entry in status.get("notebooks", []):
        for label, installed in versions.items():
            recorded_version = entry.get("versions", {}).get(label)
            if not same_version(label, recorded_version, installed):
                problems.append(
                    f"{entry.get('notebook')} was executed with {label} {recorded_version}, but "
                    f"{installed} is installed: run `make notebooks` to execute the notebooks "
                    "with the installed packages"
                )
    try:
        expected = render(status)
    except (KeyError, TypeError, ValueError) as error:
        problems.append(f"book/execution_status.json cannot be rendered ({error!r}): run `make notebooks`")
    else:
        if page != expected:
            problems.append(
                "book/execution_status.md is not what scripts/execute_notebooks.py renders from "
                "book/execution_status.json (do not edit it by hand): run "
                "`python scripts/execute_notebooks.py --render-status`"
            )
    return problems


def execute(path: Path, kernel_dirs: Path, timeout_s: int, into: Path | None = None) -> dict:
    """Execute one notebook and save it (in place, or into the folder ``into``); return its entry."""
    nb, measured = run_notebook(path, kernel_dirs, timeout_s)
    target = path if into is None else into / path.name
    nbformat.write(nb, target)
    key = status_key(path)
    return {
        "notebook": key if key else str(path),
        "title": notebook_title(nb),
        "executed": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "wall_s": round(measured["wall_s"], 1),
        "cpu_s": round(measured["cpu_s"], 1),
        "trains": bool(measured["optimizer_steps"]),
        "optimizer_steps": measured["optimizer_steps"],
        "machine": machine(),
        "versions": installed_versions(),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "notebooks", nargs="*", type=Path, help="notebooks to run (default: notebooks/*.ipynb)"
    )
    parser.add_argument("--timeout", type=int, default=1800, help="seconds allowed per cell (default 1800)")
    parser.add_argument(
        "--into",
        type=Path,
        metavar="DIR",
        help="save the executed notebooks into DIR instead of in place (they still run in "
        "their own folder, and the execution status is still updated)",
    )
    parser.add_argument(
        "--no-status", action="store_true", help="do not update book/execution_status.json and .md"
    )
    parser.add_argument(
        "--render-status",
        action="store_true",
        help="execute nothing: re-render book/execution_status.md from the JSON file",
    )
    args = parser.parse_args(argv)
    if args.render_status:
        record_status([])
        print(f"wrote {STATUS_PAGE.relative_to(REPO_ROOT)}")
        return 0
    paths = args.notebooks or sorted(NOTEBOOK_DIR.glob("*.ipynb"))
    if not paths:
        print(f"no notebooks found in {NOTEBOOK_DIR}", file=sys.stderr)
        return 1
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        print(f"not a notebook file: {', '.join(missing)}", file=sys.stderr)
        return 1
    if args.into is not None:
        args.into.mkdir(parents=True, exist_ok=True)
    os.environ.update(KERNEL_ENV)
    with tempfile.TemporaryDirectory(prefix="mcs-kernel-") as tmp:
        kernel_dirs = write_private_kernelspec(Path(tmp))
        for path in paths:
            print(f"executing {path} ...", flush=True)
            entry = execute(path.resolve(), kernel_dirs, args.timeout, args.into)
            print(
                f"  done in {entry['wall_s']:.1f} s (kernel CPU {entry['cpu_s']:.1f} s; trains: "
                f"{trains_text(entry['optimizer_steps'])})",
                flush=True,
            )
            if args.no_status:
                continue
            if status_key(path) is None:
                print(f"  (not a notebook of {NOTEBOOK_DIR.relative_to(REPO_ROOT)}/: no execution status)")
                continue
            record_status([entry])
    return 0


if __name__ == "__main__":
    sys.exit(main())
