"""The retinakit command line, installed as the package ``retinakit_cli`` (from this ``cli/``
folder): a thin Typer layer over the library (entry point ``retinakit_cli.main``)."""
