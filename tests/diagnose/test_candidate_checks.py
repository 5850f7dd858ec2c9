"""A candidate plugin that returns nonsense stops the diagnosis with one line naming it
(issue 17 item 6), instead of being skipped as if its physics did not apply."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

import fourdp
from fourdp.diagnose import diagnose, strip_markers, synthesize
from fourdp.modelfile import read_model_data
from fourdp.plugins.checks import PluginError

from .cases import MODEL

PLUGIN = '''
import fourdp
from fourdp.diagnose import Candidate, Parameter

class ForgetsToReturn(Candidate):
    name = "forgets_to_return"

    def parameters(self, ctx):
        return [Parameter("a", "1", 0.0, 1.0, 0.5)]

    def apply(self, data, values, ctx):
        data["materials"]["gel"]["E"] = 0.3 * (1 + values["a"])     # and returns nothing

@fourdp.hookimpl
def fourdp_register_candidates():
    return [ForgetsToReturn]
'''


def test_a_candidate_returning_none_is_named_in_one_line(tmp_path):
    path = tmp_path / "forgetful.py"
    path.write_text(textwrap.dedent(PLUGIN))
    plugins = fourdp.plugin_manager([path])
    data = read_model_data(MODEL)
    rec = synthesize(data, MODEL, plugins, strip_markers(30.0, 4.0, 6, start=0.3),
                     np.array([0.0, 5.0, 20.0]), noise=0.03, seed=1)
    with pytest.raises(PluginError) as info:
        diagnose(MODEL, rec, plugins, candidates=["forgets_to_return"], noise=0.03,
                 refine=False, combine=False)
    message = str(info.value)
    assert "\n" not in message
    assert "forgetful.py" in message and "apply" in message
