"""What is asked of the engines and the judge: one scenario in both engines
(``experiment``), the validation of all (``validate``), controllers side by
side (``compare``), sweeps, falsification, robustness, what the claims need
of their drives, certified failure rates, and a motion that reaches the
target (``feasibility``)."""
