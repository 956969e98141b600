"""The documentation says what the code does: every config key, every output field, every link.

* ``docs/config.md`` names every key of the config schema (:class:`chaosplan.config.RunConfig`,
  walked recursively through nested models, lists and mappings of models) as its full
  dotted path in backticks: ``task.t_f.free``, ``constraints.half_spaces[].normal`` (``[]``:
  every entry of a list), ``hybrid.passive.JOINT.stiffness`` (a key the user names, in
  capitals); the free-form mappings (payloads, uncertain parameters, obstacles) the same
  way, and no dotted path there names a key the schema does not have.
* ``docs/outputs.md`` documents every field a real run writes to ``result.json``,
  ``trajectories.npz``, ``plan.json`` and ``scene.json``: a field is documented in its
  file's section when its dotted path is written in backticks there, or when a table
  row names its parent in backticks in the first cell and the field's own key in
  backticks anywhere in the row (``| `gpc` | `order`, `n_b`, ... |``). A top-level
  field is named in the first cell of a row.
* Every relative link (and image) of ``README.md`` and ``docs/*.md`` resolves to a file
  of the repository, and every ``#anchor`` to a heading of its target.
* The documentation is the repository's own: design decisions are in ``docs/design.md``,
  and no file points to a design document outside it.
"""

from __future__ import annotations

import dataclasses
import json
import re
import types
import typing
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest
from pydantic import BaseModel

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
DOCS = REPO / "docs"
CONFIGS = REPO / "configs"
PAGES = [README, *sorted(DOCS.glob("*.md"))]

_SPAN = re.compile(r"`([^`\n]+)`")
#: A user-named key in a documented path (``hybrid.passive.JOINT.stiffness``).
_NAMED = "<NAMED>"
_NAMED_RE = r"[A-Z][A-Z0-9_]*"


def _spans(text: str) -> set[str]:
    """Everything written in backticks."""
    return set(_SPAN.findall(text))


def _without_code_blocks(text: str) -> str:
    return re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)


# --------------------------------------------------------------------------- (a) config keys
def _models_in(tp: Any) -> list[tuple[str, type[BaseModel]]]:
    """``(suffix, model)`` for every pydantic model inside a field's annotation."""
    origin = typing.get_origin(tp)
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return [("", tp)]
    if origin is typing.Annotated:
        return _models_in(typing.get_args(tp)[0])
    if origin in (list, tuple, set, frozenset):
        return [("[]" + s, m) for a in typing.get_args(tp) for s, m in _models_in(a)]
    if origin is dict:
        _, value = typing.get_args(tp)
        return [(f".{_NAMED}" + s, m) for s, m in _models_in(value)]
    if origin in (typing.Union, types.UnionType):
        return [x for a in typing.get_args(tp) for x in _models_in(a)]
    return []


def _literal_keys(tp: Any) -> list[str]:
    """The keys of a ``dict[Literal[...], ...]`` field (``objective.terms``)."""
    if typing.get_origin(tp) is typing.Annotated:
        tp = typing.get_args(tp)[0]
    if typing.get_origin(tp) is dict:
        key, _ = typing.get_args(tp)
        if typing.get_origin(key) is typing.Literal:
            return [str(k) for k in typing.get_args(key)]
    return []


def schema_paths(model: type[BaseModel], prefix: str = "") -> Iterator[str]:
    """Every key of the schema as a dotted path, sections included."""
    for name, field in model.model_fields.items():
        path = prefix + name
        yield path
        for key in _literal_keys(field.annotation):
            yield f"{path}.{key}"
        if path == "objective.terms":  # its keys are the declared terms, checked by the config's validator
            from chaosplan.formulations.support import OBJECTIVE_TERMS

            yield from (f"{path}.{t}" for t in OBJECTIVE_TERMS)
        for suffix, sub in _models_in(field.annotation):
            yield from schema_paths(sub, f"{path}{suffix}.")


def free_form_paths() -> list[str]:
    """The keys of the mappings the schema leaves open, from the records they are read into."""
    from chaosplan.collision import Obstacle
    from chaosplan.uncertainty import Payload, UncertainParameter

    out = []
    for section, record in (
        ("robot.payloads[]", Payload),
        ("uncertainty.parameters[]", UncertainParameter),
        ("constraints.obstacles[]", Obstacle),
    ):
        out += [f"{section}.{f.name}" for f in dataclasses.fields(record)]
    return out


def _path_regex(path: str) -> re.Pattern[str]:
    return re.compile(re.escape(path).replace(re.escape(_NAMED), _NAMED_RE) + r"\Z")


def test_config_doc_names_every_key() -> None:
    from chaosplan.config import RunConfig

    documented = _spans((DOCS / "config.md").read_text())
    expected = list(schema_paths(RunConfig)) + free_form_paths()
    assert len(expected) > 80, "the schema walk found too few keys"
    missing = [p for p in expected if not any(_path_regex(p).match(s) for s in documented)]
    assert not missing, f"docs/config.md does not name these config keys (as `dotted.path`): {missing}"


