"""The README and docs/ say only true things: every python block runs, every shell block's commands parse, every
option named exists, links and images exist, the generated pages are current.

Python blocks run against real inputs (tests/support/doc_blocks.py): the pure ones together in one subprocess of
this interpreter, those needing bpy together in another. A block that cannot run here carries a
``<!-- not run: REASON -->`` marker right before its fence; the census test lists what ran and what did not.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import SHARED_DATA, shared_data
from support.doc_blocks import Block, block_job, fenced_blocks, write_inputs

from apollo_blender_core.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").glob("**/*.md"))
PAGES = [ROOT / "README.md", *DOCS]
BLOCKS = [block for page in PAGES for block in fenced_blocks(page)]
SHELL = ("bash", "sh", "shell", "console")
# pages written by a generator from sources that other tests check: their blocks are those sources
GENERATED = {
    "docs/cookbook.md": "generated from examples/ (test_cookbook_matches_the_examples); "
                        "tests/blender/test_examples.py runs every example",
    "docs/cli.md": "the parser's own --help output (test_cli_reference_matches_help)",
}
GENERATED_BLOCKS = [b for b in BLOCKS if str(b.page.relative_to(ROOT)) in GENERATED]
PYTHON_BLOCKS = [b for b in BLOCKS if b.language == "python" and b not in GENERATED_BLOCKS]
SHELL_BLOCKS = [b for b in BLOCKS if b.language in SHELL and b not in GENERATED_BLOCKS]
RUNNER_TIMEOUT_S = 400
# options that belong to other tools the docs show: ROS 2's command line
OTHER_TOOLS_OPTIONS = {"--ros-args", "--params-file"}
FENCE = re.compile(r"```[a-z]*\n(.*?)```", re.DOTALL)
INLINE = re.compile(r"`([^`\n]+)`")
LINK = re.compile(r"(!?)\[[^\]]*\]\(([^)\s]+)\)")
IMG_TAG = re.compile(r"<img\s[^>]*src=\"([^\"]+)\"")
SYNOPSIS_GROUP = re.compile(r"\[([^\[\]]*)\]")


def _command_lines(code: str) -> list[str]:
    """The command lines of a shell snippet: continuations joined, comments and a ``$ `` prompt removed."""
    lines = [line.split("  #")[0].strip().removeprefix("$ ") for line in code.replace("\\\n", " ").splitlines()]
    return [line for line in lines if line and not line.startswith("#")]


def _commands(text: str) -> list[tuple[str, bool]]:
    """(command, complete) for every ``apollo-blender ...`` in fenced blocks (complete command lines, continuations
    joined) and in inline code (which may name a command without its arguments)."""
    commands = [(line, True) for block in FENCE.findall(text) for line in _command_lines(block)
                if line.startswith("apollo-blender ")]
    for span in INLINE.findall(text):
        if span.startswith("apollo-blender "):
            commands.append((span, False))
    return commands


def _names_a_command(parser: argparse.ArgumentParser, command: str) -> str | None:
    """None when the words after ``apollo-blender`` up to the first option name existing (sub)commands."""
    for word in shlex.split(command)[1:]:
        choices = next((a.choices for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)
        if choices is None or word.startswith("-"):
            return None
        if word not in choices:
            return f"no command {word!r} (choose from {sorted(choices)})"
        parser = choices[word]
    return None


def _parses(parser: argparse.ArgumentParser, command: str) -> str | None:
    """None when ``command`` parses with the real parser, else argparse's complaint."""
    # a usage synopsis: "[--opt X]" is checked as "--opt X", "[A | B]" as A, "X ..." as X
    while (unwrapped := SYNOPSIS_GROUP.sub(lambda m: m.group(1).split(" | ")[0], command)) != command:
        command = unwrapped
    argv = [arg for arg in shlex.split(command)[1:] if arg != "..."]
    if any(arg in ("-h", "--help", "--version") for arg in argv):
        argv = [arg for arg in argv if arg not in ("-h", "--help", "--version")]
    if argv and argv[-1] in ("|", "&&"):
        argv = argv[:-1]

    class ParseError(Exception):
        pass

    def fail(message: str) -> None:
        raise ParseError(message)

    def patch(p: argparse.ArgumentParser) -> None:
        p.error = fail  # type: ignore[method-assign,assignment]
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for child in action.choices.values():
                    patch(child)

    patch(parser)
    try:
        parser.parse_args(argv)
    except ParseError as exc:
        return str(exc)
    return None


