"""The inspector's model: what a server shows and what a page knows, without a GUI (the data,
the selection and its resolution, known rows and outcomes, evaluations on the stage sequence, the
first view, the demo's background results, tolerance sweeps)."""
