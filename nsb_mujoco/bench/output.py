"""A bench's output directory is its own: ``bench.json`` lists its settings and every file it wrote.

A second bench into a directory that holds another bench's files is refused (one line, exit 2) unless
``--resume`` (finish that bench: its finished rows are kept) or ``--overwrite`` (remove the files the
old ``bench.json`` lists, and only those, then start afresh). Files the bench did not write are never
touched.
"""

from __future__ import annotations

import json
from pathlib import Path

from .. import __version__
from ..errors import ScenarioError
from ..files import atomic_write

MANIFEST = "bench.json"
RESULTS = "results.csv"  # with bench.json, what makes a directory a bench's


def listed_files(out: Path) -> list[str] | None:
    """The files out's bench.json lists (None: no readable bench.json)."""
    try:
        files = json.loads((out / MANIFEST).read_text())["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return [f for f in files if isinstance(f, str)]


def claim(out: Path, resume: bool, overwrite: bool) -> list[str]:
    """Make out this bench's directory; the files an earlier bench wrote there that stay listed (resume)."""
    listed = listed_files(out)
    if resume:
        return listed or ([RESULTS] if (out / RESULTS).exists() else [])
    if listed is None and not (out / RESULTS).exists():
        return []  # nothing of a bench here (other files are left alone)
    if overwrite:
        if listed is None:
            raise ScenarioError(f"--out {out}: holds a {RESULTS} that no {MANIFEST} lists; --overwrite removes "
                                "only listed files: move it away or use another --out")
        root = out.resolve()
        for name in listed:
            path = (out / name).resolve()
            if path.is_relative_to(root) and path.is_file():
                path.unlink()
        return []
    shown = MANIFEST if listed is not None else RESULTS
    raise ScenarioError(f"--out {out}: holds another bench's files ({shown}): --resume to finish that bench, "
                        "--overwrite to replace it, or another --out")


class Manifest:
    """bench.json of a running bench: its settings and the files written so far (rewritten on each add)."""

    def __init__(self, out: Path, settings: dict, files=()):
        self.out, self.settings = out, settings
        self.files = list(dict.fromkeys(files))
        self.add()

    def add(self, *paths) -> None:
        for path in paths:
            name = str(Path(path).resolve().relative_to(self.out.resolve()))
            if name not in self.files:
                self.files.append(name)
        body = {"version": __version__, **self.settings, "files": [MANIFEST, *(f for f in self.files if f != MANIFEST)]}
        atomic_write(self.out / MANIFEST, lambda f: f.write(json.dumps(body, indent=1).encode() + b"\n"))
