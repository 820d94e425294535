"""The documentation's figures, generated from the reproductions' stored results (never typed).

``cgda reproduce NAME --publish`` copies a reproduction's ``results.json``, ``results.md`` and the figures it
cites into ``docs/results/data/NAME/``, then rewrites every generated piece of the documentation (the pages
under ``docs/`` and ``README.md``) from the stored results. A generated piece sits between two markers::

    <!-- generated: dmf-2015 both -->
    ...the table, as the reproduction's snippets(results)["both"] gives it...
    <!-- /generated -->

and may sit inside a sentence (``<!-- generated: paint success.paint.iet -->19/20 = ...<!-- /generated -->``).
:func:`stale` lists the pieces that differ from what their stored results give (a figure edited by hand, or
results published without the pages rewritten); the tests fail on any.
"""

from __future__ import annotations

import json
import re
import shutil
from collections.abc import Iterator
from pathlib import Path

from cgda._io import atomic_write
from cgda.errors import SettingsError
from cgda.runner.reproduce import RESULTS_JSON, RESULTS_MD, get_reproduction, results_markdown

ROOT = Path(__file__).resolve().parents[2]
DATA = Path("docs") / "results" / "data"
MARKER = re.compile(r"<!-- generated: ([a-z0-9][a-z0-9-]*) ([A-Za-z0-9.-]+) -->(.*?)<!-- /generated -->", re.DOTALL)
_CITED = re.compile(r"\]\(([^)/]+\.png)\)")


def stored_results(name: str, root: Path = ROOT) -> dict:
    """The results of reproduction ``name`` as published in ``docs/results/data/NAME/results.json``."""
    path = root / DATA / name / RESULTS_JSON
    if not path.is_file():
        raise SettingsError(f"{path}: no published results of {name!r} (cgda reproduce {name} --publish)")
    return json.loads(path.read_text(encoding="utf-8"))


def documentation_files(root: Path = ROOT) -> list[Path]:
    """The pages that may hold generated pieces: README.md and every Markdown page under docs/ (not the data)."""
    pages = sorted(p for p in (root / "docs").rglob("*.md") if (root / DATA) not in p.parents)
    return [root / "README.md", *pages]


def generated(text: str, where: Path, root: Path = ROOT) -> str:
    """``text`` with every generated piece made again from the stored results."""
    cache: dict[str, dict[str, str]] = {}

    def piece(match: re.Match) -> str:
        name, key = match.group(1), match.group(2)
        if name not in cache:
            cache[name] = get_reproduction(name).snippets(stored_results(name, root))
        if key not in cache[name]:
            raise SettingsError(f"{where}: {name} has no generated piece {key!r} (valid: {', '.join(cache[name])})")
        snippet = cache[name][key]
        body = f"\n{snippet}\n" if "\n" in snippet else snippet
        return f"<!-- generated: {name} {key} -->{body}<!-- /generated -->"

    return MARKER.sub(piece, text)


def stale(root: Path = ROOT) -> Iterator[str]:
    """Where the documentation differs from its stored results: each page's generated piece (``page: name
    key``) and each published ``results.md`` that is not what its ``results.json`` gives."""
    for page in documentation_files(root):
        text = page.read_text(encoding="utf-8")
        fresh = generated(text, page, root)
        if fresh != text:
            for old, new in zip(MARKER.finditer(text), MARKER.finditer(fresh)):
                if old.group(0) != new.group(0):
                    yield f"{page.relative_to(root)}: {old.group(1)} {old.group(2)}"
    for folder in sorted(p for p in (root / DATA).glob("*") if p.is_dir()):
        results = stored_results(folder.name, root)
        markdown = results_markdown(get_reproduction(folder.name), results)
        if (folder / RESULTS_MD).read_text(encoding="utf-8") != markdown:
            yield f"{(folder / RESULTS_MD).relative_to(root)}: not what {RESULTS_JSON} gives"


def publish(name: str, out: Path, root: Path = ROOT) -> list[Path]:
    """Copy reproduction ``name``'s results from ``out`` into the documentation's data, then rewrite every
    generated piece of the documentation; the files written."""
    reproduction = get_reproduction(name)
    source = out / RESULTS_JSON
    if not source.is_file():
        raise SettingsError(f"{out}: no {RESULTS_JSON} (run cgda reproduce {name} --out {out} first)")
    results = json.loads(source.read_text(encoding="utf-8"))
    # results.md made again from the results, by this cgda: what the tests compare it with.
    markdown = results_markdown(reproduction, results)
    target = root / DATA / name
    written = []
    for file_name in _CITED.findall(markdown):
        if not (out / file_name).is_file():
            raise SettingsError(f"{out}: no {file_name}, which results.md cites (cgda reproduce {name} --resume)")
        target.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(out / file_name, target / file_name)
        written.append(target / file_name)
    atomic_write(target / RESULTS_JSON, source.read_bytes())
    atomic_write(target / RESULTS_MD, markdown)
    written += [target / RESULTS_JSON, target / RESULTS_MD]
    for page in documentation_files(root):
        text = page.read_text(encoding="utf-8")
        fresh = generated(text, page, root)
        if fresh != text:
            atomic_write(page, fresh)
            written.append(page)
    return written