def test_pages_exist() -> None:
    for name in ("index.md", "api.md", "cli.md", "cookbook.md", "troubleshooting.md"):
        assert (ROOT / "docs" / name).is_file(), name
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "make demo" in readme and "make test" in readme


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_apollo_blender_command_in_the_docs_parses(page: Path) -> None:
    text = page.read_text(encoding="utf-8")
    if page.name == "cli.md":
        return  # generated from the parser itself
    problems = []
    for command, complete in _commands(text):
        check = _parses if complete else _names_a_command
        complaint = check(build_parser(), command)
        if complaint is not None:
            problems.append(f"{command!r}: {complaint}")
    assert not problems, f"{page.name} shows commands the CLI does not accept:\n" + "\n".join(problems)


def test_the_readme_shows_commands_that_are_checked() -> None:
    # guards the extractor: a README with no recognised command would make the test above vacuous
    commands = [c for c, complete in _commands((ROOT / "README.md").read_text(encoding="utf-8")) if complete]
    assert len(commands) >= 3
    assert any(c.startswith("apollo-blender replay ") for c in commands)


def test_a_wrong_command_is_caught() -> None:
    assert _parses(build_parser(), "apollo-blender demo --no-such-flag") is not None
    assert _parses(build_parser(), "apollo-blender no-such-command") is not None
    assert _parses(build_parser(), "apollo-blender demo --duration 3 --no-render") is None
    assert _parses(build_parser(), "apollo-blender demo [--duration S | -o DIR] [--no-render] ...") is not None
    assert _parses(build_parser(), "apollo-blender demo [--duration 3 | -o DIR] [--no-render] ...") is None
    assert _parses(build_parser(), "apollo-blender demo [--no-such-flag]") is not None
    assert _names_a_command(build_parser(), "apollo-blender demo") is None
    assert _names_a_command(build_parser(), "apollo-blender demo2") is not None
    found = _commands("```bash\napollo-blender demo \\\n  --no-render  # note\n```\n`apollo-blender x`")
    assert [(shlex.split(c), complete) for c, complete in found] == [
        (["apollo-blender", "demo", "--no-render"], True), (["apollo-blender", "x"], False)]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_links_and_images_point_at_files_that_exist(page: Path) -> None:
    text = page.read_text(encoding="utf-8")
    targets = [(bang == "!", target) for bang, target in LINK.findall(text)]
    targets += [(True, src) for src in IMG_TAG.findall(text)]
    missing = []
    for is_image, target in targets:
        if re.match(r"[a-z]+://|mailto:|#", target):
            assert not is_image or target.startswith("https://"), f"{page.name}: remote image {target}"
            continue
        path = (page.parent / target.split("#")[0]).resolve()
        if not path.exists():
            missing.append(target)
    assert not missing, f"{page.name} links to missing files: {missing}"


def test_readme_shows_gallery_pictures_that_exist() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    images = [t for bang, t in LINK.findall(readme) if bang] + IMG_TAG.findall(readme)
    gallery = [image for image in images if image.startswith("docs/gallery/")]
    if not gallery:
        pytest.skip("the README shows no gallery pictures yet (docs/gallery/ is rendered by `make gallery`)")
    for image in gallery:
        path = ROOT / image
        assert path.is_file(), image
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f"{image} is not a PNG"
        assert path.stat().st_size < 1_000_000, f"{image} is over 1 MB: commit small PNGs"


def test_api_index_links_every_api_page() -> None:
    index = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    pages = sorted((ROOT / "docs" / "api").glob("*.md"))
    unlinked = [p.name for p in pages if f"api/{p.name}" not in index]
    assert not unlinked, f"docs/api.md does not link {unlinked}"


