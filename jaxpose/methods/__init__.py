"""The four estimation systems, one module each (DESIGN.md, layer ``methods``).

Submodules:

    assembly_parser  paper 003: a block-construction RGB-D video folder to its sequence of
                     assembly states. ``AssemblyModel.train`` (state space, transition models
                     and blocks/hands pixel classifier from annotated training videos),
                     ``parse_video`` (pre-processing, registration of every state hypothesis,
                     Viterbi with beam pruning), ``overlay`` and the JSON-ready
                     ``parse_video_folder``.
    assembly_fusion  the combined RGB-D scores of the parser with a weighted depth term
                     (``combine``; weight 1 is the paper's sum of sec. 5.3.2) and the choice of
                     the weight on training videos (``select_depth_weight``). Not imported
                     here: the parser's registration does not depend on it.
"""
