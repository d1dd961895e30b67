"""The shape of the package: small files, no import circle, registries that match ``conf/``."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

import vds_torchrl
from vds_torchrl.algorithms import ALGORITHMS
from vds_torchrl.config import config_dir
from vds_torchrl.curriculum import CURRICULA
from vds_torchrl.envs.registry import ENVS

SRC = Path(vds_torchrl.__file__).parent
MODULES = sorted(
    ".".join(("vds_torchrl", *p.relative_to(SRC).with_suffix("").parts)).removesuffix(".__init__")
    for p in SRC.rglob("*.py")
)


@pytest.mark.parametrize("path", sorted(SRC.rglob("*.py")), ids=lambda p: str(p.relative_to(SRC)))
def test_no_source_file_over_400_lines(path: Path) -> None:
    assert len(path.read_text().splitlines()) <= 400


def _top_level_imports(path: Path) -> set[str]:
    """Package modules imported at module level (function-level imports are deliberate deferrals)."""
    names = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("vds_torchrl"):
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names if a.name.startswith("vds_torchrl"))
    return names


def test_no_import_circle() -> None:
    """The module-level import graph of the package is acyclic (``trainers`` never reaches ``viz``)."""
    graph = {}
    for path in SRC.rglob("*.py"):
        name = ".".join(("vds_torchrl", *path.relative_to(SRC).with_suffix("").parts)).removesuffix(".__init__")
        graph[name] = {m for m in _top_level_imports(path) if m in MODULES and m != name}
    state: dict[str, int] = {}

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for nxt in graph.get(node, ()):
            if state.get(nxt) == 1:
                raise AssertionError("import circle: " + " -> ".join([*stack, node, nxt]))
            if nxt not in state:
                visit(nxt, [*stack, node])
        state[node] = 2

    for node in graph:
        if node not in state:
            visit(node, [])
    reachable, todo = set(), ["vds_torchrl.trainers"]
    while todo:
        for nxt in graph.get(todo.pop(), ()):
            if nxt not in reachable:
                reachable.add(nxt)
                todo.append(nxt)
    assert not {m for m in reachable if m.startswith("vds_torchrl.viz")}


@pytest.mark.slow  # ~3 s a module (each imports torch); the AST check above runs in the default suite
def test_every_module_imports_alone() -> None:
    """Each module imports in a fresh interpreter of its own (no hidden order dependence)."""
    code = "import importlib, sys\nfor m in sys.argv[1:]:\n    importlib.import_module(m)\n"
    failures = []
    for module in MODULES:
        out = subprocess.run([sys.executable, "-c", code, module], capture_output=True, text=True, timeout=120)
        if out.returncode:
            failures.append(f"{module}: {out.stderr.strip().splitlines()[-1]}")
    assert not failures, failures


@pytest.mark.parametrize(
    ("group", "registry", "field"),
    [("env", ENVS, None), ("algo", ALGORITHMS, "name"), ("curriculum", CURRICULA, "method")],
)
def test_conf_groups_match_the_registries(compose, group, registry, field) -> None:
    """Every yaml of a group selects a registered component, and every component has a yaml."""
    choices = sorted(p.stem for p in (Path(config_dir()) / group).glob("*.yaml"))
    selected = set()
    for choice in choices:
        node = compose([f"{group}={choice}"])[group]
        key = node.name if field is None else node[field]
        assert key in registry, f"conf/{group}/{choice}.yaml selects {key!r}, which is not registered"
        selected.add(key)
    assert selected == set(registry.names())


def test_registry_entries_load_their_code() -> None:
    """Entries name their code as ``module:attr`` strings; each resolves to what the builders call."""
    for _, spec in ALGORITHMS.items():
        assert callable(spec.agent_class().from_config)
    for _, spec in CURRICULA.items():
        assert callable(spec.builder())


def test_composing_a_config_does_not_import_torch() -> None:
    """``vds-train --cfg job`` and bad-override errors need only Hydra and the registries."""
    code = (
        "import sys; from vds_torchrl.config import compose_config; compose_config(['curriculum=vds']);"
        "print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


def test_reading_run_folders_does_not_import_torch(tmp_path) -> None:
    """``vds-plot`` reads sweeps where torch is not installed (a login node): its curve reader needs none."""
    (tmp_path / "metrics.jsonl").write_text('{"epoch": 1, "env_steps": 10, "eval/success_rate": 0.5}\n')
    code = (
        "import sys; from vds_torchrl.viz.results import read_curve;"
        f"print(read_curve({str(tmp_path / 'metrics.jsonl')!r}, 'env_steps', 'eval/success_rate')[1].tolist(),"
        "'torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[0.5] False"


# "SPEC section 8", "SPEC sections 7-10", "SPEC sections 3, 7 and 8"
SPEC_CITATION = r"SPEC sections? (\d+(?:\s*(?:-|–|,|and)\s*\d+)*)"


def cited_sections(citation: str) -> list[str]:
    """Every section number of one citation, a range expanded ("7-10": 7, 8, 9, 10)."""
    numbers = []
    for part in re.split(r"\s*(?:,|and)\s*", citation):
        bounds = re.split(r"\s*[-–]\s*", part)
        numbers += [str(n) for n in range(int(bounds[0]), int(bounds[-1]) + 1)]
    return numbers


def test_spec_citations_are_parsed_whole() -> None:
    assert [cited_sections(c) for c in re.findall(SPEC_CITATION, "SPEC sections 7-10; SPEC section 3, 8 and 2")] == [
        ["7", "8", "9", "10"],
        ["3", "8", "2"],
    ]


def test_every_cited_spec_section_is_in_docs_spec() -> None:
    """Configs and docs cite the spec as "SPEC section N": each N must be a section of docs/spec.md."""
    root = Path(__file__).resolve().parents[2]
    sections = set(re.findall(r"^## (\d+)\. ", (root / "docs" / "spec.md").read_text(), flags=re.MULTILINE))
    files = [*root.glob("conf/**/*.yaml"), *root.glob("docs/**/*.md"), *root.glob("src/**/*.py"), root / "README.md"]
    cited = {
        (str(path.relative_to(root)), number)
        for path in files
        for citation in re.findall(SPEC_CITATION, path.read_text())
        for number in cited_sections(citation)
    }
    assert cited, "no SPEC citation found: the glob paths are wrong"
    missing = sorted((path, number) for path, number in cited if number not in sections)
    assert not missing, f"cited SPEC sections absent from docs/spec.md: {missing}"
