"""The README and docs/ say only true things: commands parse, links and images exist, the CLI page is current."""

from __future__ import annotations

import argparse
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from apollo_blender_core.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").glob("**/*.md"))
PAGES = [ROOT / "README.md", *DOCS]
FENCE = re.compile(r"```[a-z]*\n(.*?)```", re.DOTALL)
INLINE = re.compile(r"`([^`\n]+)`")
LINK = re.compile(r"(!?)\[[^\]]*\]\(([^)\s]+)\)")
IMG_TAG = re.compile(r"<img\s[^>]*src=\"([^\"]+)\"")
SYNOPSIS_GROUP = re.compile(r"\[([^\[\]]*)\]")


def _commands(text: str) -> list[tuple[str, bool]]:
    """(command, complete) for every ``apollo-blender ...`` in fenced blocks (complete command lines, continuations
    joined) and in inline code (which may name a command without its arguments)."""
    commands = []
    for block in FENCE.findall(text):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split("  #")[0].strip().removeprefix("$ ")
            if line.startswith("apollo-blender "):
                commands.append((line, True))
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
        p.error = fail  # type: ignore[method-assign]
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
    assert _parses(build_parser(), "apollo-blender demo [--duration S | --out DIR] [--no-render] ...") is not None
    assert _parses(build_parser(), "apollo-blender demo [--duration 3 | --out DIR] [--no-render] ...") is None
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
