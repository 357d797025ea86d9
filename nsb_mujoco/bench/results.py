"""The benchmark's results files: results.csv (one row per run, rewritten after every unit) and its reading."""

from __future__ import annotations

import csv
import io
from pathlib import Path

from ..core.metrics import INTEGER_METRICS, METRIC_KEYS, VERDICT_KEYS
from ..errors import ScenarioError
from ..files import atomic_write, ensure_writable_dir
from .output import MANIFEST, check_resumable, check_unlocked, claim, read_manifest
from .plan import grid_text

BASE_COLUMNS = ("scenario", "controller", "seed")
# what a row drew from its scenario's randomize section (empty where nothing is drawn): schedules.randomize
DRAW_COLUMNS = ("draw_start", "draw_mass_scale", "draw_disturbance_scale", "draw_obstacle")
# disabled_robots: the robots the verdict did not count, as words (core.metrics.disabled_text), empty for none
TAIL_COLUMNS = ("status", "message", *VERDICT_KEYS, "disabled_robots", *METRIC_KEYS, "steps", "wall_time_s", "steps_per_s", "version",
                *DRAW_COLUMNS)

def columns(grid_keys) -> list[str]:
    return [*BASE_COLUMNS, *grid_keys, *TAIL_COLUMNS]


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def write_results(path: Path, rows, grid_keys) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns(grid_keys), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _cell(row.get(k)) for k in writer.fieldnames})
    atomic_write(path, lambda f: f.write(buf.getvalue().encode()))


def read_results(path: Path, grid_keys) -> list[dict]:
    """Rows of an earlier bench's results.csv; a file that is not one raises ScenarioError."""
    try:
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            header = reader.fieldnames or []
            rows = list(reader)
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise ScenarioError(f"{path}: cannot read the earlier results ({err}); move it away or use another --out")
    if header != columns(grid_keys):
        raise ScenarioError(f"{path}: not the results of this bench (its columns differ: other scenario keys "
                            "swept, or not an nsb-mujoco results file); move it away or use another --out")
    kept, seen = [], {}
    for line, row in enumerate(rows, start=2):
        if _field_count(row) != len(header):
            raise ScenarioError(f"{path}: line {line}: {_field_count(row)} fields where the header has {len(header)} "
                                "(a row cut short or edited); fix or remove that row, or use another --out")
        row = _checked(_typed(row), path, line)
        key = _row_key(row, grid_keys)
        if key in seen:
            raise ScenarioError(f"{path}: line {line}: the same run as line {seen[key]} ({row['scenario']}, "
                                f"{row['controller']}, seed {row['seed']}); remove one of them, or use another --out")
        seen[key] = line
        kept.append(row)
    return kept


def _field_count(row: dict) -> int:
    """The fields a csv.DictReader row had: its values (None where the row was short) and the extras it keeps
    under the key None (where it was long)."""
    return sum(value is not None for key, value in row.items() if key is not None) + len(row.get(None) or ())


STATUSES = ("ok", "diverged", "error")
INTEGER_COLUMNS = ("seed", "steps", *INTEGER_METRICS)  # read back as int, so a kept row is rewritten as it was


def _checked(row: dict, path: Path, line: int) -> dict:
    """An earlier row as --resume keeps it, or ScenarioError naming its line (a row edited or cut short)."""
    seed = row.get("seed")
    if isinstance(seed, bool) or not isinstance(seed, int):
        problem = f"seed {seed!r} is not an integer"
    elif not row.get("scenario") or not row.get("controller"):
        problem = "no scenario or controller"
    elif row.get("status") not in STATUSES:
        problem = f"status {row.get('status')!r} is not one of {', '.join(STATUSES)}"
    else:
        return row
    raise ScenarioError(f"{path}: line {line}: {problem}; fix or remove that row, or use another --out")


def _typed(row: dict) -> dict:
    out = {}
    for key, value in row.items():
        if key in ("scenario", "controller", "status", "message", "failure", "disabled_robots", "version") \
                or value is None:
            out[key] = value
        elif value == "":
            out[key] = None
        elif value in ("True", "False"):
            out[key] = value == "True"
        else:
            try:
                number = float(value)
                out[key] = int(number) if key in INTEGER_COLUMNS and number.is_integer() else number
            except ValueError:
                out[key] = value
    return out


def _row_key(row: dict, grid_keys) -> tuple:
    return (row["scenario"], row["controller"], *[grid_text(row.get(k)) for k in grid_keys], int(row["seed"]))



def prepare_output(out_dir, grid_keys, resume: bool, overwrite: bool = False,
                   settings: dict | None = None) -> tuple[list[dict], list[str]]:
    """Check the output directory is writable and this bench's (output.claim: another bench's files are
    refused unless resume or overwrite; resuming, its settings must be ``settings``, output.bench_settings);
    return the finished rows to keep and the files kept (resuming)."""
    out = ensure_writable_dir(out_dir)
    check_unlocked(out)
    if (out / MANIFEST).is_dir():
        read_manifest(out, "--resume" if resume else "--overwrite" if overwrite else "--out")  # its one line
    results = out / "results.csv"
    if results.is_dir():
        raise ScenarioError(f"--out {out}: {results} is a directory, not a bench's results; move it away or use "
                            "another --out")
    if resume and results.exists():  # a foreign or corrupt file is reported, never overwritten
        earlier = [r for r in read_results(results, grid_keys) if r["status"] in ("ok", "diverged")]
    else:
        earlier = []
    if resume and settings is not None:
        check_resumable(out, settings, earlier, grid_keys)  # a row is kept only with the settings it ran with
    return earlier, claim(out, resume, overwrite)


def earlier_settings(out_dir) -> dict:
    """The unit settings out's bench.json records (slug → settings; {} for none): a resumed bench's record
    keeps those of the units whose rows it keeps without running them."""
    try:
        body = read_manifest(Path(out_dir), "--resume") or {}
    except ScenarioError:
        return {}
    units = body.get("settings", {}).get("units") if isinstance(body.get("settings"), dict) else None
    return {k: v for k, v in units.items() if isinstance(v, dict)} if isinstance(units, dict) else {}
