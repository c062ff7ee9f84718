"""The kinematic reference, the thesis's own check: dq/dt = A(q) v,
dv/dt = u, integrated by the compiled core (``integrate``) or, for a law
in Python, by scipy (``python_law``)."""
