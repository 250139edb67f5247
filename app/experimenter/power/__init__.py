"""Power against sample size, the experimenter's side: what a simulation can be asked, its
result and its text, the stored runs, their comparison and figure, and the job that runs one.

The simulation itself (``app.simulate.power``) runs in a child process (``python -m app power``,
started by ``jobs.PowerJobs``), so nothing here imports it.
"""