def test_config_doc_names_no_unknown_key() -> None:
    """A dotted path in docs/config.md that starts with a section must be a key of the schema."""
    from chaosplan.config import RunConfig

    expected = [_path_regex(p) for p in list(schema_paths(RunConfig)) + free_form_paths()]
    sections = set(RunConfig.model_fields)
    shaped = re.compile(r"[a-z_]+(\.[A-Za-z_0-9]+(\[\])?)+\Z")
    stale = sorted(
        s
        for s in _spans((DOCS / "config.md").read_text())
        if shaped.match(s) and s.split(".")[0] in sections and not any(r.match(s) for r in expected)
    )
    assert not stale, f"docs/config.md names keys the schema does not have: {stale}"


def test_config_doc_names_every_uncertainty_kind_and_obstacle_shape() -> None:
    from chaosplan.collision import SHAPE_PARAMETERS
    from chaosplan.uncertainty import KINDS

    documented = _spans((DOCS / "config.md").read_text())
    missing = [k for k in (*KINDS, *SHAPE_PARAMETERS) if k not in documented]
    assert not missing, f"docs/config.md does not name: {missing}"


# --------------------------------------------------------------------------- (b) output fields
def _section(text: str, name: str) -> str:
    """The part of a page under the first heading that names ``name`` in backticks."""
    lines = text.split("\n")
    for i, line in enumerate(lines):
        m = re.match(r"(#+) ", line)
        if m and f"`{name}`" in line:
            level = len(m.group(1))
            end = next(
                (j for j in range(i + 1, len(lines)) if (h := re.match(r"(#+) ", lines[j])) and len(h.group(1)) <= level),
                len(lines),
            )
            return "\n".join(lines[i:end])
    raise AssertionError(f"docs/outputs.md has no section headed `{name}`")


def _rows(section: str) -> list[tuple[set[str], set[str]]]:
    """Every table row as (backticked spans of its first cell, of the whole row)."""
    out = []
    for line in section.split("\n"):
        if line.startswith("|") and not re.match(r"\|[-| ]+\|\s*\Z", line):
            cells = re.split(r"(?<!\\)\|", line)
            out.append((_spans(cells[1]) if len(cells) > 1 else set(), _spans(line)))
    return out


def _normalise(key: str) -> str:
    """Keys that carry a config's names, as the documentation writes them."""
    key = re.sub(r"\Ahalf_space\[\d+\]:.+\Z", "half_space[i]:FRAME", key)
    key = re.sub(r"\A(?!sigma_epigraph\Z).+:epigraph\Z", "NAME:epigraph", key)
    return key


def field_paths(data: Any, prefix: tuple[str, ...] = ()) -> Iterator[tuple[str, ...]]:
    """Every field of a JSON document as a tuple of keys (``"starts[]"`` for a list of objects)."""
    if isinstance(data, dict):
        for key, value in data.items():
            path = (*prefix, _normalise(str(key)))
            yield path
            yield from field_paths(value, path)
    elif isinstance(data, list) and prefix and data and all(isinstance(x, dict) for x in data):
        item = (*prefix[:-1], prefix[-1] + "[]")
        yield item
        for x in data:
            yield from field_paths(x, item)


def documented(path: tuple[str, ...], section: str, rows: list[tuple[set[str], set[str]]]) -> bool:
    full = ".".join(path)
    if full in _spans(section):
        return True
    if len(path) == 1:
        return any(s == full or s.startswith((full + ".", full + "[")) for first, _ in rows for s in first)
    parent, leaf = ".".join(path[:-1]), path[-1]
    return any(parent in first and leaf in row for first, row in rows)


RUNS = [
    pytest.param("pick_place_inverse_time_deterministic", id="inverse-deterministic"),
    pytest.param("pick_place_inverse_time", id="inverse-uncertain"),
    pytest.param("pick_place_forward_effort_deterministic", id="forward-deterministic"),
    pytest.param("double_pendulum_hybrid_power_deterministic", id="hybrid-deterministic", marks=pytest.mark.slow),
]


