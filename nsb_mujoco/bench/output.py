"""A bench's output directory is its own: ``bench.json`` lists its settings and every file it wrote.

The same bench again (the same scenarios, controllers, seeds, settings and outputs: :func:`bench_record`) into
its directory runs again there, each unit's new rows replacing that unit's earlier ones as it finishes (so an
interrupted rerun leaves a whole results.csv of the one bench). A bench into a directory that holds another
bench's files is refused (one line, exit 2) unless ``--resume`` (finish that bench: its finished rows are kept)
or ``--overwrite`` (remove the files the old ``bench.json`` lists, and only those, then start afresh). Files
the bench did not write are never touched.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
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


def bench_record(units, figures: bool, video: bool, save_trajectories: bool, settings: dict | None = None) -> dict:
    """What bench.json records of a bench besides its files: its units, seeds per unit, which outputs it writes,
    and the settings its rows depend on (``settings``, default bench_settings(units)). A bench whose record
    equals the one in its --out is the same bench, run again."""
    return {"units": [u.slug for u in units], "seeds": sorted({len(u.seeds) for u in units}), "figures": figures,
            "video": video, "save_trajectories": save_trajectories,
            "settings": bench_settings(units) if settings is None else settings}


# how a refusal names what differs between a record and the one in --out (bench_record's keys; the outputs by
# what the earlier bench did)
RECORD_WORDS = {"units": "other scenarios or controllers", "seeds": "another --seeds"}
OUTPUT_WORDS = {"figures": ("without figures (--no-figures)", "with figures"),
                "video": ("without --video", "with --video"),
                "save_trajectories": ("without --save-trajectories", "with --save-trajectories")}


def record_difference(body: dict, record: dict) -> str | None:
    """What makes the bench recorded in ``body`` (bench.json's content) another bench than ``record``'s (words for
    a message), or None: the same bench."""
    for key, value in record.items():
        then = body.get(key)
        if then == value:
            continue
        if key in OUTPUT_WORDS:
            return f"it ran {OUTPUT_WORDS[key][bool(then)]}"
        if key != "settings" or not isinstance(then, dict):
            return f"it ran {RECORD_WORDS.get(key, 'other ' + key)}"
        if then.get("version") != value["version"]:
            return f"it ran nsb-mujoco {then.get('version')}"
        before = then.get("units") if isinstance(then.get("units"), dict) else {}
        for slug, now in value["units"].items():
            old = before.get(slug) if isinstance(before.get(slug), dict) else {}
            for name, setting in now.items():
                if old.get(name) != setting:
                    return f"{slug} ran with another {name}"
        return "it ran other settings"
    return None


def read_manifest(out: Path, flag: str) -> dict | None:
    """out's bench.json as a dict (None: there is none), or ScenarioError (one line, naming ``flag``'s way out)
    for one that is a directory, cannot be read or is not a JSON object."""
    path = out / MANIFEST
    if path.is_dir():
        raise ScenarioError(f"{flag}: {path} is a directory, not a bench's record; move it away or use another --out")
    try:
        text = path.read_text()
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as err:
        raise ScenarioError(f"{flag}: cannot read {path} ({getattr(err, 'strerror', None) or err}); move the "
                            "bench's files away or use another --out") from None
    try:
        body = json.loads(text)
    except ValueError as err:
        body = err
    if not isinstance(body, dict):
        raise ScenarioError(f"{flag}: {path} is not a bench's record (not a JSON object); move the bench's files "
                            "away or use another --out")
    return body


def check_resumable(out: Path, settings: dict, rows=(), grid_keys=()) -> dict:
    """The settings of each unit recorded in out's bench.json (slug → settings), checked for a resume that keeps
    ``rows`` (results.csv's finished rows): a row is kept only if bench.json is readable and records the
    settings its unit ran with, equal to this bench's for a unit both plan (and the same version); anything
    else is refused with one line naming the unit and what differs, or the way out."""
    body = read_manifest(out, "--resume")
    rows = list(rows)
    if body is None or not isinstance(body.get("settings"), dict) or not isinstance(
            body["settings"].get("units"), dict):
        if not rows:
            return {}  # nothing kept: nothing to vouch for
        what = f"no {MANIFEST}" if body is None else f"a {MANIFEST} without the bench's settings"
        raise ScenarioError(f"--resume: {out} holds {len(rows)} finished row(s) in {RESULTS} but {what}: the "
                            "settings they ran with are unknown, so they cannot be kept; " + (
                                f"move {RESULTS} away or use another --out" if body is None else
                                "--overwrite to start afresh, or another --out"))
    earlier = body["settings"]
    if earlier.get("version") != settings["version"]:
        raise ScenarioError(f"--resume: the bench in {out} ran nsb-mujoco {earlier.get('version')}, this is "
                            f"{settings['version']}: its rows would not compare; use another --out")
    before = earlier["units"]
    for slug, now in settings["units"].items():
        then = before.get(slug)
        if not isinstance(then, dict):
            continue  # a unit this bench adds (a row of it without settings is refused below)
        for key, value in now.items():
            if then.get(key) != value:
                raise ScenarioError(f"--resume: {slug} ran in {out} with another {key} ({_short(then.get(key))}, "
                                    f"now {_short(value)}): its rows would not compare; use another --out")
    for row in rows:
        slug = row_slug(row, grid_keys)
        if not isinstance(before.get(slug), dict):
            raise ScenarioError(f"--resume: {RESULTS} in {out} holds a row of {slug} (seed {row['seed']}) whose "
                                f"settings {MANIFEST} does not record: it cannot be kept; --overwrite to start "
                                "afresh, or another --out")
    return {slug: value for slug, value in before.items() if isinstance(value, dict)}


def row_slug(row: dict, grid_keys) -> str:
    """The slug (plan.RunUnit.slug) of the unit a results row belongs to."""
    from .plan import figure_tag, safe_name

    return figure_tag(row["scenario"], [(k, row.get(k)) for k in grid_keys]) + "__" + safe_name(row["controller"])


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


def listed_files(out: Path, flag: str = "--out") -> list[str] | None:
    """The files out's bench.json lists (None: no bench.json), each a relative path inside out; a bench.json
    that cannot be read, or whose ``files`` is not such a list, is refused (ScenarioError, one line): a bench
    removes or keeps exactly the files its own record lists, and cannot tell which those are."""
    body = read_manifest(out, flag)
    if body is None:
        return None
    files = body.get("files")
    if not isinstance(files, list) or not all(isinstance(f, str) and f.strip() for f in files):
        raise ScenarioError(f"{flag}: {out / MANIFEST}'s files is not a list of file names (got "
                            f"{_short(files)}): not a bench's record; move the bench's files away or use another --out")
    for name in files:
        norm = os.path.normpath(name)
        if os.path.isabs(name) or norm == "." or norm == ".." or norm.startswith(".." + os.sep) or "\0" in name:
            raise ScenarioError(f"{flag}: {out / MANIFEST} lists {name!r}, which is not a file inside {out}: not a "
                                "bench's record; move the bench's files away or use another --out")
    return list(files)


def claim(out: Path, resume: bool, overwrite: bool, record: dict | None = None) -> tuple[list[str], bool]:
    """Make out this bench's directory: the files an earlier bench wrote there that stay listed (resume, or the
    same bench again: ``record``, bench_record's, equal to out's), and whether it is the same bench again."""
    flag = "--resume" if resume else "--overwrite" if overwrite else "--out"
    listed = listed_files(out, flag)
    if resume:
        return listed or ([RESULTS] if (out / RESULTS).exists() else []), False
    if listed is None and not (out / RESULTS).exists():
        return [], False  # nothing of a bench here (other files are left alone)
    if overwrite:
        if listed is None:
            raise ScenarioError(f"--out {out}: holds a {RESULTS} that no {MANIFEST} lists; --overwrite removes "
                                "only listed files: move it away or use another --out")
        root = out.resolve()
        for name in listed:
            path = (out / name).resolve()
            if path.is_relative_to(root) and path.is_file():
                path.unlink()
        remove_stale_temporaries(out)
        return [], False
    shown = RESULTS
    if listed is not None:
        difference = record_difference(read_manifest(out, flag), record) if record is not None else "another bench"
        if difference is None:
            return listed, True
        shown = f"{MANIFEST}: {difference}"
    raise ScenarioError(f"--out {out}: holds another bench's files ({shown}): --resume to finish that bench, "
                        "--overwrite to replace it, or another --out")


# where a bench writes its files, and what their names end with (files.atomic_write's temporaries beside them)
BENCH_FOLDERS = {".": (".json", ".csv", ".md"), "figures": (".png",), "trajectories": (".npz",), "videos": (".mp4",)}
TEMPORARY = re.compile(r"^\.(?P<name>.+)\.[A-Za-z0-9_]{8}\.tmp$")


def remove_stale_temporaries(out: Path) -> list[Path]:
    """Remove what a killed bench (or worker) left of its atomic writes: ``.NAME.XXXXXXXX.tmp`` beside a file a
    bench writes (files.atomic_write), in out and its figures/, trajectories/ and videos/. Called with out
    locked (no live bench writes there); returns the files removed."""
    removed = []
    for folder, suffixes in BENCH_FOLDERS.items():
        where = out / folder
        if not where.is_dir() or where.is_symlink() and folder != ".":
            continue
        for path in where.iterdir():
            match = TEMPORARY.match(path.name)
            if match and match["name"].endswith(suffixes) and path.is_file() and not path.is_symlink():
                path.unlink(missing_ok=True)
                removed.append(path)
    return removed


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
