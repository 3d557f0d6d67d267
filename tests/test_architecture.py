"""The layers run one way (hfm_env <- planners <- training) and each concept has one home."""

from __future__ import annotations

import ast
import pathlib
import subprocess
import sys
import tokenize

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("hfm_env", "planners", "training")


def _imports(path: pathlib.Path) -> set[str]:
    """Top-level names of every module ``path`` imports (lazy imports inside functions included)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def _code_only(path: pathlib.Path) -> str:
    """The source of ``path`` without comments and strings (docstrings may quote the formulas)."""
    with path.open("rb") as fh:
        kept = [
            tok.string
            for tok in tokenize.tokenize(fh.readline)
            if tok.type not in (tokenize.COMMENT, tokenize.STRING, tokenize.ENCODING)
        ]
    return " ".join(kept).replace(" : ", ":").replace("[ ", "[").replace(" ]", "]")


def _modules(package: str) -> list[pathlib.Path]:
    return sorted((ROOT / package).rglob("*.py"))


@pytest.mark.parametrize(
    ("package", "forbidden"),
    [
        ("hfm_env", {"planners", "training", "matplotlib"}),
        ("planners", {"training", "gymnasium", "matplotlib"}),
    ],
)
def test_layers_import_only_downwards(package, forbidden):
    bad = {str(p.relative_to(ROOT)): sorted(_imports(p) & forbidden) for p in _modules(package)}
    assert {k: v for k, v in bad.items() if v} == {}


def _module_graph() -> dict[str, set[str]]:
    """Our modules (dotted names) and the modules of ours each imports, lazy imports inside functions
    included (``from a.b import c`` counts as importing ``a.b.c`` when that is a module, else ``a.b``)."""
    files = {}
    for package in PACKAGES:
        for path in _modules(package):
            parts = path.relative_to(ROOT).with_suffix("").parts
            files[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path

    def ours(name: str) -> str | None:
        parts = name.split(".")
        return next((".".join(parts[:k]) for k in range(len(parts), 0, -1) if ".".join(parts[:k]) in files), None)

    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        here = name if path.name == "__init__.py" else name.rpartition(".")[0]
        found = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found |= {ours(a.name) for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = here.split(".")[: len(here.split(".")) - node.level + 1]
                    base = ".".join([*up, base] if base else up)
                found |= {ours(f"{base}.{a.name}") or ours(base) for a in node.names}
        graph[name] = {m for m in found if m and m != name}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_no_import_cycle():
    """No module of ours imports, directly or through others, one that imports it back (lazy imports
    inside functions count: they only hide a cycle)."""
    assert _cycles(_module_graph()) == []


def test_the_cycle_check_finds_a_planted_cycle():
    graph = _module_graph()
    graph["training.rollout"] = {*graph["training.rollout"], "training.train_rl"}
    graph["training.train_rl"] = {*graph["training.train_rl"], "training.rollout"}
    assert ["training.rollout", "training.train_rl"] in _cycles(graph)
    # the graph holds top-level imports and lazy ones inside functions
    assert "training.seeds" in graph["training.rollout"] and "training.shield" in graph["training.rollout"]
    assert {"hfm_env.hfm_v0", "planners.reference", "training.cli"} <= set(graph)


def test_planning_imports_no_plotting_library():
    code = "import planners.online, planners.reference, planners.evaluate, sys; assert 'matplotlib' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_one_home_for_the_trajectory_layout_and_the_cost():
    """Only hfm_env/trajectory.py indexes C by its interleaved layout or writes F = beta alpha tf + (1 - beta) P."""
    home = ROOT / "hfm_env" / "trajectory.py"
    patterns = ("0:6:2", "1:6:2", "0:-1:2]", "1:-1:2]", "* alpha * tf", "alpha * z[-1]")
    offenders = []
    for package in PACKAGES:
        for path in _modules(package):
            if path == home:
                continue
            code = _code_only(path)
            offenders += [f"{path.relative_to(ROOT)}: {p}" for p in patterns if p in code]
    # the verifier's Simpson rule (y[1:-1:2]) is about quadrature nodes, not C
    assert [o for o in offenders if "verify.py" not in o] == []


#: what a branch on a trajectory family would name: a family's name, or a family's own method or attribute
FAMILY_NAMES = {"quintic", "spline", "spline4"}
FAMILY_MEMBERS = {"from_quintic", "quintic_shadow", "tf_powers", "segments", "stretched", "n_free"}


def _family_branches(tree: ast.AST) -> list[int]:
    """Lines that compare something with a family's name, or ask ``hasattr``/``getattr`` for a family member."""
    lines = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Compare):
            values = [node.left, *node.comparators]
            strings = {v.value for v in values if isinstance(v, ast.Constant) and isinstance(v.value, str)}
            for v in values:  # x in ("quintic", ...)
                if isinstance(v, ast.Tuple | ast.List | ast.Set):
                    strings |= {e.value for e in v.elts if isinstance(e, ast.Constant) and isinstance(e.value, str)}
            if strings & FAMILY_NAMES:
                lines.append(node.lineno)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in {"hasattr", "getattr"}:
            name = node.args[1] if len(node.args) > 1 else None
            if isinstance(name, ast.Constant) and name.value in FAMILY_MEMBERS:
                lines.append(node.lineno)
    return lines


