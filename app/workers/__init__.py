"""The inspector's trial workers: requests and jobs, and the pool of processes (or threads)
that run them, a click's lane ahead of batch work."""
