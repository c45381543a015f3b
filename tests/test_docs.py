"""Every ``pppkit-…`` command line shown to users composes with Hydra, and the docs' links resolve.

Command lines are collected from README.md, docs/*.md, the comments of the yaml files under
pppkit/conf and the docstrings and comments of pppkit/**/*.py; each one's overrides are composed
against its primary config (``pppkit-train`` → train.yaml, ``pppkit-eval`` → eval.yaml,
``pppkit-render`` → render.yaml, ``pppkit-demo`` / ``python -m pppkit.apps.demo`` → train.yaml
with ``experiment=demo`` first, as the demo composes it). Compose only: nothing runs.
"""

from __future__ import annotations

import io
import re
import shlex
import tokenize
import tomllib
from pathlib import Path

import pytest
from hydra import compose, initialize_config_module
from hydra.core.override_parser.overrides_parser import OverridesParser

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

# command -> (primary config, overrides composed before the user's)
PRIMARY = {
    "pppkit-train": ("train", []),
    "pppkit-eval": ("eval", []),
    "pppkit-render": ("render", []),
    "pppkit-annotate": ("annotate", []),
    "pppkit-export": ("export", []),
    "pppkit-demo": ("train", ["experiment=demo"]),
    "pppkit-study": ("study", []),
    "python -m pppkit.apps.demo": ("train", ["experiment=demo"]),
}
HYDRA_FLAGS = {"-m", "--multirun"}
FLAGS_WITH_VALUE = {"--cfg", "-c", "--package", "-p", "--out", "--steps", "--threads"}  # Hydra's, then the demo's
OVERRIDE = re.compile(r"^(~[A-Za-z_][\w./@-]*(=.*)?|\+{0,2}[A-Za-z_][\w./@-]*=.*)$")
# placeholders of the docs that name a user's own folder: what they stand for in this test
USER_CONF = "file:///abs/path/to/my_conf"
# the example's config folder as the docs write it (run from the repository root)
EXAMPLE_CONF = ("file://$PWD/examples/own_model/conf", (ROOT / "examples" / "own_model" / "conf").as_uri())


def _scripts() -> list[str]:
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    return sorted(s for s in scripts if s.startswith("pppkit-"))


def _texts() -> list[tuple[str, int, str]]:
    """(file, line number, text) of every line a user reads a command from."""
    out = []
    for path in DOCS:
        out += [(path.relative_to(ROOT).as_posix(), i, line) for i, line in enumerate(path.read_text().splitlines(), 1)]
    for path in sorted((ROOT / "pppkit" / "conf").rglob("*.yaml")):
        for i, line in enumerate(path.read_text().splitlines(), 1):
            if "#" in line:
                out.append((path.relative_to(ROOT).as_posix(), i, line[line.index("#") + 1 :]))
    for path in sorted((ROOT / "pppkit").rglob("*.py")):
        for tok in tokenize.generate_tokens(io.StringIO(path.read_text()).readline):
            if tok.type in (tokenize.STRING, tokenize.COMMENT):
                for k, line in enumerate(tok.string.splitlines()):
                    out.append((path.relative_to(ROOT).as_posix(), tok.start[0] + k, line))
    return out


def _command_lines() -> list[tuple[str, str, list[str]]]:
    """(where, command, overrides) of every command line in the texts."""
    names = sorted(set(_scripts()) | set(PRIMARY), key=len, reverse=True)
    pattern = re.compile(r"(?<![\w-])(" + "|".join(re.escape(n) for n in names) + r")(?![\w-])")
    found = []
    for where, line_no, text in _texts():
        for match in pattern.finditer(text):
            rest = text[match.end() :].split("`")[0]  # inline code ends at its backtick
            try:
                tokens = shlex.split(rest, comments=True)
            except ValueError:  # prose with an apostrophe
                tokens = rest.split()
            overrides, skip = [], False
            for tok in tokens:
                if skip:
                    skip = False
                elif tok in HYDRA_FLAGS:
                    continue
                elif tok in FLAGS_WITH_VALUE:
                    skip = True
                elif OVERRIDE.match(tok):
                    overrides.append(tok)
                else:
                    break  # the sentence goes on: the command line ended
            found.append((f"{where}:{line_no}", match.group(1), overrides))
    return found


def _jobs(overrides: list[str]) -> list[tuple[str, ...]]:
    """Jobs that try every config-group choice of a multirun's sweeps (``model=a,b``) at least once:
    one sweep at a time over its values, the others at their first. A sweep of a plain key
    (``data.objects=[x],[y]``) is composed at its first value only (every value was parsed; each
    compose costs ~0.5 s)."""
    choices = []
    for o in OverridesParser.create().parse_overrides(overrides):
        is_group = (ROOT / "pppkit" / "conf" / o.key_or_group).is_dir()
        if o.is_sweep_override() and not is_group:
            choices.append([f"{o.get_key_element()}={next(iter(o.sweep_string_iterator()))}"])
        elif o.is_sweep_override():
            choices.append([f"{o.get_key_element()}={v}" for v in o.sweep_string_iterator()])
        else:
            choices.append([o.input_line])
    jobs = {tuple(c[0] for c in choices)}
    for i, c in enumerate(choices):
        for value in c[1:]:
            jobs.add(tuple(value if j == i else cj[0] for j, cj in enumerate(choices)))
    return sorted(jobs)


