"""The README quotes results from the files it names, stays short, and the CLI reference is the parser's."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
# [shown](<file.json#a/b/c>) or [shown](file.json#a/b/c): a number read from a key path of a JSON result file.
QUOTE = re.compile(r"\[([^\]]+)\]\(<?([^)#>]+\.json)#([^)>]+)>?\)")


def quotes():
    return QUOTE.findall(README)


def value_at(record, pointer: str):
    for key in pointer.split("/"):
        record = record[int(key)] if isinstance(record, list) else record[key]
    return record


def test_the_readme_stays_short_and_quotes_results():
    assert len(README.splitlines()) <= 300
    assert len(quotes()) >= 8


@pytest.mark.parametrize("shown, path, pointer", quotes(), ids=lambda v: v if isinstance(v, str) else "")
def test_every_quoted_number_is_the_one_in_its_result_file(shown, path, pointer):
    record = json.loads((ROOT / path).read_text())
    value = value_at(record, pointer)
    decimals = len(shown.split(".")[1]) if "." in shown else 0
    assert f"{value:.{decimals}f}" == shown, f"{path}#{pointer} is {value}"


def test_the_results_table_quotes_every_number_it_shows():
    section = README.split("## Results", 1)[1].split("\n## ", 1)[0]
    for line in section.splitlines():
        if line.startswith("| ") and not line.startswith(("| what", "|---")):
            result = line.split(" | ")[1]
            assert not re.search(r"\d", QUOTE.sub("", result)), f"a number without its file: {result}"


def test_the_cli_reference_is_what_the_parser_says():
    done = subprocess.run([sys.executable, str(ROOT / "docs" / "make_cli_reference.py"), "--check"], cwd=ROOT)
    assert done.returncode == 0, "docs/cli.md is stale: run make docs"


def test_every_experiment_readme_names_its_command_result_and_time():
    for readme in sorted((ROOT / "experiments").glob("*/README.md")):
        text = readme.read_text()
        name = readme.parent.name
        assert f"python -m experiments.{name}" in text or "make " in text, f"{name}: no command"
        assert "**Result:**" in text and "**Time:**" in text, f"{name}: no result or time"
