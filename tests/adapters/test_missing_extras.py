"""Importing an adapter whose library is not installed raises ``ModuleNotFoundError`` naming the
package extra that installs it (the library's import is made to fail through ``sys.modules``)."""

from __future__ import annotations

import importlib
import sys

import pytest

CASES = [
    ("dcdac_jax.adapters.jaxmarl", "jaxmarl", "jaxmarl"),
    ("dcdac_jax.adapters.pettingzoo", "pettingzoo", "pettingzoo"),
    ("dcdac_jax.adapters.pettingzoo", "gymnasium", "pettingzoo"),  # its extra installs gymnasium too
    ("dcdac_jax.adapters.gymnasium", "gymnasium", "gymnasium"),
]


@pytest.mark.parametrize("adapter, library, extra", CASES)
def test_import_without_the_library_names_the_extra(monkeypatch, adapter, library, extra):
    pytest.importorskip(library)
    installed = importlib.import_module(adapter)
    # `import library` (and of any of its submodules, once they are out of the cache) now raises
    # ModuleNotFoundError; the adapters are imported afresh
    submodules = [name for name in sys.modules if name.startswith(f"{library}.")]
    for name in [*submodules, adapter, "dcdac_jax.adapters.gymnasium", "dcdac_jax.adapters.host"]:
        monkeypatch.delitem(sys.modules, name, raising=False)
    monkeypatch.setitem(sys.modules, library, None)
    with pytest.raises(ModuleNotFoundError) as err:
        importlib.import_module(adapter)
    assert str(err.value) == (
        f"{adapter} needs the {extra!r} extra ({library!r} is not installed): pip install 'dcdac-jax[{extra}]'"
    )
    assert err.value.name == library
    monkeypatch.undo()
    assert importlib.import_module(adapter) is installed and sys.modules[library] is not None
