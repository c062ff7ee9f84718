"""What a run shows: its named signals (``signals``), its metrics and the
verdicts of its claims (``metrics``), and the rates of a study's runs with
their intervals (``rates``)."""