def test_cli_reference_matches_help() -> None:
    doc = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    generated_with = re.search(r"\(Python (\d+\.\d+)\)", doc)
    assert generated_with is not None, "docs/cli.md lacks its generator header"
    if generated_with.group(1) != f"{sys.version_info.major}.{sys.version_info.minor}":
        pytest.skip(f"docs/cli.md was generated with Python {generated_with.group(1)}; argparse layouts differ")
    result = subprocess.run([sys.executable, str(ROOT / "tools" / "gen_cli_docs.py"), "--check"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr


def test_cookbook_matches_the_examples() -> None:
    result = subprocess.run([sys.executable, str(ROOT / "tools" / "gen_cookbook.py"), "--check"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr


def _block_id(block: Block) -> str:
    return block.name(ROOT)


@pytest.fixture(scope="session")
def block_results(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str | None]:
    """Run every python block that can run here: the pure ones in one subprocess and the bpy ones in another, both
    at once. Returns each block's error text (None: it ran). Skips every block when the shared data is absent."""
    shared_data("urdf", "ur5")
    shared_data("urdd", "apollo-resources", "robots", "ur5")
    base = tmp_path_factory.mktemp("doc_blocks")
    inputs = write_inputs(base / "inputs", SHARED_DATA)
    env = dict(os.environ, APOLLO_ROBOTS_DIR=str(inputs.robots),
               PYTHONPATH=os.pathsep.join([str(ROOT / "tests"), os.environ.get("PYTHONPATH", "")]))
    runnable = [b for b in PYTHON_BLOCKS if b.not_run is None and not b.absent_modules()]
    groups = {"pure": [b for b in runnable if not b.needs_bpy], "bpy": [b for b in runnable if b.needs_bpy]}
    running = {}
    for group, blocks in groups.items():
        jobs = base / f"{group}_jobs.json"
        jobs.write_text(json.dumps([block_job(b, ROOT, inputs, base / group) for b in blocks]), encoding="utf-8")
        command = [sys.executable, str(ROOT / "tests" / "support" / "doc_blocks.py"), str(jobs),
                   str(base / f"{group}_results.json")]
        running[group] = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                          text=True)
    results: dict[str, str | None] = {}
    for group, process in running.items():
        try:
            _, stderr = process.communicate(timeout=RUNNER_TIMEOUT_S)
            complaint = f"the {group} block runner exited with {process.returncode}:\n{stderr[-3000:]}"
        except subprocess.TimeoutExpired:
            process.kill()
            process.communicate()
            complaint = f"the {group} block runner was stopped after {RUNNER_TIMEOUT_S} s, during this block"
        out = base / f"{group}_results.json"
        finished = json.loads(out.read_text(encoding="utf-8")) if out.is_file() else {}
        results.update({b.name(ROOT): finished.get(b.name(ROOT), complaint) for b in groups[group]})
    return results


@pytest.mark.parametrize("block", PYTHON_BLOCKS, ids=_block_id)
def test_python_block_runs(block: Block, block_results: dict[str, str | None]) -> None:
    if block.not_run is not None:
        pytest.skip(f"marked not run: {block.not_run}")
    if absent := block.absent_modules():
        pytest.skip(f"needs {', '.join(absent)}, which this environment does not have")
    error = block_results[block.name(ROOT)]
    assert error is None, f"{block.name(ROOT)} fails:\n{error}"


@pytest.mark.parametrize("block", SHELL_BLOCKS, ids=_block_id)
def test_shell_block_holds_only_commands_that_are_checked(block: Block) -> None:
    """An unmarked shell block may only hold apollo-blender command lines, which the test above parses."""
    if block.not_run is not None:
        pytest.skip(f"marked not run: {block.not_run}")
    commands = _command_lines(block.code)
    others = [c for c in commands if not c.startswith("apollo-blender ")]
    assert not others, (f"{block.name(ROOT)} runs commands this test cannot check: {others}; show only "
                        "apollo-blender command lines or put <!-- not run: REASON --> right before the fence")
    assert commands, f"{block.name(ROOT)} holds no command"


def test_the_extractor_reads_markers_and_the_runner_reports_failures(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    page.write_text("intro\n\n<!-- not run: needs a robot -->\n```bash\nros2 run x y\n```\n\n```python\n"
                    "import json\nassert json.loads('2') == 3, 'wrong sum'\n```\n```python\nx = 1\n```\n")
    marked, failing, passing = fenced_blocks(page)
    assert (marked.language, marked.not_run, marked.code) == ("bash", "needs a robot", "ros2 run x y\n")
    assert (failing.line, failing.marker, passing.line) == (8, None, 12)
    jobs = [{"name": name, "code": block.code, "cwd": str(tmp_path), "bpy": False}
            for name, block in (("failing", failing), ("passing", passing))]
    (tmp_path / "jobs.json").write_text(json.dumps(jobs))
    subprocess.run([sys.executable, str(ROOT / "tests" / "support" / "doc_blocks.py"), str(tmp_path / "jobs.json"),
                    str(tmp_path / "results.json")], check=True, capture_output=True, timeout=60)
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["passing"] is None and "AssertionError: wrong sum" in results["failing"]


def test_markers_name_known_givens_and_sit_on_code() -> None:
    from support.doc_blocks import GIVEN

    for block in BLOCKS:
        unknown = [name for name in block.given if name not in GIVEN]
        assert not unknown, f"{block.name(ROOT)}: no given named {unknown} (tests/support/doc_blocks.py GIVEN)"
    for page in PAGES:
        markers = len(re.findall(r"<!--\s*(?:not run|given):", page.read_text(encoding="utf-8")))
        used = sum(1 for block in BLOCKS if block.page == page and block.marker is not None)
        assert markers == used, f"{page.name}: a marker that is not right before a fence"


def _option_names(parser: argparse.ArgumentParser) -> set[str]:
    names: set[str] = set()
    for action in parser._actions:
        names.update(action.option_strings)
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                names |= _option_names(child)
    return names


def _script_option_names() -> set[str]:
    """Options that the project's own scripts (bench/, examples/, tools/, the ROS side) define."""
    defined = re.compile(r"add_argument\(\s*\"(--[a-z0-9-]+)\"")
    folders = ("bench", "examples", "tools", "apollo_blender_ros")
    return {name for folder in folders for path in (ROOT / folder).glob("**/*.py")
            for name in defined.findall(path.read_text(encoding="utf-8"))}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_option_named_in_the_text_exists(page: Path) -> None:
    if str(page.relative_to(ROOT)) in GENERATED:
        return
    known = _option_names(build_parser()) | _script_option_names() | OTHER_TOOLS_OPTIONS
    prose = re.sub(r"```.*?```", "", page.read_text(encoding="utf-8"), flags=re.DOTALL)
    named = {span.split()[0].split("=")[0] for span in INLINE.findall(prose) if re.match(r"--[a-z]", span)}
    unknown = sorted(named - known)
    assert not unknown, f"{page.name} names options that nothing defines: {unknown}"


def test_addon_zip_name_in_the_docs_is_the_one_the_build_writes() -> None:
    from apollo_blender_core.cli.addon_build import extension_zip_name

    written = extension_zip_name("0.1.0", "linux-x64")
    pattern = re.compile(r"apollo_blender[-_][\w.<>-]*\.zip")
    for page in PAGES:
        for name in pattern.findall(page.read_text(encoding="utf-8")):
            if "<" in name:
                assert name == "apollo_blender-<version>-<platform>.zip", f"{page.name}: {name}"
            else:
                assert name == written, f"{page.name} names the add-on zip {name}; the build writes {written}"


def test_block_census(capsys: pytest.CaptureFixture[str]) -> None:
    """Lists how many blocks run, how many are skipped and why; fails if the extractor finds nothing to run."""
    skipped: dict[str, int] = {}
    run = {"python": 0, "shell": 0}
    for block in PYTHON_BLOCKS + SHELL_BLOCKS:
        absent = block.absent_modules() if block.language == "python" else []
        reason = block.not_run or (f"needs {', '.join(absent)} (not installed here)" if absent else None)
        if reason is None:
            run["python" if block.language == "python" else "shell"] += 1
        else:
            skipped[reason] = skipped.get(reason, 0) + 1
    generated = sum(1 for b in GENERATED_BLOCKS if b.language in ("python", *SHELL))
    lines = [f"docs code blocks: {run['python']} python blocks run, {run['shell']} shell blocks checked, "
             f"{sum(skipped.values())} skipped, {generated} in generated pages (checked against their sources)"]
    lines += [f"  skipped {count}: {reason}" for reason, count in sorted(skipped.items())]
    with capsys.disabled():
        print("\n" + "\n".join(lines))
    assert run["python"] >= 5 and run["shell"] >= 5
