"""What the studies write: files whole or not at all (``files``), the output
folder's lock (``outdir``), the claims matrix (``report``), the studies'
tables (``study_tables``), figures, a sweep's report and video (``render``)."""
