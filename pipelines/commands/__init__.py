"""One module per CLI command; each exposes ``register(app)`` and stays thin."""
