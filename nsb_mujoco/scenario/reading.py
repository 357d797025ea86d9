"""Reading scenario files, and the variants and suites files beside them: a shipped scenario's name or a path
to its file, and YAML read safely — numbers as users write them (``1e6``), a key given twice refused, the size
bounded before any value is built. Every error is a one-line ScenarioError naming the file."""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

import yaml

from ..errors import ScenarioError


def scenario_dir() -> Path:
    return Path(str(resources.files("nsb_mujoco.scenarios")))


def shipped_scenarios() -> list[str]:
    return sorted(p.stem for p in scenario_dir().glob("*.yaml"))


def resolve_path(name_or_path: str) -> Path:
    """A shipped scenario name (``paper_case1_2d``) or a path to a YAML file."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if path.is_dir():
            raise ScenarioError(f"{name_or_path}: is a directory; expected a scenario file (YAML) or a shipped name")
        if path.exists() and not path.is_file():
            raise ScenarioError(f"{name_or_path}: not a regular file (a FIFO, socket or device); expected a "
                                "scenario file (YAML)")
        if not path.is_file():
            raise ScenarioError(f"{name_or_path}: no such scenario file")
        return path
    shipped = scenario_dir() / f"{name_or_path}.yaml"
    if shipped.is_file():
        return shipped
    raise ScenarioError(f"{name_or_path}: neither a file nor a shipped scenario "
                        f"(shipped: {', '.join(shipped_scenarios())})")


def scenario_label(source: str) -> str:
    """A scenario as messages name it: a shipped one by its name, a file by its path as given."""
    path = Path(source)
    try:
        if path.parent.resolve() == scenario_dir().resolve() and path.suffix == ".yaml":
            return path.stem
    except OSError:
        pass
    return source


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads 1e6 and 2.5E-3 as numbers (YAML 1.2), as users write them."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                  |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                  |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                  |[-+]?\.(?:inf|Inf|INF)
                  |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


class _UniqueKeyLoader(_Loader):
    """_Loader that refuses a mapping key given twice (YAML keeps the last silently)."""


def _unique_mapping(loader, node, deep=False):
    seen = set()
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":  # `<<: *anchor`: its keys may be given again here
            continue
        key = loader.construct_object(key_node, deep=deep)
        try:
            twice = key in seen
        except TypeError:  # a list or mapping as a key
            kind = "list" if isinstance(key, list) else "mapping" if isinstance(key, dict) else type(key).__name__
            raise ScenarioError(f"line {key_node.start_mark.line + 1}: a key must be a plain value, got a {kind}") from None
        if twice:
            raise ScenarioError(f"line {key_node.start_mark.line + 1}: {key!r} is defined twice")
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _unique_mapping)


MAX_YAML_BYTES = 1 << 20  # a scenario, variants or suites file: at most 1 MiB
MAX_YAML_NODES = 100_000  # and at most this many nodes once every alias is expanded ("billion laughs")


def _expanded_nodes(node, sizes: dict, open_: set) -> int:
    """How many nodes ``node`` stands for with every alias expanded (memoized per node); ScenarioError past
    MAX_YAML_NODES or on an alias inside its own anchor."""
    key = id(node)
    if key in sizes:
        return sizes[key]
    if key in open_:
        raise ScenarioError(f"line {node.start_mark.line + 1}: an alias refers to its own anchor (a cycle)")
    open_.add(key)
    children = (node.value if isinstance(node, yaml.SequenceNode)
                else [n for pair in node.value for n in pair] if isinstance(node, yaml.MappingNode) else [])
    total = 1
    for child in children:
        total += _expanded_nodes(child, sizes, open_)
        if total > MAX_YAML_NODES:
            raise ScenarioError(f"more than {MAX_YAML_NODES:,} values once its aliases are expanded (line "
                                f"{node.start_mark.line + 1})")
    open_.discard(key)
    sizes[key] = total
    return total


def parse_yaml(text: str):
    """YAML text as Python values (``_UniqueKeyLoader``: a key given twice refused), bounded: at most
    MAX_YAML_BYTES characters and MAX_YAML_NODES nodes after alias expansion, checked before any value is
    built."""
    if len(text) > MAX_YAML_BYTES:
        raise ScenarioError(f"{len(text):,} characters: larger than the {MAX_YAML_BYTES:,} accepted")
    if "\0" in text:
        raise ScenarioError(f"a NUL character at line {text.count(chr(10), 0, text.index(chr(0))) + 1}: not a text file")
    loader = _UniqueKeyLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _expanded_nodes(node, {}, set())
        return loader.construct_document(node)
    finally:
        loader.dispose()


def read_yaml(path: Path):
    """A YAML file's content (numbers as users write them: _Loader; a key given twice in a mapping refused:
    YAML would keep the last silently). A read or syntax error is a ScenarioError naming the file."""
    try:
        size = path.stat().st_size
        if size > MAX_YAML_BYTES:
            raise ScenarioError(f"{size:,} bytes: larger than the {MAX_YAML_BYTES:,} accepted")
        return parse_yaml(path.read_text())
    except ScenarioError as err:
        raise ScenarioError(f"{path}: {err}") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ScenarioError(f"{path}: not valid YAML{where} ({getattr(err, 'problem', err)})") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ScenarioError(f"{path}: cannot read ({err})") from None


ENTRY_NAME = re.compile(r"^[a-z0-9_]+$")  # the names of a variants or suites file


def read_named_entries(path: Path, kind: str, keys, shape: str) -> list[tuple[str, str, dict]]:
    """A YAML file that maps names (``[a-z0-9_]+``) to mappings whose keys are among ``keys`` (a variants or a
    suites file), as (name, where, entry) with ``where`` the file and name for messages; [] for an empty file.
    A wrong name, entry or key is a ScenarioError naming them; ``kind`` names the entries (variant, suite),
    ``shape`` says what an entry holds."""
    raw = read_yaml(path)
    if raw is None:
        return []
    if not isinstance(raw, dict):
        raise ScenarioError(f"{path}: expected a mapping from {kind} names to entries")
    out = []
    for name, entry in raw.items():
        if not isinstance(name, str) or not ENTRY_NAME.match(name):
            raise ScenarioError(f"{path}: {kind} name {name!r}: expected lower-case letters, digits and _")
        where = f"{path}: {name}"
        if not isinstance(entry, dict):
            raise ScenarioError(f"{where}: expected a mapping with {shape}")
        unknown = sorted(set(map(str, entry)) - set(keys))
        if unknown:
            raise ScenarioError(f"{where}.{unknown[0]}: unknown key (allowed: {', '.join(sorted(keys))})")
        out.append((name, where, entry))
    return out


def read_raw(name_or_path: str) -> tuple[dict, str]:
    path = resolve_path(name_or_path)
    raw = read_yaml(path)
    if not isinstance(raw, dict):
        raise ScenarioError(f"{path}: expected a mapping of scenario keys at the top level")
    return raw, str(path)
