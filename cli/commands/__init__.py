"""One module per command; each defines ``register(app)`` (see ``cli.main``)."""
