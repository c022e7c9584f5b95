"""murk's autonomy stack: the link, vehicle time, the navigation filter, missions and tasks, the executor, the
logs and the `murk` command line (docs/architecture.md)."""

__version__ = "0.1.0"
DISTRIBUTION = "murk-marine"  # the name on the package index ("murk" there is an unrelated project)
