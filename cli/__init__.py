"""The retinakit command line: a thin Typer layer over the library (see ``cli.main``)."""
