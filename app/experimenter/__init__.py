"""The experimenter's side without the web: what the dashboard, exports and analysis read and do.

Nothing here imports FastAPI; functions take a SQLAlchemy session and return frozen records.
"""
