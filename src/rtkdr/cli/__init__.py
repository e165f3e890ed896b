"""The ``rtkdr`` command line: one module per subcommand, each with ``register(app)``."""
