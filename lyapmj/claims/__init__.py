"""What is claimed: the registry of claims (``registry``: every built-in
verdict as one record, a user's own as another) and their language, Signal
Temporal Logic (``stl``: parsed by rtamt, evaluated here)."""
