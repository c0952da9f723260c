"""Many scenes into one submission: tasks, their hashes and status files (:mod:`~mtmc3d.batch.tasks`), the
local process pool and dask executors (:mod:`~mtmc3d.batch.executors`), the plan, lock, merge and scoring of a
run (:mod:`~mtmc3d.batch.runner`)."""