def test_no_module_outside_the_trajectory_module_branches_on_a_family():
    """What differs between families lives on the family (hfm_env/trajectory.py) or the action map."""
    home = ROOT / "hfm_env" / "trajectory.py"
    offenders = [
        f"{path.relative_to(ROOT)}:{line}"
        for package in PACKAGES
        for path in _modules(package)
        if path != home
        for line in _family_branches(ast.parse(path.read_text()))
    ]
    assert offenders == []


def test_the_family_branch_check_finds_planted_branches():
    planted = 'if family.name == "quintic":\n    pass\nok = hasattr(f, "quintic_shadow")\nx = f in ("spline",)\n'
    assert _family_branches(ast.parse(planted)) == [1, 3, 4]
    assert _family_branches(ast.parse("if family == PAPER_FAMILY:\n    pass\n")) == []


def test_obs_dim_follows_the_layout():
    from hfm_env.hfm_v0 import OBS_DIM, OBS_LAYOUT

    covered = sorted(i for sl, _ in OBS_LAYOUT.values() for i in range(sl.start, sl.stop))
    assert covered == list(range(OBS_DIM))


def test_the_env_and_the_planner_share_the_papers_settings():
    import inspect

    from hfm_env import settings as spec
    from hfm_env.hfm_v0 import HFMEnv
    from planners.problem import PlannerConfig, Problem

    from hfm_env.core import HFMCore

    # HFMEnv passes its settings to its core (HFMCore's keywords): the defaults in effect, and the core's
    env = HFMEnv()
    assert (env.beta, env.alpha, env.t_s, env.period) == (spec.BETA, spec.ALPHA, spec.T_S, spec.PERIOD)
    core = inspect.signature(HFMCore.__init__).parameters
    assert (core["beta"].default, core["alpha"].default, core["t_s"].default) == (spec.BETA, spec.ALPHA, spec.T_S)
    assert core["period"].default == spec.PERIOD
    cfg = PlannerConfig()
    assert (cfg.t_s, cfg.a_s, cfg.tf_min) == (spec.T_S, spec.A_S, spec.TF_MIN)
    pb = inspect.signature(Problem.make).parameters
    assert (pb["beta"].default, pb["alpha"].default, pb["t_max"].default) == (spec.BETA, spec.ALPHA, spec.T_MAX)


def test_the_package_list_covers_every_package():
    """pyproject.toml lists its packages explicitly (checkpoints/ installs as hfm_checkpoints; the MJCF
    assets are a data-only package)."""
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    inits = [p for package in PACKAGES for p in (ROOT / package).rglob("__init__.py")]
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in inits}
    assert listed == found | {"hfm_checkpoints", "hfm_env.assets"}


def test_shipped_checkpoints_resolve_and_can_be_overridden(tmp_path, monkeypatch):
    import hfm_checkpoints

    for name in ("db_100x25.npz", "neural_100x25.safetensors", "db_replan.npz"):
        assert hfm_checkpoints.path(name).is_file()
    monkeypatch.setenv(hfm_checkpoints.ENV_VAR, str(tmp_path))
    assert hfm_checkpoints.path("db_100x25.npz") == tmp_path / "db_100x25.npz"


def test_one_version():
    import importlib.metadata
    import tomllib

    import hfm_env

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert hfm_env.__version__ == importlib.metadata.version("hfm") == project["version"]


def test_every_predictor_satisfies_the_protocol():
    from hfm_checkpoints import path as checkpoint

    from planners.database import load
    from planners.online import OnlinePlanner
    from planners.predictors.base import Predictor, check_predictor
    from planners.predictors.min_jerk import MinJerkPredictor
    from planners.predictors.neural import NeuralPredictor
    from planners.predictors.regression import CMLWR, CMkNN, K0KcNN

    db = load(checkpoint("db_20x5.npz"))
    fitted = [CMkNN(3).fit(db), K0KcNN(2, 2).fit(db), CMLWR(0.5).fit(db)]
    fitted += [NeuralPredictor.load(checkpoint("neural_100x25.safetensors")), MinJerkPredictor()]
    for pred in fitted:
        assert isinstance(pred, Predictor) and check_predictor(pred) is pred
        c = pred.predict([0.1, 0.2, -1.0], [0.3, 0.2, -1.0], qd0=[0.0, 0.0, 0.0], t_max=2.0)
        assert c.shape == (7,)
    with pytest.raises(ValueError, match="fitted"):
        OnlinePlanner(CMkNN(3))  # not fitted
    with pytest.raises(ValueError, match="predict"):
        OnlinePlanner(object())  # not a predictor at all
