"""The four estimation systems, one module each (DESIGN.md, layer ``methods``).

Submodules:

    assembly  paper 003: a block-construction RGB-D video folder to its sequence of assembly
              states. ``AssemblyModel.train`` (state space, transition models and blocks/hands
              pixel classifier from annotated training videos), ``parse_video``
              (pre-processing, registration of every state hypothesis, Viterbi with beam
              pruning), ``overlay``, the JSON-ready ``parse_video_folder`` and the weighted
              RGB-D ``combine`` of its scores.
"""
