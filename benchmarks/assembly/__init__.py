"""Suite ``assembly``: paper 003's assembly parser (issue 5).

Parts, each a module with ``run(quick: bool)``:
    registration  one frame's hypotheses registered by jaxpose (one compiled program) vs scipy
                  least_squares(method="trf") over the same residual and the same 25 starts;
                  reported under ``registration``
    parsing       Tables 1-2 (``controlled``, ``child``: rgb / depth / combined /
                  combined_sum block, edge and state metrics), Fig. 8 (``pruning``), the
                  depth weights of ``combined`` (``fusion``), the keyframes whose true state
                  is outside the decoding model's space (``unseen_states``), ``n_states`` and
                  ``data``;
                  reported at the top level
    reproduce     a sample of the stored keyframe scores re-scored with the current code,
                  within float32 tolerance; reported under ``reproduce`` (``passed``)
"""

from __future__ import annotations

DESCRIPTION = (
    "assembly parsing (paper 003): Tables 1-2, Fig. 8, registration vs scipy TRF, "
    "score reproduction"
)


def run(quick: bool = False) -> dict:
    """Run the parts: ``{"registration": {...}, "controlled": ..., "reproduce": ..., ...}``."""
    # imported here, not at the top: ``python -m benchmarks.assembly.parsing`` imports this
    # package first, and runpy warns when the package has already imported the module it runs
    from benchmarks.assembly import parsing, registration, reproduce

    return {"registration": registration.run(quick=quick), **parsing.run(quick=quick),
            **reproduce.run(quick=quick)}  # fmt: skip