def _placeholders(override: str) -> str:
    """A placeholder of the docs filled in as a user would: ``<run>`` -> ``run``."""
    return re.sub(r"<([\w-]+)>", r"\1", override)


COMMANDS = _command_lines()
# each distinct composition once, with every place that shows it
JOBS: dict[tuple[str, tuple[str, ...]], list[str]] = {}
for _where, _command, _overrides in COMMANDS:
    _config, _first = PRIMARY.get(_command, (None, []))
    if _config is None:
        continue  # test_every_console_script_has_a_primary_config names it
    for _job in _jobs([_placeholders(o) for o in _overrides]):
        JOBS.setdefault((_config, (*_first, *_job)), []).append(f"{_where}: {_command} {' '.join(_overrides)}")


def test_commands_are_found_everywhere():
    places = {where.split(":")[0] for where, _, _ in COMMANDS}
    assert {"README.md", "docs/experiments.md", "pppkit/conf/render.yaml", "pppkit/apps/cli.py"} <= places
    assert {cmd for _, cmd, _ in COMMANDS} >= {
        "pppkit-train",
        "pppkit-eval",
        "pppkit-render",
        "python -m pppkit.apps.demo",
    }
    assert len(COMMANDS) > 40


def test_every_console_script_has_a_primary_config():
    unknown = [s for s in _scripts() if s not in PRIMARY]
    assert not unknown, f"console scripts without a primary config in tests/test_docs.py PRIMARY: {unknown}"


@pytest.fixture(scope="module")
def user_conf(tmp_path_factory):
    """The user config folder docs/experiments.md builds (my_conf/model/wide.yaml)."""
    root = tmp_path_factory.mktemp("my_conf")
    (root / "model").mkdir()
    (root / "model" / "wide.yaml").write_text("defaults:\n  - pppnet\n  - _self_\ndecoder_width: 384\n")
    return root


@pytest.mark.parametrize(
    ("config", "overrides"), list(JOBS), ids=[f"{c}:{v[0].split(' ')[0]}" for (c, _), v in JOBS.items()]
)
def test_command_line_composes(config, overrides, user_conf):
    job = [o.replace(USER_CONF, user_conf.as_uri()).replace(*EXAMPLE_CONF) for o in overrides]
    with initialize_config_module("pppkit.conf", version_base="1.3"):
        try:
            compose(config, job)
        except Exception as err:  # noqa: BLE001 - the message names every place to fix
            pytest.fail(
                f"does not compose against {config}.yaml: {err}\nshown at:\n  " + "\n  ".join(JOBS[(config, overrides)])
            )


# ---- links -----------------------------------------------------------------------------------

LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
MD_MENTION = re.compile(r"(?<![\w/.-])((?:[\w.-]+/)*[\w.-]+\.md)(?:#([\w-]+))?\b")


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to '-'."""
    text = re.sub(r"[`*_]", "", heading.strip().lower())
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = re.sub(r"```.*?```", "", path.read_text(), flags=re.S)
    return {_slug(m) for m in re.findall(r"^#{1,6}\s+(.*)$", text, flags=re.M)}


def _written_names() -> set[str]:
    """Markdown files pppkit writes (report.md, demo.md): named in string literals of its source."""
    names = set()
    for path in (ROOT / "pppkit").rglob("*.py"):
        names |= set(re.findall(r"[\"']([\w.-]+\.md)[\"']", path.read_text()))
    return names


def _broken_links(path: Path) -> list[str]:
    text = path.read_text()
    bad = []
    for target in LINK.findall(text):
        if re.match(r"^[a-z]+:", target):
            continue  # http(s), mailto: not checked here
        file, _, anchor = target.partition("#")
        dest = (path.parent / file).resolve() if file else path
        if not dest.exists():
            bad.append(f"{target} (no {dest.relative_to(ROOT) if dest.is_relative_to(ROOT) else dest})")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            bad.append(f"{target} (no heading #{anchor} in {dest.name})")
    written = _written_names()
    prose = LINK.sub("", text)
    for name, anchor in MD_MENTION.findall(prose):
        if (
            "/" not in name
            and name in written
            or "/" in name
            and not name.startswith(("docs/", "../"))
            and Path(name).name in written
        ):
            continue  # an output file pppkit writes (report.md, train/eval/report.md)
        candidates = [(path.parent / name).resolve(), (ROOT / name).resolve()]
        dest = next((c for c in candidates if c.is_file()), None)
        if dest is None:
            bad.append(f"{name} (mentioned, no such file in the repository)")
        elif anchor and anchor not in _anchors(dest):
            bad.append(f"{name}#{anchor} (no such heading)")
    return bad


def test_slug_follows_github():
    assert _slug("1. From the raw frame to a quadruplet") == "1-from-the-raw-frame-to-a-quadruplet"
    assert _slug("Allocentric ↔ egocentric") == "allocentric--egocentric"
    assert _slug("`pppkit-eval` and BOP") == "pppkit-eval-and-bop"


@pytest.mark.parametrize("path", DOCS, ids=[p.relative_to(ROOT).as_posix() for p in DOCS])
def test_relative_links_resolve(path):
    assert not _broken_links(path), f"{path.relative_to(ROOT)}: broken links {_broken_links(path)}"
