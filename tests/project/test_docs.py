"""Docs that must stay true: the README's commands are the ones CI runs."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def readme_commands():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"```bash\n(.*?)```", text, re.S).group(1)
    return [line for line in block.splitlines() if line and not line.startswith("#")]


def test_readme_opens_with_two_commands():
    install_and_train, install_and_test = readme_commands()
    assert install_and_train.endswith("semx train")
    steps = [s.strip() for s in install_and_train.split("&&")]
    # the CPU build of torch goes in before anything that could pull a CUDA build
    assert steps.index("pip install torch==2.13.0") < steps.index("pip install -e .")
    assert "pytest" in install_and_test and ".[test]" in install_and_test


def test_ci_runs_exactly_the_readme_test_command():
    _, test_command = readme_commands()
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert test_command in ci


def test_every_docs_page_the_readme_names_exists():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    for page in set(re.findall(r"`(docs/[a-z_]+\.md)`", text)):
        assert (ROOT / page).exists(), page


def test_docs_index_names_every_page_once_and_only_pages_that_exist():
    index = (ROOT / "docs" / "README.md").read_text(encoding="utf-8")
    linked = re.findall(r"\]\(([a-z_]+\.md)\)", index)
    pages = sorted(p.name for p in (ROOT / "docs").glob("*.md") if p.name != "README.md")
    assert sorted(linked) == pages, "docs/README.md must link every page under docs/ exactly once"
    for target in re.findall(r"\]\((\.\./[A-Za-z_]+\.md)\)", index):
        assert (ROOT / "docs" / target).resolve().exists(), target


def _spec_field_paths():
    from semx.spec import RunSpec
    from semx.specdoc import _models

    seen = []
    _models(RunSpec, "", seen)
    return {f"{prefix}.{name}" if prefix else name for prefix, model in seen for name in model.model_fields}


def test_defaults_page_leaves_the_spec_fields_to_the_generated_reference():
    """A spec field's default and reason come from its metadata (docs/spec.md); docs/defaults.md
    has no row of its own for one, so the two cannot drift. Its bounds are another matter."""
    text = (ROOT / "docs" / "defaults.md").read_text(encoding="utf-8")
    assert "[`spec.md`](spec.md)" in text.split("\n## ")[0]
    fields = {p.replace("[]", "[*]") for p in _spec_field_paths()} | _spec_field_paths()
    rows = []
    for section in text.split("\n## ")[1:]:
        if section.startswith("Validation bounds"):
            continue
        for line in section.splitlines():
            cell = line[2:].split(" | ")[0] if line.startswith("| `") else ""
            if cell.strip("`") in fields:
                rows.append(cell)
    assert rows == []


def test_every_page_a_field_source_cites_exists():
    from semx.spec import RunSpec, field_source
    from semx.specdoc import _models

    seen = []
    _models(RunSpec, "", seen)
    cited = set()
    for _, model in seen:
        for field in model.model_fields.values():
            src = field_source(field)
            if src is not None:
                cited |= set(re.findall(r"docs/[a-z_]+\.md", src.why))
    assert cited and all((ROOT / page).exists() for page in cited), sorted(cited)
