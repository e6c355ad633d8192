"""The README is what a newcomer runs: its two set-up commands are what CI runs, and its Python
example works as written."""

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text()


def readme_commands() -> list[str]:
    return re.findall(r"<!-- ci:command -->\n```bash\n(.*)\n```", README)


def test_exactly_two_setup_commands_install_run_and_test():
    assert readme_commands() == ['pip install . && qlearn train', 'pip install ".[test]" && python -m pytest -q']


def test_ci_runs_the_readme_commands_verbatim():
    out = subprocess.run(["bash", str(ROOT / ".ci" / "run"), "--print-commands"], capture_output=True, text=True,
                         check=True)
    assert out.stdout.splitlines() == readme_commands()
    script = (ROOT / ".ci" / "run").read_text()
    assert script.startswith("#!/usr/bin/env bash") and "set -euo pipefail" in script


def test_the_python_example_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    block = re.search(r"## In Python\n\n```python\n(.*?)```", README, re.S).group(1)
    assert len(block.strip().splitlines()) <= 10
    exec(compile(block, "README.md", "exec"), {})
    out = capsys.readouterr().out
    grid = out.splitlines()[:4]  # the learned policy drawn on the 4x4 grid (arrows depend on the seed)
    assert grid[0].startswith("[") and grid[0].endswith("G") and "(" in grid[1]
    assert "optimal: 0.81" in out
    assert (tmp_path / "runs" / "intro" / "checkpoint.json").is_file()


def test_the_picture_and_the_links_exist():
    for target in re.findall(r"\]\(([^)#]+)\)", README):
        if not target.startswith("http"):
            path = ROOT / target
            assert path.is_file() or (path.is_dir() and any(path.iterdir())), target


def test_the_example_script_runs(tmp_path, monkeypatch, capsys):
    import runpy

    monkeypatch.chdir(tmp_path)
    runpy.run_path(str(ROOT / "examples" / "gridworld.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert "Learned greedy policy (seed 0):" in out and "of 16 seeds (V* = 0.81)" in out


def _table_names(header: str) -> list[list[str]]:
    """The backticked names in the first column of each row of the README table under ``header``."""
    rows = re.search(rf"\| {header} \|.*?\n\|---.*?\n((?:\|.*\n)+)", README).group(1).splitlines()
    return [re.findall(r"`([^`]+)`", row.split("|")[1]) for row in rows]


def test_the_readme_tables_are_the_registries():
    """Every registered algorithm has a row with its family, and no row names an unknown one;
    every registered environment is named in the environment table."""
    from qlearn.agents.registry import list_algos
    from qlearn.envs.registry import list_envs

    rows = re.search(r"\| algorithm \| kind \|.*?\n\|---.*?\n((?:\|.*\n)+)", README).group(1).splitlines()
    table = {re.search(r"`([^`]+)`", r.split("|")[1]).group(1): r.split("|")[2].strip() for r in rows}
    assert table == {e.name: e.family.name for e in list_algos()}
    named = {name for row in _table_names("environment") for name in row}
    registered = {e.name for e in list_envs()}
    assert registered - named == set(), "registered but not in the README"
    assert {n for n in named if ":" not in n} - registered == set(), "in the README but not registered"


def test_every_docs_link_stays_in_the_repository():
    """Relative links and images in README.md and docs/ name files of this repository (no path
    that climbs out of it); web links are allowed."""
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text()):
            if target.startswith(("http://", "https://", "#")):
                continue
            path = (page.parent / target.split("#")[0]).resolve()
            assert path.is_relative_to(ROOT), (page.name, target)
            assert path.exists(), (page.name, target)
