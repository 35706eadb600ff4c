"""The layers: the model never imports the systems or the studies; only its CLI does."""

import ast
from pathlib import Path

import vdscsm_drake

UPPER_LAYERS = ("systems", "analysis")


def _imported_packages(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_the_model_imports_no_upper_layer_and_only_the_cli_may() -> None:
    root = Path(vdscsm_drake.__file__).parent
    modules = sorted(root.rglob("*.py"))
    upward = {
        str(path.relative_to(root)): sorted(_imported_packages(path) & set(UPPER_LAYERS))
        for path in modules
    }
    model = {name: found for name, found in upward.items() if not name.startswith("cli/")}
    assert {name: found for name, found in model.items() if found} == {}
    # The check sees imports at all: the CLI does import both layers.
    cli = set().union(*(found for name, found in upward.items() if name.startswith("cli/")))
    assert cli == set(UPPER_LAYERS)
