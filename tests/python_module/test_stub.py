"""The type stub (_forcefield.pyi) matches the compiled module: every public name of the module is in
the stub and the other way round, and every function and method takes the same parameters, in the
same order, with the same keyword-only marker and defaults, as pybind11's signature line says."""

import ast
import re
from pathlib import Path

import pytest

import forcefield as ff
from forcefield import _forcefield

STUB = Path(ff.__file__).with_name("_forcefield.pyi")


def stub_tree():
    return ast.parse(STUB.read_text())


def stub_params(fn):
    """[(name, default source or None, keyword_only)] of a stub function, without self."""
    a = fn.args
    positional = a.posonlyargs + a.args
    defaults = [None] * (len(positional) - len(a.defaults)) + [ast.unparse(d) for d in a.defaults]
    out = [(p.arg, d, False) for p, d in zip(positional, defaults)]
    out += [(p.arg, None if d is None else ast.unparse(d), True) for p, d in zip(a.kwonlyargs, a.kw_defaults)]
    return [p for p in out if p[0] != "self"]


def runtime_params(obj):
    """The same from pybind11's first docstring line 'name(a: T, *, b: T = 1) -> R'."""
    line = obj.__doc__.splitlines()[0]
    inside = line[line.index("(") + 1:line.rindex(")")]
    # Split on commas outside brackets (Optional[Tuple[int, int]] has commas of its own).
    parts, depth, current = [], 0, ""
    for ch in inside:
        depth += ch in "[(" and 1 or 0
        depth -= ch in "])" and 1 or 0
        if ch == "," and depth == 0:
            parts.append(current.strip())
            current = ""
        else:
            current += ch
    if current.strip():
        parts.append(current.strip())
    out, keyword_only = [], False
    for part in parts:
        if part == "*":
            keyword_only = True
            continue
        name = part.split(":")[0].strip()
        default = part.split("=", 1)[1].strip() if "=" in part else None
        out.append((name, default, keyword_only))
    return [p for p in out if p[0] != "self"]


def normalise(default):
    """Defaults as both sides spell them: 'None', numbers, quoted strings, tuples."""
    if default is None:
        return None
    text = default.replace('"', "'")
    text = re.sub(r"\s+", "", text)
    return text


def stub_functions():
    tree = stub_tree()
    functions = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}
    classes = {n.name: n for n in tree.body if isinstance(n, ast.ClassDef)}
    return functions, classes


def test_every_public_name_is_in_the_stub_and_back():
    functions, classes = stub_functions()
    tree = stub_tree()
    assigned = {t.target.id for t in tree.body if isinstance(t, ast.AnnAssign)}
    runtime = {n for n in dir(_forcefield) if not n.startswith("_")}
    private_stub_types = {n for n in classes if n.startswith("_")}
    typed_dicts = {n for n, c in classes.items() if any(ast.unparse(b) in ("TypedDict", "_Frames") for b in c.bases)}
    stub_names = set(functions) | (set(classes) - typed_dicts - private_stub_types) | assigned
    assert runtime - stub_names == set(), "in the module, missing from the stub"
    assert stub_names - runtime == set(), "in the stub, not in the module"


@pytest.mark.parametrize("name", ["devices", "status_names", "default_sigma", "render", "load_dataset"])
def test_function_signatures_match(name):
    functions, _ = stub_functions()
    got = [(n, normalise(d), k) for n, d, k in runtime_params(getattr(_forcefield, name))]
    want = [(n, normalise(d), k) for n, d, k in stub_params(functions[name])]
    assert got == want


@pytest.mark.parametrize("cls", ["Engine", "Volume"])
def test_method_signatures_and_properties_match(cls):
    _, classes = stub_functions()
    node = classes[cls]
    runtime_cls = getattr(_forcefield, cls)
    stub_methods = {n.name: n for n in node.body if isinstance(n, ast.FunctionDef)}
    stub_properties = {n for n, f in stub_methods.items()
                       if any(ast.unparse(d) == "property" for d in f.decorator_list)}
    runtime_public = {n for n in dir(runtime_cls) if not n.startswith("_")} | {"__init__"}
    assert runtime_public == set(stub_methods), f"{cls}: runtime vs stub members"
    for name, fn in stub_methods.items():
        attr = getattr(runtime_cls, name)
        if name in stub_properties:
            assert isinstance(attr, property), f"{cls}.{name} is a property in the stub"
            continue
        got = [(n, normalise(d), k) for n, d, k in runtime_params(attr)]
        want = [(n, normalise(d), k) for n, d, k in stub_params(fn)]
        assert got == want, f"{cls}.{name}"
