"""SO(3) math on tuples, the bottom layer: every other layer builds on it, it imports none of them.

``so3`` (hat, vee, exp, log, the nearest rotation: numpy), ``_la`` (the compiled tuple algebra the
laws are written in; ``la`` its public name for a user's law) and ``attitude_error`` (the paper's
(2), (4), (8)).

Nothing is imported here: ``import so3control.geometry.so3`` loads that module alone.
"""
