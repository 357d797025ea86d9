"""A bench's output directory is its own: ``bench.json`` lists its settings and every file it wrote.

A second bench into a directory that holds another bench's files is refused (one line, exit 2) unless
``--resume`` (finish that bench: its finished rows are kept) or ``--overwrite`` (remove the files the
old ``bench.json`` lists, and only those, then start afresh). Files the bench did not write are never
touched.
"""

from __future__ import annotations

import hashlib
import json
import os
from contextlib import contextmanager
from pathlib import Path

from .. import __version__
from ..errors import ScenarioError
from ..files import atomic_write, process_alive

MANIFEST = "bench.json"
RESULTS = "results.csv"  # with bench.json, what makes a directory a bench's
LOCK = ".bench.lock"  # the pid of the bench writing there now


def bench_settings(units) -> dict:
    """What a bench's rows depend on besides their seeds, for --resume to compare: per unit (scenario
    variant × controller) its scenario file's content (sha256), its overrides (the variant's and the grid's
    included), its duration and its first seed (--first-seed); and the package version. A resume may add
    seeds (after the first) and units."""
    from ..scenario import resolve_path

    def digest(name):
        try:
            return hashlib.sha256(resolve_path(name).read_bytes()).hexdigest()[:16]
        except (OSError, ScenarioError):
            return None

    return {"version": __version__,
            "units": {u.slug: {"scenario file": digest(u.scenario), "overrides": list(u.overrides),
                               "duration": u.duration, "first seed": u.seeds[0]} for u in units}}


def check_resumable(out: Path, settings: dict) -> None:
    """Refuse (one line) to resume a bench whose bench.json records other settings for a unit both plan (or
    another version), naming the unit and what differs; a bench.json without settings (older) is accepted."""
    try:
        earlier = json.loads((out / MANIFEST).read_text()).get("settings")
    except (OSError, ValueError, AttributeError):
        return
    if not isinstance(earlier, dict):
        return
    if earlier.get("version") != settings["version"]:
        raise ScenarioError(f"--resume: the bench in {out} ran nsb-mujoco {earlier.get('version')}, this is "
                            f"{settings['version']}: its rows would not compare; use another --out")
    before = earlier.get("units") if isinstance(earlier.get("units"), dict) else {}
    for slug, now in settings["units"].items():
        then = before.get(slug)
        if not isinstance(then, dict):
            continue  # a unit this bench adds
        for key, value in now.items():
            if then.get(key) != value:
                raise ScenarioError(f"--resume: {slug} ran in {out} with another {key} ({_short(then.get(key))}, "
                                    f"now {_short(value)}): its rows would not compare; use another --out")


def _short(value) -> str:
    text = json.dumps(value)
    return text if len(text) <= 80 else text[:77] + "..."


@contextmanager
def locked(out: Path):
    """out belongs to this bench while the block runs (LOCK holds its pid); another live bench's lock is
    refused with one line, a dead one's (a bench killed) is taken over."""
    path = out / LOCK
    for _ in range(2):
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            check_unlocked(out)
            path.unlink(missing_ok=True)  # stale: its bench is gone
            continue
        with os.fdopen(fd, "w") as f:
            f.write(f"{os.getpid()}\n")
        break
    try:
        yield
    finally:
        path.unlink(missing_ok=True)


def check_unlocked(out: Path) -> None:
    """Refuse (one line) an out that another live bench is writing to (its LOCK)."""
    try:
        pid = int((out / LOCK).read_text().strip() or 0)
    except (OSError, ValueError):
        return
    if pid > 0 and pid != os.getpid() and process_alive(pid):
        raise ScenarioError(f"--out {out}: another bench (pid {pid}) is writing there; wait for it to end "
                            "or use another --out")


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
