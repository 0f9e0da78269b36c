"""Suite ``core``: the inference engines against their peers (issue 3).

Parts, each a module with ``run(quick: bool)``:
    viterbi      max-sum decoding vs dynamax, hmmlearn and a numpy loop
    lsq          25-start planar registration vs scipy least_squares(method="trf")
    bounded_lsq  1,000 bounded inverse-kinematics problems vs a scipy TRF loop
    mcmc         1,000 random-walk Metropolis chains vs blackjax rmh
"""

from __future__ import annotations

import importlib

DESCRIPTION = "Viterbi, least squares, Metropolis vs dynamax/hmmlearn/scipy/blackjax"
PARTS = ("viterbi", "lsq", "bounded_lsq", "mcmc")


def run(quick: bool = False) -> dict:
    """Run every part and return ``{part: result}``."""
    return {
        part: importlib.import_module(f"benchmarks.core.{part}").run(quick=quick) for part in PARTS
    }
