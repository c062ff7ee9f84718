"""What is run: a scenario file read into records (``scenario``, its keys in
``schema``), the robots as geometry (``robots``), the potential's terms
(``field``), the controllers (``controller``), disturbances, the drive
catalogue, the built-in scenarios (``builtin``), and the record every run
fills (``trajectory``)."""
