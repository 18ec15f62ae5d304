"""One module per command; each defines ``register(app)`` (``retinakit_cli.main``)."""
