"""The dataclasses' generated methods compiled once and kept in __pycache__ (issue 18,
speed: thermaltrack/_dataclass_code.py): the same classes, methods and code as without it."""
from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import types
from pathlib import Path

import pytest

from thermaltrack import _dataclass_code as dc

SRC = str(Path(__file__).resolve().parents[1] / "src")

#: prints, for every dataclass of these modules, each generated method's marshalled code
_DUMP = """
import dataclasses, hashlib, importlib, marshal, sys
import thermaltrack._dataclass_code as dc
print(dc.installed())
for name in {modules!r}:
    m = importlib.import_module(name)
    for cls in sorted((v for v in vars(m).values() if isinstance(v, type) and dataclasses.is_dataclass(v)
                       and v.__module__ == name), key=lambda c: c.__qualname__):
        for meth in ("__init__", "__repr__", "__eq__", "__hash__", "__setattr__", "__delattr__"):
            f = cls.__dict__.get(meth)
            if isinstance(f, type(dc.install)):
                code = marshal.dumps(f.__code__)
                print(name, cls.__qualname__, meth, hashlib.sha256(code).hexdigest(),
                      sorted(f.__annotations__), f.__defaults__ is None, f.__kwdefaults__ is None)
"""

MODULES = ["thermaltrack.presets", "thermaltrack.telemetry", "thermaltrack.flightlog.superlog",
           "thermaltrack.flightlog.tracking", "thermaltrack.sensing.wind", "thermaltrack.control.soaring"]


def _dump(tmp_path: Path, **env: str) -> list[str]:
    e = dict(os.environ, PYTHONPATH=SRC, **env)
    e.pop("THERMALTRACK_NO_DATACLASS_CACHE", None)
    e.update(env)
    return subprocess.run([sys.executable, "-c", _DUMP.format(modules=MODULES)], env=e, capture_output=True,
                          text=True, check=True, cwd=tmp_path).stdout.splitlines()


def test_the_cached_methods_are_the_compiled_ones(tmp_path):
    # the files written (build), then read back in a new process: every method's code, its
    # annotations and defaults as dataclasses compiles them without the cache
    subprocess.run([sys.executable, "-m", "thermaltrack._compile_dataclasses"], env=dict(os.environ, PYTHONPATH=SRC),
                   check=True, capture_output=True)
    cached = _dump(tmp_path)
    plain = _dump(tmp_path, THERMALTRACK_NO_DATACLASS_CACHE="1")
    assert cached[0] == "True" and plain[0] == "False"
    assert len(cached) > 60  # the modules' classes were all there
    assert cached[1:] == plain[1:]


def _module(tmp_path: Path, name: str) -> types.ModuleType:
    """A module of the package's name space whose source is in tmp_path (its cache too)."""
    m = types.ModuleType(f"thermaltrack._test_dc_{name}")
    m.__file__ = str(tmp_path / f"{name}.py")
    sys.modules[m.__name__] = m
    return m


def _define(m: types.ModuleType):
    src = ("from dataclasses import dataclass, field\n"
           "@dataclass(frozen=True)\nclass Point:\n    east_m: float\n    north_m: float = 2.0\n"
           "    tags: tuple = field(default_factory=tuple)\n")
    exec(compile(src, m.__file__, "exec", dont_inherit=True), m.__dict__)  # not this file's __future__
    return m.Point


def test_a_module_file_is_written_read_and_its_classes_work(tmp_path, monkeypatch):
    if not dc.installed():
        pytest.skip("the cache is not used on this Python (dataclasses._create_fn differs)")
    monkeypatch.setattr(sys, "dont_write_bytecode", False)
    a = _module(tmp_path, "a")
    Point = _define(a)
    assert a.__name__ in dc._missed  # compiled: the file did not exist
    path = dc.cache_file(a.__file__)
    assert path in dc.save()
    assert Path(path).is_file() and a.__name__ not in dc._missed
    # another module of the same source reads it: nothing compiled
    b = _module(tmp_path, "a2")
    b.__file__ = a.__file__
    compiled = []
    real = compile
    monkeypatch.setattr("builtins.compile", lambda *args, **kw: compiled.append(args) or real(*args, **kw))
    Point2 = _define(b)
    monkeypatch.undo()
    assert [c for c in compiled if c[1] == "<string>"] == [] and b.__name__ not in dc._missed
    p = Point2(1.0)
    assert (p.east_m, p.north_m, p.tags) == (1.0, 2.0, ()) and p == Point2(1.0) and hash(p) == hash(Point2(1.0))
    assert repr(p) == "Point(east_m=1.0, north_m=2.0, tags=())"
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.east_m = 3.0
    assert Point(1.0) != p  # another class
    # the code read back is the code compiled
    assert Point2.__init__.__code__ == Point.__init__.__code__


def test_a_damaged_or_foreign_file_is_compiled_over(tmp_path):
    if not dc.installed():
        pytest.skip("the cache is not used on this Python")
    for k, junk in enumerate([b"", b"not ours", dc._magic() + b"\x00\x01garbage", dc._magic()[:-1] + b"\x00" + b"x"]):
        m = _module(tmp_path, f"junk{k}")
        path = Path(dc.cache_file(m.__file__))
        path.parent.mkdir(exist_ok=True)
        path.write_bytes(junk)
        Point = _define(m)
        assert Point(4.0, 5.0).north_m == 5.0
        assert m.__name__ in dc._missed  # compiled, the bad file not used
        dc._missed.pop(m.__name__)


def test_no_file_without_bytecode_writing(tmp_path, monkeypatch):
    if not dc.installed():
        pytest.skip("the cache is not used on this Python")
    monkeypatch.setattr(sys, "dont_write_bytecode", True)
    m = _module(tmp_path, "quiet")
    _define(m)
    written = dc.save()
    assert dc.cache_file(m.__file__) not in written and not Path(dc.cache_file(m.__file__)).exists()
    dc._missed.pop(m.__name__)


def test_other_modules_classes_and_other_pythons_are_left_alone():
    # a class outside the package: the original compile (nothing kept)
    ns = {"__name__": "someone_else"}
    exec(compile("from dataclasses import dataclass\n@dataclass\nclass C:\n    x: int\n", "<test>", "exec",
                 dont_inherit=True), ns)
    assert "someone_else" not in dc._used and ns["C"](3).x == 3
    # another _create_fn (a different Python, or one patched by someone else): not installed
    assert dc._fingerprint(dc._create_fn) != dc._KNOWN.get(sys.version_info[:2])
