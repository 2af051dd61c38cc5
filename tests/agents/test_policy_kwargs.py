"""Reading a hyperparameter file runs no code: ``policy_kwargs`` (Python source in the zoo's
format) is read by walking its syntax tree, not evaluated (issue 29, item 8)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
import torch.nn as nn

from kkgym._files import read_yaml
from kkgym.control.models import Algo
from kkgym.training import zoo_format
from kkgym.training.zoo_format import HYPERPARAMS_DIR, parse_hyperparams, parse_policy_kwargs

ESCAPES = [
    # attribute traversal out of an eval with empty builtins (the example)
    "dict(x=[c for c in ().__class__.__base__.__subclasses__() if c.__name__ == '_wrap_close']"
    "[0].__init__.__globals__['getcwd']())",
    "__import__('os').system('true')",
    "dict(f=lambda: 0)",
    "dict(x=nn.Module.__subclasses__())",
    "nn.Module.__subclasses__",
    "dict(activation_fn=nn.Module)",          # a torch.nn class that is not an activation
    "dict(activation_fn=nn.Sequential)",
    "dict(activation_fn=nn.functional)",      # a module
    "dict(activation_fn=nn.ReLU())",          # a call other than dict
    "dict(x=open('/etc/passwd'))",
    "dict(x=net_arch)",                       # a bare name
    "dict(x=[1, 2][0])",                      # a subscript
    "dict(x=[i for i in range(3)])",
    "dict(**{'a': 1})",
    "dict([('a', 1)])",
    "dict(x=1 + 2)",
    "dict(x=-'a')",
    "dict(x={[1]: 2})",
    "[64, 64]",                               # not a dict
    "dict(net_arch=[64, 64]",                 # not an expression
]


@pytest.mark.parametrize("text", ESCAPES)
def test_code_in_policy_kwargs_is_refused(text: str, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match="policy_kwargs") as err:
        parse_policy_kwargs(text)
    msg = str(err.value)
    assert repr(text) in msg and "accepted:" in msg and "nn.NAME" in msg
    # and through the file reader too
    with pytest.raises(ValueError, match="policy_kwargs"):
        parse_hyperparams({"n_timesteps": 10, "policy_kwargs": text}, Algo.PPO)


def test_the_former_eval_is_gone() -> None:
    src = Path(zoo_format.__file__).read_text()
    calls = {n.func.id for n in ast.walk(ast.parse(src))
             if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}
    assert not calls & {"eval", "exec", "compile", "__import__"}
    assert not hasattr(zoo_format, "_eval_policy_kwargs")


@pytest.mark.parametrize(("text", "expected"), [
    ("dict(net_arch=[64, 64], log_std_init=-1.0)", {"net_arch": [64, 64], "log_std_init": -1.0}),
    ("dict(net_arch=dict(pi=[64], vf=[64]), activation_fn=nn.Tanh)",
     {"net_arch": {"pi": [64], "vf": [64]}, "activation_fn": nn.Tanh}),
    ("{'net_arch': [256, 256], 'activation_fn': nn.ReLU, 'ortho_init': False}",
     {"net_arch": [256, 256], "activation_fn": nn.ReLU, "ortho_init": False}),
    ("dict(log_std_init=-3, use_sde=True, squash_output=None, optimizer_kwargs=dict(eps=1e-5),"
     " n_critics=+2, features=(1, 2), name='x', act=nn.LeakyReLU)",
     {"log_std_init": -3, "use_sde": True, "squash_output": None, "optimizer_kwargs": {"eps": 1e-5},
      "n_critics": 2, "features": (1, 2), "name": "x", "act": nn.LeakyReLU}),
    ("dict()", {}),
])
def test_documented_forms_read(text: str, expected: dict) -> None:
    assert parse_policy_kwargs(text) == expected


def _old_eval(text: str) -> dict:
    """What the former reader returned (eval with dict and nn only), for the shipped files' trusted
    text."""
    return eval(text, {"__builtins__": {}, "dict": dict, "nn": nn, "True": True, "False": False})


def test_every_shipped_policy_kwargs_reads_as_before() -> None:
    seen = 0
    for f in sorted(HYPERPARAMS_DIR.glob("*.yml")):
        for env_id, entry in read_yaml(f, "hyperparameter file").items():
            text = entry.get("policy_kwargs") if isinstance(entry, dict) else None
            if isinstance(text, str):
                assert parse_policy_kwargs(text) == _old_eval(text), (f, env_id)
                seen += 1
    assert seen >= 6


def test_the_cards_and_docs_say_policies_are_pickles() -> None:
    """What cannot be read without running code is said where a user meets it: every model card,
    the README and docs/baselines.md."""
    from pathlib import Path

    import kkgym.pretrained

    root = Path(__file__).resolve().parents[2]
    for entry in kkgym.pretrained.manifest()["policies"]:
        card = kkgym.pretrained.model_card(entry)
        assert "pickle" in card and "trust" in card, entry["name"]
    for page in (root / "README.md", root / "docs" / "baselines.md"):
        text = page.read_text()
        assert "pickle" in text and "trust" in text, page