@pytest.fixture(scope="module", params=RUNS)
def run_folder(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A bundled config run and written (no plots, no viewer page)."""
    from chaosplan.config import load_config
    from chaosplan.run_writer import write_outputs
    from chaosplan.runner import run_scenario
    from chaosplan.scenario import build_scenario

    cfg, base = load_config(CONFIGS / f"{request.param}.yaml")
    out = tmp_path_factory.mktemp(request.param)
    write_outputs(run_scenario(build_scenario(cfg, base)), out, plots=False, html=False)
    return out


@pytest.mark.parametrize("name", ["result.json", "plan.json", "scene.json"])
def test_outputs_doc_has_every_json_field(run_folder: Path, name: str) -> None:
    data = json.loads((run_folder / name).read_text())
    section = _section((DOCS / "outputs.md").read_text(), name)
    rows = _rows(section)
    paths = list(dict.fromkeys(field_paths(data if name == "result.json" else {k: None for k in data})))
    missing = [".".join(p) for p in paths if not documented(p, section, rows)]
    assert not missing, f"docs/outputs.md, section {name}, does not document: {missing}"


def test_outputs_doc_has_every_trajectories_array(run_folder: Path) -> None:
    with np.load(run_folder / "trajectories.npz") as npz:
        keys = list(npz.files)
    rows = _rows(_section((DOCS / "outputs.md").read_text(), "trajectories.npz"))
    named = set().union(*(first for first, _ in rows))
    missing = [k for k in keys if k not in named]
    assert not missing, f"docs/outputs.md, section trajectories.npz, has no row for: {missing}"


# --------------------------------------------------------------------------- (c) links
def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def anchors(page: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for line in _without_code_blocks(page.read_text()).split("\n"):
        m = re.match(r"#+ (.*)", line)
        if not m:
            continue
        base = slug(m.group(1))
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f"{base}-{n}")
    return out


def links(page: Path) -> list[str]:
    return re.findall(r"!?\[[^\]]*\]\(([^)\s]+)\)", _without_code_blocks(page.read_text()))


def test_slug_is_githubs() -> None:
    assert slug("`plan.json` — the portable plan") == "planjson--the-portable-plan"
    assert slug("Sec. 5.2: time-optimal pick-and-place (inverse dynamics)") == "sec-52-time-optimal-pick-and-place-inverse-dynamics"
    assert slug("The paper's misprints") == "the-papers-misprints"


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(REPO)) for p in PAGES])
def test_relative_links_resolve(page: Path) -> None:
    assert DOCS.joinpath("design.md").is_file()
    broken = []
    for target in links(page):
        if re.match(r"[a-z][a-z0-9+.-]*:", target):  # https:, mailto:
            continue
        file_part, _, fragment = target.partition("#")
        dest = (page.parent / file_part).resolve() if file_part else page
        if REPO not in dest.parents and dest != REPO:
            broken.append(f"{target} (outside the repository)")
        elif not dest.exists():
            broken.append(f"{target} (no such file)")
        elif fragment and dest.suffix == ".md" and fragment not in anchors(dest):
            broken.append(f"{target} (no heading #{fragment} in {dest.relative_to(REPO)})")
    assert not broken, f"{page.relative_to(REPO)}: broken links: {broken}"


def test_readme_keeps_the_set_up_commands_and_the_images_it_shows() -> None:
    text = README.read_text()
    for command in (
        'pip install -e ".[test]" && chaosplan run configs/pick_place_inverse_time.yaml --out out/pick_place_inverse_time',
        'pip install -e ".[test]" && python -m pytest',
    ):
        assert command in text
    assert text.index("## Set-up") < text.index("## Commands")
    shown = set(re.findall(r"docs/images/([\w.-]+\.png)", text))
    assert {"pick_place_inverse_time_torques.png", "viewer_pick_place.png"} <= shown


# --------------------------------------------------------------------------- (d) no outside design document
_DESIGN = re.compile(r"design\.md", re.I)


def outside_design_references(path: Path, in_docs: bool) -> list[str]:
    """Lines that name a design document other than docs/design.md (``file:line: text``)."""
    out = []
    for n, line in enumerate(path.read_text(errors="replace").split("\n"), 1):
        for m in _DESIGN.finditer(line):
            i = m.start()
            if m.group(0) == "design.md" and (line[max(0, i - 5) : i] == "docs/" or (in_docs and i > 0 and line[i - 1] in "(`/")):
                continue
            out.append(f"{path.relative_to(REPO)}:{n}: {line.strip()}")
    return out


def test_docs_point_to_no_design_document_outside_the_repository() -> None:
    found = [hit for page in PAGES for hit in outside_design_references(page, in_docs=page.parent == DOCS)]
    assert not found, "design decisions are in docs/design.md:\n" + "\n".join(found)


def _code_files() -> list[Path]:
    out = []
    for folder in ("src", "tests", "scripts", "configs"):
        for p in sorted((REPO / folder).rglob("*")):
            if p.is_file() and p.suffix in {".py", ".md", ".yaml", ".yml", ".toml", ".txt", ".json", ".cfg"}:
                if not any(part.endswith(".egg-info") or part == "__pycache__" for part in p.parts):
                    out.append(p)
    return out + [REPO / "pyproject.toml"]


def test_code_points_to_no_design_document_outside_the_repository() -> None:
    this = Path(__file__).resolve()  # states the rule, so it names the file
    found = [hit for p in _code_files() if p.resolve() != this for hit in outside_design_references(p, in_docs=False)]
    assert not found, "design decisions are in docs/design.md; write that path:\n" + "\n".join(found)
