"""help() must be useful: every public class documents every constructor parameter."""

import inspect

import pytest

import agents
import honu_gym

PUBLIC = [
    (module.__name__, name, getattr(module, name))
    for module in (agents, honu_gym)
    for name in module.__all__
    if inspect.isclass(getattr(module, name))
]


@pytest.mark.parametrize("module, name, cls", PUBLIC, ids=[f"{m}.{n}" for m, n, _ in PUBLIC])
def test_the_class_docstring_names_every_constructor_parameter(module, name, cls):
    doc = inspect.getdoc(cls) or ""
    params = [
        p.name
        for p in inspect.signature(cls).parameters.values()
        if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    ]
    assert doc.strip(), f"{module}.{name} has no docstring"
    missing = [p for p in params if p not in doc]
    assert not missing, f"{module}.{name}'s docstring does not describe {missing}"
