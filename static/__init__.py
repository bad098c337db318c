"""Web assets the inspector and reports serve, installed as the package ``graspbench_static``
(read them with ``importlib.resources.files("graspbench_static")``)."""
